"""The tests' optional extras: matplotlib, scikit-learn and the downloaded recordings.

Without one, the tests that need it skip, with the reason and how to get it. The extras
named in ``LIFEFISH_REQUIRE_EXTRAS`` (space-separated: matplotlib, scikit-learn,
recordings) are required instead: a test that would skip for one of them fails.
tools/run_tests.sh names every extra it installs, so CI skips none of them.
"""

from __future__ import annotations

import importlib
import os

import pytest

REQUIRED = set(os.environ.get("LIFEFISH_REQUIRE_EXTRAS", "").split())


def missing(extra: str, reason: str) -> None:
    """Skip the test for ``reason``, or fail it where ``extra`` is required."""
    if extra in REQUIRED:
        pytest.fail(f"{reason} (LIFEFISH_REQUIRE_EXTRAS names {extra}: it must be present)")
    pytest.skip(reason)


def require(module: str, install: str):
    """Import ``module``, or skip (fail, if required) the test saying ``pip install``."""
    try:
        return importlib.import_module(module)
    except ImportError:
        missing(install, f"needs {module} (pip install {install})")

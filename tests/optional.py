"""The tests' optional extras: matplotlib, scikit-learn and the downloaded recordings.

Without one, the tests that need it skip, with the reason and how to get it. Under
``LIFEFISH_REQUIRE_EXTRAS=1`` (tools/run_tests.sh sets it, so CI skips none of them) a
missing extra fails those tests instead.
"""

from __future__ import annotations

import importlib
import os

import pytest

REQUIRED = os.environ.get("LIFEFISH_REQUIRE_EXTRAS") == "1"


def missing(reason: str) -> None:
    """Skip the test for ``reason``, or fail it where the extras are required."""
    if REQUIRED:
        pytest.fail(f"{reason} (LIFEFISH_REQUIRE_EXTRAS=1: every extra must be present)")
    pytest.skip(reason)


def require(module: str, install: str):
    """Import ``module``, or skip (fail) the test saying ``pip install <install>``."""
    try:
        return importlib.import_module(module)
    except ImportError:
        missing(f"needs {module} (pip install {install})")

"""Every test of this folder is a validation: it carries the ``slow`` marker, so that
``-m "not slow"`` (tools/run_tests.sh --quick) leaves the folder out."""

from pathlib import Path

import pytest


def pytest_collection_modifyitems(config, items):
    here = Path(__file__).resolve().parent
    for item in items:
        if here in Path(str(item.path)).resolve().parents:
            item.add_marker(pytest.mark.slow)

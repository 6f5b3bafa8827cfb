"""Suite-wide hooks.

bpy 4.2 can crash while the interpreter tears the module down, after every test has
passed. When bpy was imported, end the process right after pytest has reported, with
pytest's own exit status, so a clean run is not turned into a segfault.
"""

import os
import sys

_status: dict[str, int] = {}


def pytest_sessionfinish(session, exitstatus):
    _status["code"] = int(exitstatus)


def pytest_unconfigure(config):
    if "bpy" in sys.modules and "code" in _status:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_status["code"])

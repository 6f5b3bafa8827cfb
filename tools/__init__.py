"""The project's scripts (run as ``python3 tools/NAME.py``), importable as ``tools.NAME``
by the tests (the repository root is on the tests' path)."""

"""One test file per module of lifefish_addon/core: tests/core/test_<module>.py."""

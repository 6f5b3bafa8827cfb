"""Validations against the paper and the recordings: whole runs and whole-recording fits,
all marked slow (conftest.py marks every test here; the full tier runs them)."""

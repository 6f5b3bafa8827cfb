"""The command line and the add-on's other numpy modules (cli, discriminate; report's
``analyze_npz`` is tested with the analysis it writes, core/test_analysis.py),
run as a user runs them."""

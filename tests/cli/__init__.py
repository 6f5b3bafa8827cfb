"""The command line and the add-on's other numpy modules (cli, discriminate, report),
run as a user runs them."""

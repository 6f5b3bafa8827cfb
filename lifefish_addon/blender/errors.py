"""The error a bake raises for a problem the user can fix."""


class BakeError(Exception):
    """A problem the user can fix; the message says what is wrong and how to fix it."""

"""Errors that pinsts reports to users as a one-line message (the CLI exits non-zero on them)."""


class PinstsError(ValueError):
    """Bad input: a subject, a weight, a file. Its message names the problem in one line."""

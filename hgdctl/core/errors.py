"""Errors that the command line reports as one line with exit code 2 (bad input)."""


class HgdctlError(Exception):
    """Bad input or an unusable environment; the message is one line naming the fix."""

"""The one exception type users see: a bad input, reported as one line by the CLI."""


class InputError(Exception):
    """Bad input or environment. The message names the file (or thing) and the fix, on one line."""

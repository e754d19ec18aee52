"""The one exception type for bad input: the CLI prints its message on one
line and exits with code 2 (no traceback)."""


class InputError(ValueError):
    """Input the user must fix: missing columns, NaN, empty file, bad units..."""

"""The one exception type for bad input, and the hint of what fixes it.

The library names a fix by its own keyword (`Fix("mag_ref", "N E D")` reads "give
mag_ref=N E D"); the command line shows the same fix as its flag ("give --mag-ref N E D",
cli/common.py), so no library message names a CLI flag. The CLI prints an InputError on
one line and exits with code 2 (no traceback)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Fix:
    """What fixes a problem: `verb` the library keyword `option` (with `value`)."""
    option: str          # keyword of the library call, e.g. "mag_ref", "gyr_unit"
    value: str = ""      # what to give it, e.g. "N E D", "deg/s"
    verb: str = "give"   # give / pass / drop

    def __str__(self) -> str:
        return f"{self.verb} {self.option}" + (f"={self.value}" if self.value else "")


class InputError(ValueError):
    """Input the user must fix: missing columns, NaN, empty file, bad units..."""

    def __init__(self, message: str, fix: Fix | None = None):
        super().__init__(message)
        self.message = message
        self.fix = fix

    def __str__(self) -> str:
        return self.message if self.fix is None else f"{self.message}: {self.fix}"


class Hint(str):
    """A warning line (kept in Recording.meta["warnings"]) with the fix it suggests, e.g.
    Hint("accelerometer norm is 0.98 m/s2", "if it is in g", Fix("acc_unit", "g", "pass")).
    str() is the library's wording; cli.common.render() gives the command line's."""

    message: str
    condition: str
    fix: Fix | None

    def __new__(cls, message: str, condition: str = "", fix: Fix | None = None):
        text = message if fix is None else f"{message}: {condition + ', ' if condition else ''}{fix}"
        s = super().__new__(cls, text)
        s.message, s.condition, s.fix = message, condition, fix
        return s


def one_line(text: str) -> str:
    """A message quoting a library's multi-line error (YAML, HDF5...) kept on one line."""
    return " | ".join(part.strip() for part in str(text).splitlines() if part.strip())


def error_line(e: BaseException) -> str:
    """An exception on one line: an InputError as it is, anything else with its type."""
    return one_line(e) if isinstance(e, InputError) else f"{type(e).__name__}: {one_line(e)}"

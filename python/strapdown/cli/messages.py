"""The library's fixes (errors.Fix) in the command line's words: its flags."""
from __future__ import annotations

from ..errors import Fix, Hint, InputError

# library keyword -> the flag that sets it on every command that has it
FLAGS = {"mag_ref": "--mag-ref", "rate": "--rate", "columns": "--columns",
         "gyr_unit": "--gyr-unit", "acc_unit": "--acc-unit", "mag_unit": "--mag-unit",
         "t_unit": "--time-unit", "frame": "--frame", "inflate": "--inflate", "force": "--force",
         "model": "--model", "topic": "--topic", "names": "--names", "format": "--format",
         "channels": "--channels", "scale": "--scale", "allow_outside": "--allow-outside",
         "lat": "--lat", "lon": "--lon", "gyro_start": "--gyro-start", "triad": "--triad"}
# hil and view read a trajectory without unit options: a unit is fixed in the header
HEADER_UNITS = {"gyr_unit": "gyr_x", "acc_unit": "acc_x", "mag_unit": "mag_x", "t_unit": "t"}


def fix_text(fix: Fix, units_in_header: bool = False) -> str:
    if units_in_header and fix.option in HEADER_UNITS:
        col = HEADER_UNITS[fix.option]
        return (f"label the column in the header: '{col} ({fix.value})'" if fix.verb != "drop"
                else f"label the column in the header with its unit: '{col} (...)'")
    flag = FLAGS.get(fix.option)
    if flag is None:
        return str(fix)
    return f"{fix.verb} {flag}" + (f" {fix.value}" if fix.value else "")


def _flag_first(message: str) -> str:
    # a message about one keyword starts with it ("rate must be ...", "columns: ..."):
    # on the command line it is about the flag
    head, sep, rest = message.partition(" ")
    key = head.rstrip(":")
    if key in FLAGS and sep:
        return FLAGS[key] + head[len(key):] + sep + rest
    return message


def render(msg, units_in_header: bool = False) -> str:
    """One line for an InputError or a warning, with its fix in flags."""
    if isinstance(msg, InputError):
        text = _flag_first(msg.message)
        return text + ("" if msg.fix is None else f": {fix_text(msg.fix, units_in_header)}")
    if isinstance(msg, Hint) and msg.fix is not None:
        cond = f"{msg.condition}, " if msg.condition else ""
        return f"{msg.message}: {cond}{fix_text(msg.fix, units_in_header)}"
    return str(msg)

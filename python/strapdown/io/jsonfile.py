"""Reading the project's small JSON files (noise, calibration, board config):
every failure becomes one InputError line."""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError


def read_json(path, what: str = "file"):
    """The parsed JSON document at `path`; `what` names it in the error."""
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except OSError as e:
        raise InputError(f"{p}: cannot read {what} ({e.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{p.name}: {what} is not JSON (binary data)") from None
    except json.JSONDecodeError as e:
        raise InputError(f"{p.name}: {what} is not JSON ({e.msg} at line {e.lineno})") from None


def jsonable(v):
    """v with numpy scalars and arrays as Python numbers and lists, and NaN/inf as None
    (JSON has no NaN)."""
    import numpy as np
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def write_json(path, obj, indent: int = 2) -> None:
    """obj (made jsonable) written whole or not at all."""
    from .atomic import write_text
    write_text(path, json.dumps(jsonable(obj), indent=indent, allow_nan=False) + "\n")

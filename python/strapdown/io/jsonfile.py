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

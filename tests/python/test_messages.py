"""Library messages name the library's keywords; the command line shows the same fix
as its flag (errors.Fix, cli/messages.py)."""
import ast
import re
from pathlib import Path

import numpy as np
import pytest

import strapdown
from strapdown.calibration import magcal
from strapdown.cli.main import main as cli
from strapdown.cli.messages import FLAGS, render
from strapdown.errors import Fix, Hint, InputError

PKG = Path(strapdown.__file__).parent
XIO = Path(__file__).resolve().parents[3] / "shared" / "data" / "xio" / "sensor_data.csv"
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z-]+")


def _strings(tree):
    docs = {id(n.body[0].value) for n in ast.walk(tree)
            if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))
            and n.body and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
    for n in ast.walk(tree):
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs:
            yield n.lineno, n.value


def test_no_library_message_names_a_cli_flag():
    """Every string of the library (outside cli/, docstrings aside) is free of `--flag`
    text; a message like 'give --mag-ref N E D' in attitude/reference.py fails here. A
    string that is one flag alone is an argument of the simulated board's own command
    line (board.firmware.harness_cmd), not a message."""
    hits = []
    for f in PKG.rglob("*.py"):
        rel = f.relative_to(PKG)
        if rel.parts[0] in ("cli", "view"):
            continue
        for line, text in _strings(ast.parse(f.read_text())):
            if FLAG.search(text) and not FLAG.fullmatch(text):
                hits.append(f"{rel}:{line}: {text.strip()[:60]}")
    assert not hits, hits


def test_fix_reads_as_keyword_in_the_library_and_as_flag_on_the_command_line():
    e = InputError("no finite sample in the first second", Fix("mag_ref", "N E D"))
    assert str(e) == "no finite sample in the first second: give mag_ref=N E D"
    assert render(e) == "no finite sample in the first second: give --mag-ref N E D"
    h = Hint("accelerometer norm is 0.98 m/s2", "if it is in g", Fix("acc_unit", "g", "pass"))
    assert h == "accelerometer norm is 0.98 m/s2: if it is in g, pass acc_unit=g"
    assert render(h) == "accelerometer norm is 0.98 m/s2: if it is in g, pass --acc-unit g"
    # hil/view have no unit options: the unit goes in the header
    assert "label the column in the header: 'acc_x (g)'" in render(h, units_in_header=True)
    # a message about one keyword is about its flag on the command line
    assert render(InputError("rate must be a positive number of Hz, got 0")).startswith("--rate must")
    assert set(FLAGS) >= {"mag_ref", "rate", "columns", "gyr_unit", "force", "model"}


def test_cli_shows_the_flag_of_a_library_error(tmp_path, capsys):
    p = tmp_path / "nan.csv"  # no finite mag in the first second: the reference needs a flag
    rows = "".join(f"{k * 0.01},0,0,0,0,0,-9.81,nan,nan,nan\n" for k in range(150))
    rows += "".join(f"{1.5 + k * 0.01},0,0,0,0,0,-9.81,20,0,40\n" for k in range(50))
    p.write_text("t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n" + rows)
    from strapdown.attitude.reference import mag_ref_from_rest
    t = np.arange(200) * 0.01
    mag = np.where(t[:, None] < 1.5, np.nan, [20.0, 0.0, 40.0])
    with pytest.raises(InputError) as e:
        mag_ref_from_rest(t, np.tile([0, 0, -9.81], (200, 1)), mag)
    assert "give mag_ref=N E D" in str(e.value) and "--" not in str(e.value)
    assert cli(["estimate", str(p), "-o", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "give --mag-ref N E D" in err and len(err.strip().splitlines()) == 1, err


def test_magcal_coverage_is_one_measure_and_force_falls_back_to_a_sphere():
    """The x-io log (a table-top rotation) has no ellipsoid solution: the refusal quotes the
    coverage the sphere fit reports (not a second measure around the samples' mean), and
    force=True gives the sphere fit with a warning instead of refusing again."""
    from strapdown import io
    rec = io.load(XIO)
    with pytest.raises(InputError) as e:
        magcal.fit(rec.mag)
    got = int(re.search(r"cover (\d+)%", str(e.value)).group(1))
    sphere = magcal.fit(rec.mag, model="sphere")
    assert got == round(100 * sphere.quality["coverage"])
    forced = magcal.fit(rec.mag, force=True)
    assert forced.model == "sphere" and any("as forced" in w for w in forced.warnings)

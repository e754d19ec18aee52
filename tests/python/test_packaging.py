"""Packaging facts a user relies on: one version everywhere, a licence, markers."""
import re
import subprocess
import sys
from pathlib import Path

import strapdown

REPO = Path(__file__).resolve().parents[2]


def test_one_version_everywhere():
    # __init__.py is the source; pyproject takes it from there, the Arduino
    # library (which cannot read it) must say the same
    props = (REPO / "library.properties").read_text()
    assert re.search(r"^version=(.+)$", props, re.M).group(1) == strapdown.__version__
    assert 'dynamic = ["version"]' in (REPO / "pyproject.toml").read_text()
    from importlib.metadata import version
    assert version("strapdown") == strapdown.__version__


def test_version_flag():
    out = subprocess.run([sys.executable, "-m", "strapdown.cli.main", "--version"],
                         capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"strapdown {strapdown.__version__}"


def test_licence_matches_metadata():
    assert (REPO / "LICENSE").read_text().startswith("MIT License")
    assert 'license = { text = "MIT" }' in (REPO / "pyproject.toml").read_text()


def test_arduino_library_is_avr_only():
    props = dict(line.split("=", 1) for line in (REPO / "library.properties").read_text().splitlines()
                 if "=" in line)
    assert props["architectures"] == "avr"


def test_markers_select_the_pure_tests():
    # the markers are attached by conftest.py: a hil test uses the built firmware (or lives
    # in a board module), and the pure selection has no hil, data, browser or node test
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", "hil",
                          str(REPO / "tests/python")], capture_output=True, text=True, cwd=REPO)
    hil = [line for line in out.stdout.splitlines() if "::" in line]
    assert any("test_hil.py" in h for h in hil) and any("test_view.py" in h for h in hil)
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m",
                          "not hil and not data and not browser and not node",
                          str(REPO / "tests/python")], capture_output=True, text=True, cwd=REPO)
    pure = [line for line in out.stdout.splitlines() if "::" in line]
    assert pure and not any(k in p for p in pure for k in (
        "test_hil.py", "test_accuracy_broad", "test_view_browser", "test_view_wasm",
        "test_js_", "test_hil_nan_rows"))

"""Shared fixtures. Real data is read in place from ../shared/data (CI has it
there too), never copied into the repository."""
import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("STRAPDOWN_SHARED", REPO.parent / "shared"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    d = SHARED / "data"
    if not d.is_dir():
        pytest.fail(f"shared data not found at {d} (set STRAPDOWN_SHARED)")
    return d


@pytest.fixture(scope="session")
def broad_dir(shared_data) -> Path:
    return shared_data / "broad"


@pytest.fixture(scope="session")
def xio_csv(shared_data) -> Path:
    return shared_data / "xio" / "sensor_data.csv"


@pytest.fixture(scope="session")
def built():
    """The firmware images (the default one with mekf, the paper's with ekf and ekf_rw) and
    the simavr harness, built once for every test of the board."""
    if shutil.which("avr-gcc") is None:
        pytest.fail("avr-gcc not installed (apt-get install gcc-avr avr-libc simavr libsimavr-dev "
                    "arduino-core-avr libelf-dev)")
    from strapdown.board import firmware as board_fw
    board_fw.build("mekf")
    board_fw.build("ekf")
    return True


# Markers for a contributor without the AVR toolchain, ../shared, Chromium or node
# (`pytest -m "not hil and not data and not browser and not node"`); `make test` runs and
# requires everything.
_DATA_FIXTURES = {"shared_data", "broad_dir", "xio_csv"}
_HIL_WORDS = ("hil", "board", "firmware")


def pytest_collection_modifyitems(config, items):
    for item in items:
        names = set(getattr(item, "fixturenames", ()))
        if names & _DATA_FIXTURES:
            item.add_marker(pytest.mark.data)
        module = item.path.name if hasattr(item, "path") else str(item.fspath)
        if "built" in names or any(w in module for w in _HIL_WORDS):
            item.add_marker(pytest.mark.hil)
        if "node" in names or "wasm" in module:
            item.add_marker(pytest.mark.node)

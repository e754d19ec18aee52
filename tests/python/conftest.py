"""Shared fixtures. Real data is read in place from ../shared/data (CI has it
there too), never copied into the repository."""
import os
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

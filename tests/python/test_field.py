"""Reference field against the models' published test values."""
import json
import subprocess
import sys

import numpy as np
import pytest

from strapdown.calibration.field import decimal_year, reference_field
from strapdown.errors import InputError

# NOAA NCEI, WMM2025_TEST_VALUES.txt (WMM2025 report): year, height km, lat, lon,
# X, Y, Z (nT), I, D (deg); table rounded to 0.1 nT and 0.01 deg
WMM2025 = [
    (2025.0, 0, 80, 0, 6521.6, 145.9, 54791.5, 83.21, 1.28),
    (2025.0, 0, 0, 120, 39677.8, -109.6, -10580.2, -14.93, -0.16),
    (2025.0, 0, -80, 240, 6117.5, 15751.9, -52022.5, -72.00, 68.78),
    (2025.0, 100, 80, 0, 6216.0, 92.4, 52598.8, 83.26, 0.85),
    (2025.0, 100, 0, 120, 37688.6, -96.2, -10152.1, -15.08, -0.15),
    (2025.0, 100, -80, 240, 5907.6, 14780.3, -49540.7, -72.19, 68.21),
    (2027.5, 0, 80, 0, 6500.8, 294.5, 54869.4, 83.24, 2.59),
    (2027.5, 0, 0, 120, 39701.6, -167.4, -10381.8, -14.65, -0.24),
    (2027.5, 0, -80, 240, 6200.7, 15730.3, -51783.7, -71.92, 68.49),
    (2027.5, 100, 80, 0, 6196.7, 233.8, 52670.5, 83.29, 2.16),
    (2027.5, 100, 0, 120, 37711.5, -148.7, -9969.8, -14.81, -0.23),
    (2027.5, 100, -80, 240, 5984.0, 14760.1, -49317.7, -72.10, 67.93),
]


@pytest.mark.parametrize("year, h, lat, lon, x, y, z, inc, dec", WMM2025)
def test_wmm2025_test_values(year, h, lat, lon, x, y, z, inc, dec):
    f = reference_field(lat, lon, h, year, model="wmm")
    assert (f.north, f.east, f.down) == pytest.approx((x, y, z), abs=0.06)
    assert f.inclination == pytest.approx(inc, abs=0.006)
    assert f.declination == pytest.approx(dec, abs=0.006)
    assert f.total == pytest.approx(np.sqrt(x * x + y * y + z * z), abs=0.1)


# IGRF-14 at 2025-01-13 (2025.03288), lat 0, lon 0: values of NOAA's online
# calculator as quoted in a public pyIGRF check script (X, Y, Z nT, D, I deg)
@pytest.mark.parametrize("h, x, y, z, dec, inc", [
    (0, 27455.6, -1924.6, -15996.8, -4.00974, -30.1659),
    (500, 21550.0, -1684.8, -10816.4, -4.47021, -26.58303),
])
def test_igrf14_values(h, x, y, z, dec, inc):
    f = reference_field(0, 0, h, "2025-01-13", model="igrf")
    assert (f.north, f.east, f.down) == pytest.approx((x, y, z), abs=0.5)
    assert f.declination == pytest.approx(dec, abs=0.002)
    assert f.inclination == pytest.approx(inc, abs=0.002)


@pytest.mark.parametrize("year, h, lat, lon, x, y, z, inc, dec", WMM2025[:6])
def test_igrf_and_wmm_agree_at_epoch(year, h, lat, lon, x, y, z, inc, dec):
    # two independently fitted models: same frame and sign conventions, agree to ~100 nT
    w = reference_field(lat, lon, h, year, model="wmm")
    i = reference_field(lat, lon, h, year, model="igrf")
    np.testing.assert_allclose(i.ned_nT, w.ned_nT, atol=150)


def test_units_and_frames():
    f = reference_field(52.51, 13.32, 0.05, "2026-06-01")   # Berlin (BROAD)
    assert 48000 < f.total < 51000 and 66 < f.inclination < 69 and 3 < f.declination < 7
    np.testing.assert_allclose(f.ned_uT, f.ned_nT / 1000)
    np.testing.assert_allclose(f.enu_uT(), [f.east / 1000, f.north / 1000, -f.down / 1000])


@pytest.mark.parametrize("lat", [90, -90])
def test_poles_finite_and_models_agree(lat):
    w = reference_field(lat, 0, 0, 2026.0, model="wmm")
    i = reference_field(lat, 0, 0, 2026.0, model="igrf")
    assert np.isfinite(i.ned_nT).all()
    np.testing.assert_allclose(i.ned_nT, w.ned_nT, atol=150)


def test_decimal_year():
    assert decimal_year("2025-01-01") == 2025.0
    assert decimal_year("2024-07-02") == pytest.approx(2024.5, abs=1e-9)  # leap year: day 183.0
    assert decimal_year(2027.5) == 2027.5


@pytest.mark.parametrize("kw, match", [
    (dict(lat=91, lon=0), "latitude"),
    (dict(lat=0, lon=0, alt_km=1500), r"altitude .* km"),
    (dict(lat=0, lon=0, date="2035-01-01"), "outside the IGRF validity 1900-2030: extrapolate with allow_outside"),
    (dict(lat=0, lon=0, date="2035-01-01", model="wmm"), "outside the WMM validity"),
    (dict(lat=0, lon=0, date="yesterday"), "bad date"),
    (dict(lat=0, lon=0, model="emm"), "unknown field model"),
])
def test_bad_input(kw, match):
    with pytest.raises(InputError, match=match):
        reference_field(**kw)


def test_cli_json():
    out = subprocess.run([sys.executable, "-m", "strapdown.cli.main", "field", "--lat", "80", "--lon",
                          "0", "--date", "2025.0", "--json"], capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert d["north"] == pytest.approx(6521.6, abs=0.06) and d["model"] == "wmm"
    bad = subprocess.run([sys.executable, "-m", "strapdown.cli.main", "field", "--lat", "95", "--lon",
                          "0"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "latitude" in bad.stderr


def test_auto_model_covers_any_date():
    # inside WMM2025's validity auto is the WMM; outside it IGRF-14, and says so
    w = reference_field(-23.66, -46.53, 0.76, "2026-06-01")
    assert w.model == "wmm"
    old = reference_field(-23.66, -46.53, 0.76, "2015-09-13")
    assert old.model == "igrf"
    i = reference_field(-23.66, -46.53, 0.76, "2015-09-13", model="igrf")
    assert np.allclose(old.ned_nT, i.ned_nT)


def test_readme_field_example(capsys):
    # the README's own example: a 2015 date (the paper's experiment)
    from strapdown.cli.main import main
    assert main(["field", "--lat", "-23.66", "--lon", "-46.53", "--alt", "0.76",
                 "--date", "2015-09-13"]) == 0
    out, err = capsys.readouterr()
    assert "IGRF-14" in out and "outside WMM2025" in err
    # forcing the WMM there is refused, and the message names the way out
    assert main(["field", "--lat", "-23.66", "--lon", "-46.53", "--date", "2015-09-13",
                 "--model", "wmm"]) == 2
    err = capsys.readouterr().err
    assert "outside the WMM validity" in err and "--model igrf" in err

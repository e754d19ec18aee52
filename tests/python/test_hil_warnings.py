"""What `strapdown hil` says about a run that did not go as configured."""
from test_hil import trajectory

from strapdown.cli.main import main


def test_rate_too_high_for_the_mode_is_said(tmp_path, built, capsys):
    """ekf_rw's step (~6.5 ms on the Uno) cannot keep a 200 Hz period: nearly every sample
    misses its deadline, and hil says so in one line with the fix; at 50 Hz it does not."""
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=3.0)
    out = tmp_path / "h.csv"
    assert main(["hil", str(traj), "-o", str(out), "--mode", "ekf_rw", "--rate", "200",
                 "--no-build"]) == 0
    err = capsys.readouterr().err
    warn = [ln for ln in err.splitlines() if "deadlines" in ln]
    assert len(warn) == 1 and "at 200 Hz" in warn[0] and "lower --rate" in warn[0], err
    assert main(["hil", str(traj), "-o", str(out), "--mode", "ekf_rw", "--rate", "50",
                 "--no-build"]) == 0
    assert "deadlines" not in capsys.readouterr().err
    assert out.read_text().startswith("# frame: ned\n")  # the board's frame from its CONFIG_ACK

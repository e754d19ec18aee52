"""strapdown hil: the real firmware on a simulated Uno (simavr) fed from a trajectory.

Builds the sketch and the harness if needed (make firmware hil-harness), sends the
configuration frame the PC would send (reference field, magnetometer calibration,
mode, rate), runs, decodes the UART capture, writes what the board read (SI) and
its quaternions, and compares them with a float64 run of the same C core on the
same samples at the board's own sample times.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from .common import setup_from_args
from ..pipeline import reference_choice
from .messages import render
from ..io import serial_protocol as sp

# the library this command runs (tests and benchmarks use it, not this module)
from ..board.compare import board_samples, compare, decode, host_params
from ..board.firmware import build, harness_cmd, harness_failed
IMU_PRESETS = ("ideal", "published", "datasheet")




def add_parser(sub) -> None:
    p = sub.add_parser("hil", help="run the firmware on a simulated board (simavr)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("trajectory", help="trajectory CSV (strapdown simulate output or any loadable log)")
    p.add_argument("-o", "--output", required=True, help="CSV: what the board read and estimated")
    p.add_argument("--mode", choices=list(sp.MODES), default="mekf",
                   help="board mode (default mekf, the board's own default; ekf, ekf_rw: the paper's image)")
    p.add_argument("--rate", type=int, default=50, help="board sample rate, Hz (default 50)")
    p.add_argument("--mag-ref", nargs=3, type=float, metavar=("N", "E", "D"),
                   help="reference field, uT (default: dip from the first second at rest)")
    p.add_argument("--frame", choices=["ned", "enu"], default=None,
                   help="navigation frame (default: the trajectory's, else NED)")
    p.add_argument("--triad", choices=["balanced", "gravity_first"], default="balanced")
    p.add_argument("--mag-offset", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="hard-iron offset sent to the board, uT")
    p.add_argument("--mag-soft", nargs=9, type=float, metavar="M",
                   help="soft-iron matrix sent to the board, row-major")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the trajectory's)")
    p.add_argument("--uart-dump", metavar="FILE", help="keep the board's UART bytes here")
    p.add_argument("--absent", choices=["acc", "gyr", "mag"], action="append",
                   help="simulate a missing chip (repeatable)")
    p.add_argument("--imu", choices=IMU_PRESETS, default="published",
                   help="the simulated chips' imperfections: ideal (none), published (default: "
                        "a real board's offsets, datasheet-typical scale and cross-axis errors, "
                        "noise), datasheet (every term drawn within the datasheets' limits, "
                        "board iron included)")
    p.add_argument("--seed", type=int, default=1, help="draw of the imperfections (default 1)")
    p.add_argument("--board-mag-hard", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="board hard iron in the simulated magnetometer, uT (body frame)")
    p.add_argument("--board-mag-soft", nargs=9, type=float, metavar="M",
                   help="board soft iron in the simulated magnetometer, row-major (body frame)")
    p.add_argument("--nack", nargs=3, action="append", metavar=("CHIP", "T0", "T1"),
                   help="fault: CHIP (acc, gyr, mag) does not answer from T0 to T1 s of board "
                        "time (repeatable)")
    p.add_argument("--stuck-bus", type=int, metavar="CLOCKS",
                   help="fault: at power-on a slave holds SDA low until CLOCKS (1..9) SCL "
                        "pulses clock it out")
    p.add_argument("--no-build", action="store_true", help="do not run make first")
    p.set_defaults(func=run)




def board_config(args, mag_ref_ned) -> dict:
    from ..attitude.reference import ned_to_frame
    frame = 1 if args.frame == "enu" else 0
    cfg = {"mode": args.mode, "rate_hz": args.rate, "frame": frame,
           "triad_method": 1 if args.triad == "gravity_first" else 0,
           "mag_ref": ned_to_frame(mag_ref_ned, args.frame).tolist()}
    if args.mag_offset:
        cfg["mag_offset"] = list(args.mag_offset)
    if args.mag_soft:
        cfg["mag_soft"] = list(args.mag_soft)
    return cfg












def simulate(args, rec, mag_ref_ned, workdir: Path):
    """Runs the harness; returns the UART bytes."""
    from ..recording import Recording, write_csv
    traj = workdir / "traj.csv"
    write_csv(Recording(rec.t, rec.gyr, rec.acc, rec.mag), traj)
    cfg = workdir / "config.bin"
    cfg.write_bytes(sp.config_frame(board_config(args, mag_ref_ned)))
    uart = Path(args.uart_dump) if args.uart_dump else workdir / "uart.bin"
    cmd = harness_cmd(args.mode, traj, cfg, uart, *harness_options(args))
    if args.duration is not None:
        if not args.duration > 0:
            raise InputError("--duration must be positive")
        cmd += ["--duration", str(args.duration)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise harness_failed(r.stderr)
    return uart.read_bytes(), r.stderr.strip()


def harness_options(args) -> list[str]:
    """The simulated board's chips and faults as hil_sim options."""
    cmd = []
    for chip in getattr(args, "absent", None) or []:
        cmd += ["--absent", chip]
    cmd += ["--imu", getattr(args, "imu", "published"), "--seed", str(getattr(args, "seed", 1))]
    if getattr(args, "board_mag_hard", None):
        cmd += ["--mag-hard", *map(str, args.board_mag_hard)]
    if getattr(args, "board_mag_soft", None):
        cmd += ["--mag-soft", *map(str, args.board_mag_soft)]
    for chip, t0, t1 in getattr(args, "nack", None) or []:
        if chip not in ("acc", "gyr", "mag"):
            raise InputError(f"--nack: unknown chip {chip!r} (acc, gyr, mag)")
        try:
            a, b = float(t0), float(t1)
        except ValueError:
            raise InputError(f"--nack {chip}: T0 and T1 must be numbers, got {t0!r} {t1!r}")
        if not (np.isfinite(a) and np.isfinite(b) and 0 <= a < b):
            raise InputError(f"--nack {chip}: needs 0 <= T0 < T1, got {t0} {t1}")
        cmd += ["--nack", chip, repr(a), repr(b)]
    if getattr(args, "stuck_bus", None) is not None:
        if not 1 <= args.stuck_bus <= 9:
            raise InputError("--stuck-bus takes 1..9 clocks")
        cmd += ["--stuck-bus", str(args.stuck_bus)]
    return cmd


def check_options(args) -> None:
    """The numbers sent to the board: finite, and a soft iron that can be applied."""
    if not 1 <= args.rate <= 500:
        raise InputError("--rate must be 1..500 Hz")
    for name in ("mag_ref", "mag_offset", "mag_soft", "board_mag_hard", "board_mag_soft"):
        v = getattr(args, name, None)
        if v is not None and not np.all(np.isfinite(v)):
            raise InputError(f"--{name.replace('_', '-')}: values must be finite numbers")
    if args.mag_ref is not None and not np.linalg.norm(args.mag_ref) > 0:
        raise InputError("--mag-ref must not be zero")
    if args.mag_soft is not None and abs(np.linalg.det(np.reshape(args.mag_soft, (3, 3)))) < 1e-12:
        raise InputError("--mag-soft: the soft-iron matrix is singular")




def run(args) -> int:
    from .. import io
    from ..attitude.reference import mag_ref_from_rest
    check_options(args)
    rec, notes = board_samples(io.load(args.trajectory))
    src = rec.meta.get("source", args.trajectory)
    for w in rec.meta.get("warnings", []):  # no unit options: a unit is fixed in the header
        print(f"strapdown hil: {src}: warning: {render(w, units_in_header=True)}", file=sys.stderr)
    for n in notes:
        print(f"strapdown hil: {src}: {n}", file=sys.stderr)
    args.frame = args.frame or getattr(rec, "frame", None) or "ned"
    mag_ref_ned, ref_src = reference_choice(setup_from_args(args), rec)
    if mag_ref_ned is None:  # the board needs a field: the one of the first second
        mag_ref_ned, _ = mag_ref_from_rest(rec.t, rec.acc, rec.mag)
    if not np.linalg.norm(mag_ref_ned) > 0:
        raise InputError("--mag-ref must not be zero")
    print(f"strapdown hil: frame {args.frame.upper()}, reference field N E D = "
          f"{' '.join(f'{v:.4g}' for v in mag_ref_ned)} uT ({ref_src})")
    if not args.no_build:
        build(args.mode)
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        data, sim_log = simulate(args, rec, mag_ref_ned, Path(tmp))
    rows, dec, conv = decode(data)
    st = dec.stats()
    if conv.config is None:
        raise InputError(f"the board sent no configuration acknowledgement ({sim_log})")
    if conv.hello and not conv.hello["modes"] >> sp.MODES[args.mode] & 1:
        raise InputError(f"this firmware image has no {args.mode} mode")
    if conv.config["source"] != "frame":
        raise InputError(f"the board did not take the configuration frame (source "
                         f"{conv.config['source']})")
    if not rows:
        raise InputError("the board sent no samples (trajectory shorter than the start-up?)")
    t_off = float(rec.t[0])
    from ..io.atomic import atomic_write
    with atomic_write(args.output, newline="") as fh:
        w = sp.LogWriter(fh, t_offset=t_off, conv=conv)
        for r in rows:
            w.write(r)
    t = np.array([r["t"] for r in rows])
    print(f"strapdown hil: {len(rows)} samples in {t[-1] - t[0]:.2f} s at {args.rate} Hz, mode "
          f"{args.mode}; frames {st['frames']}, dropped {st['dropped']}, corrupted "
          f"{st['corrupted']}; missed deadlines {rows[-1]['missed']} ({time.time() - t0:.1f} s wall)")
    missed = int(rows[-1]["missed"])
    if missed > max(2, len(rows) // 100):  # more than 1 %: the rate is too high for the mode
        print(f"strapdown hil: warning: the board missed {missed} of {len(rows)} deadlines at "
              f"{args.rate} Hz: mode {args.mode}'s sample does not fit its "
              f"{1e3 / args.rate:.1f} ms period; lower --rate", file=sys.stderr)
    import re
    m = re.search(r"stack peak (\d+) B \(RAM free at the peak (-?\d+) B", sim_log)
    if m:
        print(f"  stack peak {m.group(1)} B, RAM free at the peak {m.group(2)} B (of 2048)")
    for line in sim_log.splitlines():
        if line.startswith("hil_sim: I2C") or line.startswith("hil_sim: stuck bus cleared"):
            print("  " + line[len("hil_sim: "):])
    if conv.hello and conv.hello["chips"] != 7:
        missing = [n for b, n in ((1, "ADXL345"), (2, "ITG-3200"), (4, "HMC5883L"))
                   if not conv.hello["chips"] & b]
        print(f"  identity check failed: {', '.join(missing)}")
    if args.mode == "raw":
        return 0
    if not any(np.all(np.isfinite(r["q"])) for r in rows):
        print(f"  no on-board estimate (flags {rows[-1]['flags']:#04x}, status "
              f"{rows[-1]['status']:#04x})")
        return 0
    # the board's mekf mode runs with its defaults (modes.c); the EKFs take the config's
    params = host_params(conv.config) if args.mode in ("ekf", "ekf_rw") else {}
    res = compare(rows, args.mode, args.frame, mag_ref_ned, args.triad, params, rec, t_off)
    busy = np.array([r["busy_us"] for r in rows])
    print(f"  on-board step {np.median(busy):.0f} us median, {busy.max()} us max "
          f"(period {1e6 / args.rate:.0f} us)")
    print(f"  on-board float32 vs host float64: max {res['max_deg']:.4f} deg, "
          f"rms {res['rms_deg']:.4f} deg over {res['n']} samples")
    if "truth_rms_deg" in res:
        print(f"  on-board vs truth: rms {res['truth_rms_deg']:.3f} deg, "
              f"max {res['truth_max_deg']:.3f} deg (after the first second)")
    return 0



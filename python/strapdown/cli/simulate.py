"""`strapdown simulate`: a simulated IMU log with truth, in the canonical CSV."""
from __future__ import annotations

import math
import sys

from ..errors import InputError


# Values are parsed in run(), not by argparse types, so a bad value gives the
# project's one-line InputError (exit 2) rather than argparse's usage dump.
def _number(text, name: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{name}: not a number: {text!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{name}: not a finite number: {text!r}")
    return v


def _numbers(values, name: str):
    return None if values is None else [_number(v, name) for v in values]


def add_parser(sub) -> None:
    p = sub.add_parser("simulate", help="simulate an IMU log with truth (paper test, static, random)",
                       description="Simulate a trajectory and the SEN-10724 sensors (defaults: the "
                       "paper's Tables 1-2 and the chips' resolutions); writes the canonical CSV "
                       "with truth q_w..q_z.")
    p.add_argument("--profile", default="paper", help="paper (default), static or random")
    p.add_argument("--rate", default=40.0, help="sample rate, Hz (default 40)")
    p.add_argument("--duration", default=None,
                   help="e.g. 60, 90s, 30min, 4h (default: 60 s; the paper's motion needs 60 s)")
    p.add_argument("--seed", default="0", help="random seed, integer >= 0 (default 0)")
    p.add_argument("--noise", metavar="FILE", default=None,
                   help="noise JSON written by `strapdown allan` (default: the paper's tables)")
    p.add_argument("--clean", action="store_true", help="ideal sensors: no noise, no rounding")
    p.add_argument("--frame", default="ned", help="navigation frame: ned (default) or enu")
    p.add_argument("--mag-ref", nargs=3, metavar=("N", "E", "D"),
                   help="reference field, uT, north east down (default: WMM at the paper's site)")
    p.add_argument("--attitude", nargs=3, metavar=("ROLL", "PITCH", "YAW"),
                   default=(0.0, 0.0, 0.0), help="static profile attitude, degrees")
    p.add_argument("--lin-acc", default=0.0,
                   help="random profile: RMS translational acceleration per axis, m/s^2")
    p.add_argument("--gyr-bias", nargs=3, metavar=("X", "Y", "Z"),
                   help="constant gyro bias, rad/s")
    p.add_argument("--acc-bias", nargs=3, metavar=("X", "Y", "Z"),
                   help="constant accelerometer bias, m/s^2")
    p.add_argument("--hard-iron", nargs=3, metavar=("X", "Y", "Z"),
                   help="magnetometer hard-iron offset, uT")
    p.add_argument("--soft-iron", nargs=9, metavar="M",
                   help="magnetometer soft-iron matrix, 9 numbers row-major")
    p.add_argument("-o", "--output", help="output CSV (required)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..recording import write_csv
    from ..sensors import simulate

    if not args.output:
        raise InputError("give the output file with -o FILE")
    try:
        seed = int(args.seed)
    except ValueError:
        raise InputError(f"--seed: not an integer: {args.seed!r}") from None
    if args.clean and args.noise:
        raise InputError("--clean and --noise exclude each other")
    noise = "none" if args.clean else args.noise
    rec = simulate(args.profile, rate=_number(args.rate, "--rate"), duration=args.duration, seed=seed,
                   noise=noise, frame=args.frame, mag_ref=_numbers(args.mag_ref, "--mag-ref"),
                   attitude=_numbers(args.attitude, "--attitude"),
                   lin_acc=_number(args.lin_acc, "--lin-acc"),
                   gyr_bias=_numbers(args.gyr_bias, "--gyr-bias"),
                   acc_bias=_numbers(args.acc_bias, "--acc-bias"),
                   hard_iron=_numbers(args.hard_iron, "--hard-iron"),
                   soft_iron=_numbers(args.soft_iron, "--soft-iron"))
    try:
        write_csv(rec, args.output)
    except OSError as e:
        raise InputError(f"cannot write {args.output}: {e.strerror}") from None
    m = rec.meta
    print(f"wrote {args.output}: {len(rec)} samples, {m['duration']:g} s at {m['rate']:g} Hz, "
          f"profile {m['profile']}, noise {m['sensors']['source']}, frame {m['frame']}",
          file=sys.stderr)
    return 0

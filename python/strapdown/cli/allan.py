"""strapdown allan: Allan deviation and noise identification of a static log
(the paper's section 4.1, Tables 1-2, Fig. 2)."""
from __future__ import annotations

import sys

from ..duration import parse_duration
from ..errors import InputError
from .messages import render

EPILOG = """examples:
  strapdown allan static.csv -o allan.json --plot allan.png
  strapdown allan static.csv --taus 20 --max-tau 1h --kalibr imu.yaml --inflate 2
  cat log.f32 | strapdown allan - --format f32le --channels 6 --rate 1000
"""


def add_parser(sub):
    p = sub.add_parser("allan", help="Allan deviation and noise parameters of a static recording",
                       description=__doc__, epilog=EPILOG,
                       formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="IN", help="CSV, .npy, BROAD .mat, raw file, or - for stdin")
    p.add_argument("--rate", type=float, help="sample rate in Hz (default: from the time column/file)")
    p.add_argument("--columns", help="columns to analyse: names (gyr_x,...), groups (gyr,acc,mag) "
                   "or indices (default: all sensor columns)")
    p.add_argument("--taus", default="octave", help="tau grid: octave (default) or K points per decade")
    p.add_argument("--max-tau", help="longest tau (s, or with min/h suffix; the paper: 1h of 4h)")
    p.add_argument("-o", "--output", metavar="allan.json", help="write the noise parameters (JSON)")
    p.add_argument("--kalibr", metavar="imu.yaml", help="write a Kalibr IMU noise file")
    p.add_argument("--inflate", type=float, default=1.0, help="factor on the Kalibr noise values")
    p.add_argument("--rostopic", default="/imu0", help="rostopic written to the Kalibr file")
    p.add_argument("--plot", metavar="allan.png", help="log-log plot per sensor (like the paper's Fig. 2)")
    p.add_argument("--format", default="auto", help="auto, csv, npy, mat, f32le, f64le, i16le")
    p.add_argument("--channels", type=int, help="channels per row of raw input")
    p.add_argument("--names", help="channel names for raw/.npy input (default by count: 9 = gyr, acc, "
                   "mag; 6 = gyr, acc; 3 = gyr)")
    p.add_argument("--scale", help="factor(s) from raw values to SI units (e.g. i16 counts)")
    p.add_argument("--terms", default="Q,N,B,K,R", help="noise terms to fit (default Q,N,B,K,R)")
    p.add_argument("--memory", type=float, default=96, help="engine memory budget in MB (default 96)")
    p.add_argument("--threads", type=int, default=1, help="threads (channel groups) for the engine")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ..analysis import noise as nz
    from ..analysis.streams import allan_from_source, open_source

    taus = args.taus
    if not (taus == "octave" or str(taus).isdigit()):
        raise InputError(f"--taus: use 'octave' or a number of points per decade, got {taus!r}")
    max_tau = parse_duration(args.max_tau, "--max-tau") if args.max_tau is not None else None
    if args.rate is not None and not args.rate > 0:
        raise InputError(f"--rate must be positive, got {args.rate}")
    terms = tuple(t.strip().upper() for t in args.terms.split(",") if t.strip())
    bad = [t for t in terms if t not in nz.TERMS]
    if bad or not terms:
        raise InputError(f"--terms: unknown term(s) {', '.join(bad)} (use Q, N, B, K, R)")
    if not args.memory > 1 or args.memory == float("inf"):
        raise InputError(f"--memory must be a number of MB above 1, got {args.memory}")
    if args.threads < 1:
        raise InputError(f"--threads must be >= 1, got {args.threads}")
    if not 0 < args.inflate < float("inf"):  # checked before any output is written
        raise InputError(f"--inflate must be positive, got {args.inflate}")
    src = open_source(args.input, fmt=args.format, channels=args.channels, rate=args.rate,
                      names=args.names, scale=args.scale)
    src = src.select(args.columns)
    res, warnings = allan_from_source(src, taus, max_tau, rate_given=args.rate is not None,
                                      progress=not args.no_progress, memory=int(args.memory * 2**20),
                                      threads=args.threads)
    for w in warnings:
        print(f"strapdown allan: warning: {render(w, units_in_header=True)}", file=sys.stderr)  # no unit flags
    noise = nz.identify(res, terms=terms)
    groups = [d for d in noise.values() if isinstance(d, dict) and all(t in d for t in terms)]
    if not any(v is not None for d in groups for t in terms for v in d[t]):
        raise InputError(f"{src.name}: no noise term identified in any channel from {res.samples} "
                         f"samples ({res.samples / res.rate:.3g} s): the record is too short")
    noise["source"] = src.name
    print(f"{src.name}: {res.samples} samples at {res.rate:.6g} Hz, tau {res.tau[0]:.4g} .. "
          f"{res.tau[-1]:.4g} s ({len(res.tau)} points)")
    print(nz.table(noise))
    if args.output:
        nz.save_noise(noise, args.output)
        print(f"wrote {args.output}")
    if args.kalibr:
        nz.kalibr_yaml(noise, args.kalibr, inflate=args.inflate, rostopic=args.rostopic)
        print(f"wrote {args.kalibr}")
    if args.plot:
        written = nz.plot(nz.refined_intervals(res, noise), noise, args.plot)
        print(f"wrote {written}")
    return 0

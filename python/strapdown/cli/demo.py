"""`strapdown demo [-o DIR]`: the paper's experiment on simulated data."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run the paper's experiment on simulated data",
                       description="Simulates the paper's test motion, runs every filter, writes "
                       "CSVs, figures and a table of errors against truth.")
    p.add_argument("-o", "--output", default="results", help="output directory (default results)")
    p.add_argument("--seed", type=int, default=1, help="random seed of the simulation")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from ..demo import format_table, run_demo
    from ..errors import InputError
    # checked before any work: the demo writes its first files minutes before the last
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    rows = run_demo(args.output, seed=args.seed)
    print(format_table(rows))
    print(f"results in {args.output}/ (CSVs, *_attitude.png, errors.md, errors.json)")
    return 0

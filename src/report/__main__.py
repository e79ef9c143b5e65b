"""``python -m src.report SWEEP_DIR [--out DIR] [--no-plots]``: the report of any sweep folder."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Sequence

from ..errors import run_or_exit
from .render import write_report


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m src.report",
        description="Summarise a sweep: report.md (tables, gains, plots), report.csv and gains.csv, from every "
                    "job's metrics.json and .hydra/overrides.yaml under SWEEP_DIR.")
    p.add_argument("sweep_dir", metavar="SWEEP_DIR",
                   help="a sweep folder (outputs/multirun/<date>/<time>) or any folder above several")
    p.add_argument("--out", metavar="DIR", default=None, help="where to write the report (default: SWEEP_DIR)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    args = p.parse_args(argv)
    root = Path(args.sweep_dir)
    if not root.is_dir():
        print(f"error: {root} is not a folder", file=sys.stderr)
        return 2
    cmd = " ".join(["python -m src.report", *(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))])
    try:
        path = run_or_exit(write_report, root, args.out, command=cmd, plots=not args.no_plots)
    except SystemExit as exc:         # the error line is printed: the status is main's return value
        return int(exc.code)
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

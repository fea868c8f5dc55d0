"""`camt`: the project's command line.

camt fmu-env [--format sh|env]     environment for non-Python FMI hosts (eval "$(camt fmu-env)")
camt build-fmus [--out DIR]        build CamtPlant.fmu and ShiftController.fmu (= make fmus)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="camt", description="clutchless-AMT co-simulation")
    sub = parser.add_subparsers(dest="command", required=True)
    env = sub.add_parser("fmu-env", help="print the environment non-Python FMI hosts need")
    env.add_argument("--format", choices=("sh", "env"), default="sh")
    build = sub.add_parser("build-fmus", help="build the FMUs and validate them with fmpy")
    build.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)

    if args.command == "fmu-env":
        from .fmu_env import fmu_environment, render

        try:
            print(render(fmu_environment(), args.format))
        except RuntimeError as exc:
            print(f"camt fmu-env: {exc}", file=sys.stderr)
            return 1
        return 0
    if args.command == "build-fmus":
        from fmus.build import main as build_main

        return build_main([] if args.out is None else ["--out", str(args.out)])
    return 2


if __name__ == "__main__":
    sys.exit(main())

"""The `srs-drake` command line."""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_bench(args) -> int:
    from . import bench

    sections = args.section or None
    unknown = set(sections or ()) - set(bench.SECTIONS)
    if unknown:
        print(
            f"srs-drake bench: unknown section(s) {sorted(unknown)}; "
            f"known: {sorted(bench.SECTIONS)}",
            file=sys.stderr,
        )
        return 2
    results = bench.run(quick=args.quick, sections=sections, progress=_stderr)
    print(bench.format_table(results))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2, sort_keys=True)
    return 0


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="srs-drake",
        description="Whole-arm collision avoidance for 7-DoF S-R-S arms (RVG + vOTG + "
        "analytic IK) on Drake.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser(
        "bench",
        help="speed figures, each next to its peer measured in the same run",
        description="Measures every benchmark row next to its peer in the same run "
        "(medians of repeats) and prints a table.",
    )
    b.add_argument("--quick", action="store_true", help="fewer targets and repeats")
    b.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    b.add_argument(
        "--section", action="append", metavar="NAME", help="run only this section (repeatable)"
    )
    b.set_defaults(func=_cmd_bench)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

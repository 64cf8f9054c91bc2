"""`srs-drake bench`: the speed figures, each next to its peer measured in the same run."""

from __future__ import annotations

import sys

from srs_drake.tools.commands.common import (
    JSON_OUT,
    add_command,
    require_extra,
    stderr,
    write_json_if_asked,
)


def add_parsers(sub) -> None:
    add_command(
        sub,
        "bench",
        help="speed figures, each next to its peer measured in the same run",
        description="Measures every benchmark row next to its peer in the same run "
        "(medians of repeats) and prints a table.",
        options=(
            (("--quick",), {"action": "store_true", "help": "fewer targets and repeats"}),
            JSON_OUT,
            (("--section",), {"action": "append", "metavar": "NAME", "help": "only this section"}),
        ),
        func=cmd_bench,
    )


def cmd_bench(args) -> int:
    from srs_drake.tools import bench

    sections = args.section or None
    unknown = set(sections or ()) - set(bench.SECTIONS)
    if unknown:
        print(
            f"srs-drake bench: unknown section(s) {sorted(unknown)}; "
            f"known: {sorted(bench.SECTIONS)}",
            file=sys.stderr,
        )
        return 2
    if any(s in (sections or bench.SECTIONS) for s in ("votg",)):
        require_extra("ruckig", "bench")
    results = bench.run(quick=args.quick, sections=sections, progress=stderr)
    print(bench.format_table(results))
    write_json_if_asked(args, dict(sorted(results.items())))
    return 0

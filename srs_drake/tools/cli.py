"""The `srs-drake` command line: the parser built from the command families
(srs_drake.tools.commands, one module each) and `main`, which maps a refused input to
exit 2 in one line. Run as `srs-drake` or `python -m srs_drake.tools.cli` (the processes
of a real arm start their children that way)."""

from __future__ import annotations

import argparse
import sys

from srs_drake.tools.commands import analyze, bench, campaign, diagram, real_arm, run
from srs_drake.tools.commands.common import MissingExtra

EXIT_CODES = "exit codes: 0 done, 2 bad input (one line naming it), 1 an internal error"
BAD_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    from srs_drake import __version__

    parser = argparse.ArgumentParser(
        prog="srs-drake",
        description="Whole-arm collision avoidance for 7-DoF S-R-S arms (RVG + vOTG + "
        "analytic IK) on Drake.",
        epilog=EXIT_CODES,
    )
    parser.add_argument("--version", action="version", version=f"srs-drake {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    # In this order in the help.
    for family in (bench, run, analyze, campaign):
        family.add_parsers(sub)
    real_arm.add_parsers(sub, EXIT_CODES)
    diagram.add_parsers(sub)
    return parser


def main(argv=None) -> int:
    """Exit codes: 0 done, 2 bad input (one line naming it), 1 an internal error."""
    from srs_drake.assembly.scenario import ScenarioError, one_line
    from srs_drake.core.checks import ParameterError
    from srs_drake.plant.arm_description import ModelError
    from srs_drake.tools.campaign.config import CampaignError

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # the real-arm commands start their second process with it
    try:
        return args.func(args)
    except (ScenarioError, CampaignError, ParameterError, ModelError, MissingExtra) as e:
        print(f"srs-drake {args.command}: {one_line(e)}", file=sys.stderr)
        return BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

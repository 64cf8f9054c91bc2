"""What several command families share: the option specs, so that an option reads the
same wherever it appears, and the helpers for overrides, progress and optional extras."""

from __future__ import annotations

import sys

from srs_drake.tools.outputs import write_json

SCENARIOS_HELP = "scenario file or shipped name: paper (default), beyond, iiwa"
SET_HELP = "override a key of the file (dotted, the value in YAML; repeatable)"

# Options as (flags, keyword arguments) pairs, given to add_command.
SCENARIOS = (("--scenarios",), {"metavar": "FILE", "help": SCENARIOS_HELP})
OVERRIDES = (
    (("--set",), {"action": "append", "metavar": "KEY=VALUE", "help": SET_HELP}),
    (("--scenario-text",), {"metavar": "YAML", "help": "YAML merged over the file"}),
)
JSON_OUT = (("--json",), {"metavar": "FILE", "help": "also write the results as JSON"})
# Where a campaign's rows are computed (sweep, tune, oracle).
DASK_OPTIONS = (
    (("--workers",), {"type": int, "default": 2, "help": "local worker processes (default 2)"}),
    (("--scheduler",), {"metavar": "ADDRESS", "help": "an existing Dask scheduler"}),
)


def describe(func) -> str:
    """A command's description for --help: its handler's docstring (argparse reflows it),
    so that what a command does is said once, where it is done."""
    return " ".join(func.__doc__.split())


def add_command(sub, name: str, *, options=(), func, **parser_kwargs):
    """One subcommand: its parser (help, description, epilog: as add_parser takes them),
    its options as (flags, keyword arguments) pairs, so that a shared option is one tuple
    instead of a repeated add_argument call, and its handler (args.func)."""
    parser = sub.add_parser(name, **parser_kwargs)
    for flags, kwargs in options:
        parser.add_argument(*flags, **kwargs)
    parser.set_defaults(func=func)
    return parser


def overrides(args):
    """The --set and --scenario-text of a command, as the loaders take them."""
    from srs_drake.assembly.scenario import Overrides

    return Overrides(list(args.set or []), args.scenario_text)


def write_json_if_asked(args, obj, scenario=None) -> None:
    """--json FILE: the results as strict JSON with provenance (nothing without it)."""
    if args.json:
        write_json(args.json, obj, scenario)


def stderr(msg: str) -> None:
    """Progress goes to stderr, so that stdout holds only the results."""
    print(msg, file=sys.stderr, flush=True)


class MissingExtra(RuntimeError):
    """A command needs an optional extra that is not installed (exit 2: the user's
    environment, not an internal error)."""


def require_extra(module: str, extra: str) -> None:
    """Refuses, before any work, a command whose optional extra is missing, naming the
    pip command that installs it."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise MissingExtra(
            f"this command needs the '{extra}' extra ({module} is not installed): "
            f"python3 -m pip install 'srs-drake[{extra}]'"
        )

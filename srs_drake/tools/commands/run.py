"""`srs-drake run` and `srs-drake list`: the scenarios of a file, simulated with their
baselines (metrics, figures, log, replay and the summary table), or listed."""

from __future__ import annotations

import sys

from srs_drake.tools.commands.common import (
    OVERRIDES,
    SCENARIOS,
    add_command,
    overrides,
    stderr,
)

RATE = "the live view's real-time rate (default 1)"


def add_parsers(sub) -> None:
    add_command(
        sub,
        "run",
        help="run scenarios (default: the paper's four experiments) with their baselines",
        description="Simulates each scenario with avoidance and without (the baseline), "
        "writes OUT/NAME/{metrics.json, trajectories.png, clearance.png, replay.html, "
        "log.npz} and OUT/summary.md, and prints the summary table.",
        options=(
            (
                ("names",),
                {"nargs": "*", "metavar": "NAME", "help": "scenario names (default: all)"},
            ),
            SCENARIOS,
            (("--out",), {"default": "results", "metavar": "DIR", "help": "output folder"}),
            (("--duration",), {"type": float, "metavar": "S", "help": "override the duration (s)"}),
            (("--no-baseline",), {"action": "store_true", "help": "skip the baseline runs"}),
            (("--no-replay",), {"action": "store_true", "help": "skip the Meshcat replay.html"}),
            (("--meshcat",), {"action": "store_true", "help": "a live view (URL printed once)"}),
            (("--realtime-rate",), {"type": float, "default": 1.0, "metavar": "R", "help": RATE}),
            (("--wait",), {"action": "store_true", "help": "keep the live view open afterwards"}),
            *OVERRIDES,
        ),
        func=cmd_run,
    )
    add_command(
        sub, "list", help="list the scenarios of a file", options=(SCENARIOS,), func=cmd_list
    )


def cmd_list(args) -> int:
    from srs_drake.assembly.scenario import ScenarioError, load_scenarios, resolve_scenarios_path

    path = resolve_scenarios_path(args.scenarios)
    try:
        scenarios = load_scenarios(path)
    except ScenarioError as e:
        print(f"srs-drake: {e}", file=sys.stderr)
        return 2
    for name, s in scenarios.items():
        print(f"{name:<16} {s.duration:5.1f} s  {s.description}")
    return 0


def _scenarios(args) -> dict:
    """The scenarios asked for (default: all of the file), each arm checked, so that a
    missing name or a model problem is refused before anything is written."""
    from srs_drake.assembly.diagram import check_arm
    from srs_drake.assembly.scenario import (
        ScenarioError,
        load_scenario,
        load_scenarios,
        resolve_scenarios_path,
    )

    if args.duration is not None and not args.duration > 0:
        raise ScenarioError(f"--duration must be > 0, got {args.duration}")
    if not args.realtime_rate > 0:
        raise ScenarioError(f"--realtime-rate must be > 0, got {args.realtime_rate}")
    if args.names:  # load_scenario's error names the file's scenarios
        scenarios = {n: load_scenario(n, args.scenarios, overrides(args)) for n in args.names}
    else:
        scenarios = load_scenarios(resolve_scenarios_path(args.scenarios), overrides(args))
    for s in scenarios.values():
        check_arm(s)
        if args.duration is not None:
            s.duration = args.duration
    return scenarios


def cmd_run(args) -> int:
    from pathlib import Path

    from srs_drake.assembly.simulate import run_scenario
    from srs_drake.tools import report
    from srs_drake.tools.outputs import write_log

    scenarios = _scenarios(args)
    meshcat = None
    if args.meshcat:
        meshcat = _quiet_meshcat()
        print(f"meshcat: {meshcat.web_url()}", flush=True)
    elif not args.no_replay:
        meshcat = _quiet_meshcat()
    out = Path(args.out)
    results = []
    for name in args.names or list(scenarios):
        if meshcat is not None:
            meshcat.Delete()
        rate = args.realtime_rate if args.meshcat else None
        result = run_scenario(
            scenarios[name], baseline=not args.no_baseline, meshcat=meshcat, realtime_rate=rate
        )
        folder = out / name
        folder.mkdir(parents=True, exist_ok=True)
        report.write_metrics(result, folder)
        write_log(folder / "log.npz", result.logs, result.baseline_logs)
        report.plot_trajectories(result, folder / "trajectories.png")
        report.plot_clearance(result, folder / "clearance.png")
        if meshcat is not None and not args.no_replay:
            (folder / "replay.html").write_text(meshcat.StaticHtml())
        results.append(result)
        stderr(f"{name}: wrote {folder}")
    table = report.summary_table(results)
    (out / "summary.md").write_text("# srs-drake run\n\n" + table)
    print(table)
    if args.meshcat and args.wait:
        _wait(meshcat)
    return 0


def _quiet_meshcat():
    """A Meshcat on the loopback, without Drake's "listening" line."""
    import logging

    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    # The IPv4 loopback, not "localhost": another server may hold localhost's IPv4 port
    # while this one gets the IPv6 one, and a browser would reach the wrong one.
    params.host = "127.0.0.1"
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)
    try:
        return Meshcat(params)
    finally:
        drake_log.setLevel(level)


def _wait(meshcat) -> None:
    """Keeps the live view served until Ctrl+C (--wait), so that it can be looked at
    after the runs end."""
    import time

    print(f"meshcat: still serving {meshcat.web_url()}; Ctrl+C to stop", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass

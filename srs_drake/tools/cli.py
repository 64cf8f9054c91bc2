"""The `srs-drake` command line."""

from __future__ import annotations

import argparse
import sys

from srs_drake.tools.outputs import dumps, provenance, write_json


def _cmd_bench(args) -> int:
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
        _require_extra("ruckig", "bench")
    results = bench.run(quick=args.quick, sections=sections, progress=_stderr)
    print(bench.format_table(results))
    if args.json:
        write_json(args.json, dict(sorted(results.items())))
    return 0


def _cmd_list(args) -> int:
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


def _overrides(args):
    from srs_drake.assembly.scenario import Overrides

    return Overrides(list(args.set or []), args.scenario_text)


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


def _cmd_run(args) -> int:
    from pathlib import Path

    from srs_drake.assembly.diagram import check_arm
    from srs_drake.assembly.scenario import ScenarioError, load_scenarios, resolve_scenarios_path
    from srs_drake.assembly.simulate import run_scenario
    from srs_drake.tools import report

    if args.duration is not None and not args.duration > 0:
        raise ScenarioError(f"--duration must be > 0, got {args.duration}")
    if not args.realtime_rate > 0:
        raise ScenarioError(f"--realtime-rate must be > 0, got {args.realtime_rate}")
    path = resolve_scenarios_path(args.scenarios)
    scenarios = load_scenarios(path, _overrides(args))
    names = args.names or list(scenarios)
    missing = [n for n in names if n not in scenarios]
    if missing:
        raise ScenarioError(f"{path}: no scenario named {missing}; it has {sorted(scenarios)}")
    for name in names:  # every model problem before anything is written
        check_arm(scenarios[name])
    meshcat = None
    if args.meshcat:
        meshcat = _quiet_meshcat()
        print(f"meshcat: {meshcat.web_url()}", flush=True)
    elif not args.no_replay:
        meshcat = _quiet_meshcat()
    out = Path(args.out)
    results = []
    for name in names:
        s = scenarios[name]
        if args.duration is not None:
            s.duration = args.duration
        if meshcat is not None:
            meshcat.Delete()
        rate = args.realtime_rate if args.meshcat else None
        result = run_scenario(s, baseline=not args.no_baseline, meshcat=meshcat, realtime_rate=rate)
        folder = out / name
        folder.mkdir(parents=True, exist_ok=True)
        report.write_metrics(result, folder)
        report.write_log(result, folder)
        report.plot_trajectories(result, folder / "trajectories.png")
        report.plot_clearance(result, folder / "clearance.png")
        if meshcat is not None and not args.no_replay:
            (folder / "replay.html").write_text(meshcat.StaticHtml())
        results.append(result)
        _stderr(f"{name}: wrote {folder}")
    table = report.summary_table(results)
    (out / "summary.md").write_text("# srs-drake run\n\n" + table)
    print(table)
    if args.meshcat and args.wait:
        _wait(meshcat)
    return 0


def _wait(meshcat) -> None:
    import time

    print(f"meshcat: still serving {meshcat.web_url()}; Ctrl+C to stop", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass


def _cmd_sweep(args) -> int:
    from pathlib import Path

    from srs_drake.tools.campaign import (
        CampaignError,
        check_out_dir,
        load_campaign,
        resolve_campaign_path,
        run_campaign,
        run_one,
        write_report,
    )

    config = load_campaign(resolve_campaign_path(args.config), _overrides(args))
    from srs_drake.assembly.diagram import check_arm

    check_arm(config.scenario)  # a model problem before any row is computed
    if args.runs is not None:
        if args.runs < 1:
            raise CampaignError(f"--runs must be >= 1, got {args.runs}")
        config.runs = args.runs
    if args.run is not None:  # recompute one row, e.g. to check that it reproduces
        method = args.method or config.methods[0]
        if method not in config.methods:
            raise CampaignError(f"--method must be one of {config.methods}, got {method!r}")
        row = dict(run_one(config, args.run, method), provenance=provenance(config))
        print(dumps(row, indent=2))
        return 0
    if args.workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {args.workers}")
    out = Path(args.out)
    if not args.report_only:
        _require_extra("distributed", "sweep")
        check_out_dir(config, out)
        counts = run_campaign(
            config,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            limit=args.limit,
            progress=_stderr,
        )
        _stderr(
            f"sweep: {counts['computed']} rows computed ({counts['failed']} failed), "
            f"{counts['skipped']} already in {out / 'results.csv'}"
        )
    table, _ = write_report(config, out)
    print(table)
    print(f"report: {out / 'report.md'}")
    return 0


class MissingExtra(RuntimeError):
    """A command needs an optional extra that is not installed."""


def _require_extra(module: str, extra: str) -> None:
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise MissingExtra(
            f"this command needs the '{extra}' extra ({module} is not installed): "
            f"python3 -m pip install 'srs-drake[{extra}]'"
        )


def _cmd_diagram(args) -> int:
    from pathlib import Path

    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.tools import report

    built = build_diagram(load_scenario("tip"))
    for path in report.export_diagram(built.diagram, Path(args.out)):
        print(path)
    return 0


def _cmd_analyze(args) -> int:
    if args.kind == "frequency":
        return _analyze_frequency(args)
    if args.kind == "self-filter":
        return _analyze_self_filter(args)
    if args.kind == "timing":
        return _analyze_timing(args)
    from pathlib import Path

    from srs_drake.tools.analysis.stability import format_report, plot, stability_report

    rep = stability_report(quick=args.quick)
    print(format_report(rep))
    Path(args.out).mkdir(parents=True, exist_ok=True)
    plot(rep, Path(args.out) / "stability.png")
    print(f"plot: {Path(args.out) / 'stability.png'}")
    _write_json(args, rep)
    return 0


def _analysis_scenario(args):
    """The scenario an analysis runs (default: elbow), with the overrides."""
    from srs_drake.assembly.scenario import load_scenario

    return load_scenario(args.name or "elbow", args.scenarios, _overrides(args))


def _write_json(args, obj, scenario=None) -> None:
    if args.json:
        write_json(args.json, obj, scenario)


def _analyze_timing(args) -> int:
    from pathlib import Path

    from srs_drake.tools.analysis import timing

    scenario = _analysis_scenario(args)
    rep = timing.timing_report(scenario)
    print(timing.format_report(rep))
    folder = Path(args.out) / scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    timing.plot(rep, folder / "timing.png")
    _write_json(args, rep, scenario)
    return 0


def _analyze_self_filter(args) -> int:
    from srs_drake.tools.analysis import self_filter

    scenario = _analysis_scenario(args)
    from srs_drake.assembly.diagram import check_arm

    check_arm(scenario)
    score = self_filter.self_filter_score(
        scenario, frames=10 if args.quick else 40, near=args.near_filter
    )
    print(self_filter.format_score(score))
    _write_json(args, score, scenario)
    return 0


def _analyze_frequency(args) -> int:
    from pathlib import Path

    import numpy as np

    from srs_drake.assembly.simulate import run_scenario
    from srs_drake.tools.analysis import frequency

    scenario = _analysis_scenario(args)
    result = run_scenario(scenario, baseline=False)
    spectra = frequency.spectra_of_run(result)
    arm = scenario.arm
    bode = frequency.tracking_bode(arm.q_task, arm.stiffness, arm.damping_ratio, arm.time_step)
    out = {k: v for k, v in spectra.items() if "share" in k}
    out["tracking_bandwidth_hz"] = frequency.bandwidth_hz(bode[0], bode[1])
    for name in ("rvg", "camera"):
        rate = spectra[f"{name}_rate_hz"]
        out[f"tracking_magnitude_at_{name}_rate"] = float(np.interp(rate, bode[0], bode[1]))
    folder = Path(args.out) / scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    frequency.plot(spectra, bode, folder / "frequency.png")
    for k, v in out.items():
        print(f"{k:<36} {v:.4g}")
    print(f"plot: {folder / 'frequency.png'}")
    _write_json(args, out, scenario)
    return 0


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


_SCENARIOS_HELP = "scenario file or shipped name: paper (default), beyond, iiwa"
EXIT_CODES = "exit codes: 0 done, 2 bad input (one line naming it), 1 an internal error"
SET_HELP = "override a key of the file (dotted, the value in YAML; repeatable)"
RATE = "the live view's real-time rate (default 1)"


def _options(parser, *specs):
    """Adds options given as (flags, keyword arguments) pairs."""
    for flags, kwargs in specs:
        parser.add_argument(*flags, **kwargs)
    return parser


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
    overrides = (
        (("--set",), {"action": "append", "metavar": "KEY=VALUE", "help": SET_HELP}),
        (("--scenario-text",), {"metavar": "YAML", "help": "YAML merged over the file"}),
    )
    scenarios = (("--scenarios",), {"metavar": "FILE", "help": _SCENARIOS_HELP})
    json_out = (("--json",), {"metavar": "FILE", "help": "also write the results as JSON"})
    bench = sub.add_parser(
        "bench",
        help="speed figures, each next to its peer measured in the same run",
        description="Measures every benchmark row next to its peer in the same run "
        "(medians of repeats) and prints a table.",
    )
    _options(
        bench,
        (("--quick",), {"action": "store_true", "help": "fewer targets and repeats"}),
        json_out,
        (("--section",), {"action": "append", "metavar": "NAME", "help": "only this section"}),
    ).set_defaults(func=_cmd_bench)
    run = sub.add_parser(
        "run",
        help="run scenarios (default: the paper's four experiments) with their baselines",
        description="Simulates each scenario with avoidance and without (the baseline), "
        "writes OUT/NAME/{metrics.json, trajectories.png, clearance.png, replay.html, "
        "log.npz} and OUT/summary.md, and prints the summary table.",
    )
    _options(
        run,
        (("names",), {"nargs": "*", "metavar": "NAME", "help": "scenario names (default: all)"}),
        scenarios,
        (("--out",), {"default": "results", "metavar": "DIR", "help": "output folder"}),
        (("--duration",), {"type": float, "metavar": "S", "help": "override the duration (s)"}),
        (("--no-baseline",), {"action": "store_true", "help": "skip the baseline runs"}),
        (("--no-replay",), {"action": "store_true", "help": "skip the Meshcat replay.html"}),
        (("--meshcat",), {"action": "store_true", "help": "a live view (URL printed once)"}),
        (("--realtime-rate",), {"type": float, "default": 1.0, "metavar": "R", "help": RATE}),
        (("--wait",), {"action": "store_true", "help": "keep the live view open afterwards"}),
        *overrides,
    ).set_defaults(func=_cmd_run)
    listing = sub.add_parser("list", help="list the scenarios of a file")
    _options(listing, scenarios).set_defaults(func=_cmd_list)
    analyze = sub.add_parser(
        "analyze", help="timing, stability, frequency and self-filter analyses"
    )
    _options(
        analyze,
        (("kind",), {"choices": ["stability", "timing", "frequency", "self-filter"]}),
        (("name",), {"nargs": "?", "help": "scenario (timing, frequency, self-filter)"}),
        json_out,
        (("--quick",), {"action": "store_true", "help": "a smaller parameter map"}),
        (
            ("--near-filter",),
            {"action": "store_true", "help": "self-filter: score rvg-plus's near filter"},
        ),
        scenarios,
        (("--out",), {"default": "results", "metavar": "DIR", "help": "where plots go"}),
        *overrides,
    ).set_defaults(func=_cmd_analyze)
    _add_sweep(sub, overrides)
    _add_tune(sub)
    _add_oracle(sub)
    _add_real_arm(sub, scenarios, overrides)
    diagram = sub.add_parser("diagram", help="export the full diagram as .dot, .svg and .png")
    _options(
        diagram, (("--out",), {"default": "diagrams", "metavar": "DIR", "help": "output folder"})
    ).set_defaults(func=_cmd_diagram)
    return parser


# Where a campaign's rows are computed (sweep, tune, oracle).
DASK_OPTIONS = (
    (("--workers",), {"type": int, "default": 2, "help": "local worker processes (default 2)"}),
    (("--scheduler",), {"metavar": "ADDRESS", "help": "an existing Dask scheduler"}),
)


def _add_sweep(sub, overrides) -> None:
    sweep = sub.add_parser(
        "sweep",
        help="a randomised campaign of every method on Dask (default: a local cluster)",
        description="Runs CONFIG's campaign (a campaign YAML file, or the name of a shipped "
        "one: campaign; --runs 20 for a quick look) on Dask distributed: a local cluster "
        "of --workers processes, or the scheduler at --scheduler (its workers need "
        "srs-drake installed). "
        "Rows go to OUT/results.csv as they finish; running it again resumes, skipping "
        "the rows already there. Then writes OUT/report.md, OUT/summary.json and the plots.",
    )
    n = {"type": int, "metavar": "N"}
    _options(
        sweep,
        (("config",), {"metavar": "CONFIG", "help": "campaign file or shipped campaign name"}),
        *DASK_OPTIONS,
        (("--out",), {"default": "results/sweep", "metavar": "DIR", "help": "output folder"}),
        (("--runs",), {**n, "help": "override the runs per method"}),
        (("--limit",), {**n, "help": "compute at most N new rows"}),
        (("--run",), {"type": int, "metavar": "I", "help": "only recompute draw I, print its row"}),
        (("--method",), {"metavar": "M", "help": "the method for --run (default: the first)"}),
        (("--report-only",), {"action": "store_true", "help": "only rewrite the report"}),
        *overrides,
    ).set_defaults(func=_cmd_sweep)


def _add_real_arm(sub, scenarios, overrides) -> None:
    lcm = (("--lcm",), {"metavar": "URL", "help": "the LCM URL (default: the scenario's lcm_url)"})
    duration = (
        ("--duration",),
        {"type": float, "metavar": "S", "help": "override the duration (s)"},
    )
    part = (("--part",), {"choices": ["camera", "perception"], "help": argparse.SUPPRESS})
    robot = sub.add_parser(
        "robot-sim",
        help="play the robot over LCM: the arm, Drake's simulated iiwa driver, the camera",
        description="Simulates the robot side of a real arm in real time: the arm's plant "
        "behind Drake's SimIiwaDriver (IIWA_STATUS out, IIWA_COMMAND in), the depth camera's "
        "compressed images, the scripted obstacle, which starts with the first command; "
        "--duration counts from then. Writes OUT/NAME/metrics.json and log.npz (ground "
        "truth, like run).",
        epilog=f"{EXIT_CODES}, 3 no command arrived",
    )
    _options(
        robot,
        (("name",), {"metavar": "NAME", "help": "the scenario"}),
        scenarios,
        lcm,
        (("--out",), {"default": "results", "metavar": "DIR", "help": "output folder"}),
        duration,
        (("--start-q",), {"metavar": "Q", "help": "start here (7 angles, rad; default q_task)"}),
        (
            ("--camera-outage",),
            {"action": "append", "metavar": "START,LENGTH", "help": "stop the images (s)"},
        ),
        part,
        *overrides,
    ).set_defaults(func=_cmd_robot_sim)
    control = sub.add_parser(
        "control",
        help="drive an arm over LCM (Drake's iiwa messages) with a depth camera",
        description="The controller a user points at a real arm: IIWA_STATUS and the "
        "camera's images in, IIWA_COMMAND out, in real time, with the scenario's method, "
        "vOTG and IK and a safety layer (limits, per-step budget, status and camera "
        "watchdogs). Perception runs in a process of its own. Prints its timing at the end.",
        epilog=f"{EXIT_CODES}, 3 stopped by a watchdog (no status)",
    )
    _options(
        control,
        (("name",), {"metavar": "NAME", "help": "the scenario"}),
        scenarios,
        lcm,
        duration,
        (("--method",), {"metavar": "M", "help": "the method (default: the scenario's)"}),
        (
            ("--move-to-task",),
            {"action": "store_true", "help": "move slowly to q_task first if far from it"},
        ),
        (("--out",), {"metavar": "DIR", "help": "also write OUT/NAME/control.json"}),
        (("--json",), {"action": "store_true", "help": "print the metrics as JSON"}),
        part,
        *overrides,
    ).set_defaults(func=_cmd_control)


def _cmd_robot_sim(args) -> int:
    from srs_drake.tools.real_arm import cmd_robot_sim

    return cmd_robot_sim(args, args.argv)


def _cmd_control(args) -> int:
    from srs_drake.tools.real_arm import cmd_control

    return cmd_control(args, args.argv)


def _add_tune(sub) -> None:
    tune = sub.add_parser(
        "tune",
        help="tune the compared methods with equal effort (Optuna, on Dask)",
        description="Searches each method of FILE (a tuning YAML file, or a shipped name: "
        "tuning) with the same budget of single-draw runs on its tuning campaign's draws; "
        "writes OUT/trials.csv, tuning.json, frozen.yaml and report.md, and resumes from "
        "the trials already in OUT.",
    )
    _options(
        tune,
        (("file",), {"metavar": "FILE", "nargs": "?", "default": "tuning"}),
        *DASK_OPTIONS,
        (("--out",), {"default": "diagrams/tuning", "metavar": "DIR", "help": "output folder"}),
    ).set_defaults(func=_cmd_tune)


def _add_oracle(sub) -> None:
    oracle = sub.add_parser(
        "oracle",
        help="what each draw of a campaign allows at all: a certified trajectory per draw",
        description="For each draw of the campaign in FOLDER (a sweep's output folder, of a "
        "shipped campaign named like it or of --config), searches a joint trajectory within "
        "the arm's budget that keeps clear of the obstacle, the floor and the arm itself "
        "from one camera frame after the obstacle's first sight, certifies it by "
        "re-simulation and bisects the extra reaction delay it tolerates. Writes "
        "FOLDER/oracle.csv (resumable, on Dask like sweep), then the campaign's report "
        "with every method's collisions split by it.",
    )
    _options(
        oracle,
        (("folder",), {"metavar": "FOLDER", "help": "a campaign's output folder"}),
        (("--config",), {"metavar": "FILE", "help": "the campaign file (default: FOLDER's name)"}),
        (("--run",), {"type": int, "metavar": "I", "help": "only draw I: print its verdict"}),
        *DASK_OPTIONS,
        (("--limit",), {"type": int, "metavar": "N", "help": "compute at most N new draws"}),
        (("--report-only",), {"action": "store_true", "help": "only rewrite the report"}),
    ).set_defaults(func=_cmd_oracle)


def _cmd_oracle(args) -> int:
    from srs_drake.tools.campaign import CampaignError, write_report
    from srs_drake.tools.campaign.oracle import folder_campaign, oracle_row, run_oracle

    config = folder_campaign(args.folder, args.config)
    if args.run is not None:
        if not 0 <= args.run < config.runs:
            raise CampaignError(f"--run must be in 0..{config.runs - 1}, got {args.run}")
        row = dict(oracle_row(config, args.run), provenance=provenance(config))
        print(dumps(row, indent=2))
        return 0
    if args.workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {args.workers}")
    if not args.report_only:
        _require_extra("distributed", "sweep")
        counts = run_oracle(
            config, args.folder, args.workers, args.scheduler, args.limit, progress=_stderr
        )
        _stderr(
            f"oracle: {counts['computed']} draws computed ({counts['failed']} failed), "
            f"{counts['skipped']} already in {args.folder}/oracle.csv"
        )
    write_report(config, args.folder)
    print(f"report: {args.folder}/report.md")
    return 0


def _cmd_tune(args) -> int:
    from srs_drake.assembly.scenario import resolve_scenarios_path
    from srs_drake.tools.campaign.tuning import load_tuning, tune

    _require_extra("optuna", "sweep")
    _require_extra("distributed", "sweep")
    t = load_tuning(resolve_scenarios_path(args.file))
    for method, (value, params) in tune(t, args.out, args.workers, args.scheduler, _stderr).items():
        print(f"{method}: objective {value:.4f} with {params}")
    print(f"wrote {args.out}/trials.csv, tuning.json, frozen.yaml, report.md")
    return 0


def main(argv=None) -> int:
    """Exit codes: 0 done, 2 bad input (one line naming it), 1 an internal error."""
    from srs_drake.assembly.scenario import ScenarioError, one_line
    from srs_drake.core.checks import ParameterError
    from srs_drake.plant.arm_description import ModelError
    from srs_drake.tools.campaign.config import CampaignError

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    try:
        return args.func(args)
    except (ScenarioError, CampaignError, ParameterError, ModelError, MissingExtra) as e:
        print(f"srs-drake {args.command}: {one_line(e)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

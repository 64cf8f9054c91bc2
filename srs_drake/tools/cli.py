"""The `srs-drake` command line."""

from __future__ import annotations

import argparse
import json
import sys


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
    results = bench.run(quick=args.quick, sections=sections, progress=_stderr)
    print(bench.format_table(results))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2, sort_keys=True)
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


def _cmd_run(args) -> int:
    from pathlib import Path

    from srs_drake.assembly.scenario import ScenarioError, load_scenarios, resolve_scenarios_path
    from srs_drake.assembly.simulate import run_scenario
    from srs_drake.tools import report

    path = resolve_scenarios_path(args.scenarios)
    try:
        scenarios = load_scenarios(path)
        names = args.names or list(scenarios)
        missing = [n for n in names if n not in scenarios]
        if missing:
            raise ScenarioError(f"{path}: no scenario named {missing}; it has {sorted(scenarios)}")
    except ScenarioError as e:
        print(f"srs-drake: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    results = []
    for name in names:
        s = scenarios[name]
        if args.duration is not None:
            if not args.duration > 0:
                print("srs-drake: --duration must be > 0", file=sys.stderr)
                return 2
            s.duration = args.duration
        meshcat = None
        if not args.no_replay:
            from pydrake.geometry import Meshcat, MeshcatParams

            params = MeshcatParams()
            params.host = "localhost"
            meshcat = Meshcat(params)
        result = run_scenario(s, baseline=not args.no_baseline, meshcat=meshcat)
        folder = out / name
        folder.mkdir(parents=True, exist_ok=True)
        report.write_metrics(result, folder)
        report.write_log(result, folder)
        report.plot_trajectories(result, folder / "trajectories.png")
        report.plot_clearance(result, folder / "clearance.png")
        if meshcat is not None:
            (folder / "replay.html").write_text(meshcat.StaticHtml())
        results.append(result)
        _stderr(f"{name}: wrote {folder}")
    table = report.summary_table(results)
    (out / "summary.md").write_text("# srs-drake run\n\n" + table)
    print(table)
    return 0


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

    try:
        config = load_campaign(resolve_campaign_path(args.config))
    except CampaignError as e:
        print(f"srs-drake: {e}", file=sys.stderr)
        return 2
    if args.runs is not None:
        if args.runs < 1:
            print("srs-drake: --runs must be >= 1", file=sys.stderr)
            return 2
        config.runs = args.runs
    if args.run is not None:  # recompute one row, e.g. to check that it reproduces
        method = args.method or config.methods[0]
        if method not in config.methods:
            print(f"srs-drake: --method must be one of {config.methods}", file=sys.stderr)
            return 2
        print(json.dumps(run_one(config, args.run, method), indent=2, default=str))
        return 0
    if args.workers < 1:
        print("srs-drake: --workers must be >= 1", file=sys.stderr)
        return 2
    out = Path(args.out)
    if not args.report_only:
        try:
            check_out_dir(config, out)
        except CampaignError as e:
            print(f"srs-drake: {e}", file=sys.stderr)
            return 2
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
    """The scenario an analysis runs (default: elbow), or None after a one-line error."""
    from srs_drake.assembly.scenario import ScenarioError, load_scenario

    try:
        return load_scenario(args.name or "elbow", args.scenarios)
    except ScenarioError as e:
        print(f"srs-drake: {e}", file=sys.stderr)
        return None


def _write_json(args, obj) -> None:
    if args.json:
        with open(args.json, "w") as f:
            json.dump(obj, f, indent=2)


def _analyze_timing(args) -> int:
    from pathlib import Path

    from srs_drake.tools.analysis import timing

    scenario = _analysis_scenario(args)
    if scenario is None:
        return 2
    rep = timing.timing_report(scenario)
    print(timing.format_report(rep))
    folder = Path(args.out) / scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    timing.plot(rep, folder / "timing.png")
    _write_json(args, rep)
    return 0


def _analyze_frequency(args) -> int:
    from pathlib import Path

    import numpy as np

    from srs_drake.assembly.simulate import run_scenario
    from srs_drake.tools.analysis import frequency

    scenario = _analysis_scenario(args)
    if scenario is None:
        return 2
    result = run_scenario(scenario, baseline=False)
    spectra = frequency.spectra_of_run(result)
    arm = scenario.arm
    bode = frequency.tracking_bode(arm.q_task, arm.stiffness, arm.damping_ratio, arm.time_step)
    out = {k: v for k, v in spectra.items() if "share" in k}
    out["tracking_bandwidth_hz"] = frequency.bandwidth_hz(bode[0], bode[1])
    out["tracking_magnitude_at_rvg_rate"] = float(np.interp(frequency.RVG_HZ, bode[0], bode[1]))
    out["tracking_magnitude_at_camera_rate"] = float(
        np.interp(frequency.CAMERA_HZ, bode[0], bode[1])
    )
    folder = Path(args.out) / scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    frequency.plot(spectra, bode, folder / "frequency.png")
    for k, v in out.items():
        print(f"{k:<36} {v:.4g}")
    print(f"plot: {folder / 'frequency.png'}")
    _write_json(args, out)
    return 0


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


_SCENARIOS_HELP = "scenario file or shipped name: paper (default), beyond"


def _options(parser, *specs):
    """Adds options given as (flags, keyword arguments) pairs."""
    for flags, kwargs in specs:
        parser.add_argument(*flags, **kwargs)
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="srs-drake",
        description="Whole-arm collision avoidance for 7-DoF S-R-S arms (RVG + vOTG + "
        "analytic IK) on Drake.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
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
    ).set_defaults(func=_cmd_run)
    listing = sub.add_parser("list", help="list the scenarios of a file")
    _options(listing, scenarios).set_defaults(func=_cmd_list)
    analyze = sub.add_parser("analyze", help="timing, stability and frequency analyses")
    _options(
        analyze,
        (("kind",), {"choices": ["stability", "timing", "frequency"]}),
        (("name",), {"nargs": "?", "help": "scenario (timing, frequency)"}),
        json_out,
        (("--quick",), {"action": "store_true", "help": "a smaller parameter map"}),
        scenarios,
        (("--out",), {"default": "results", "metavar": "DIR", "help": "where plots go"}),
    ).set_defaults(func=_cmd_analyze)
    _add_sweep(sub)
    diagram = sub.add_parser("diagram", help="export the full diagram as .dot, .svg and .png")
    _options(
        diagram, (("--out",), {"default": "diagrams", "metavar": "DIR", "help": "output folder"})
    ).set_defaults(func=_cmd_diagram)
    return parser


def _add_sweep(sub) -> None:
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
        (("--workers",), {"type": int, "default": 2, "help": "local worker processes (default 2)"}),
        (("--scheduler",), {"metavar": "ADDRESS", "help": "an existing Dask scheduler"}),
        (("--out",), {"default": "results/sweep", "metavar": "DIR", "help": "output folder"}),
        (("--runs",), {**n, "help": "override the runs per method"}),
        (("--limit",), {**n, "help": "compute at most N new rows"}),
        (("--run",), {"type": int, "metavar": "I", "help": "only recompute draw I, print its row"}),
        (("--method",), {"metavar": "M", "help": "the method for --run (default: the first)"}),
        (("--report-only",), {"action": "store_true", "help": "only rewrite the report"}),
    ).set_defaults(func=_cmd_sweep)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

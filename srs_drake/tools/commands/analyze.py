"""`srs-drake analyze`: the stability map, the timing of the callbacks, the frequency
content of a run and the self-filter's score."""

from __future__ import annotations

from pathlib import Path

from srs_drake.tools.commands.common import (
    JSON_OUT,
    OVERRIDES,
    SCENARIOS,
    add_command,
    overrides,
    write_json_if_asked,
)


def add_parsers(sub) -> None:
    add_command(
        sub,
        "analyze",
        help="timing, stability, frequency and self-filter analyses",
        options=(
            (("kind",), {"choices": ["stability", "timing", "frequency", "self-filter"]}),
            (("name",), {"nargs": "?", "help": "scenario (timing, frequency, self-filter)"}),
            JSON_OUT,
            (("--quick",), {"action": "store_true", "help": "a smaller parameter map"}),
            (
                ("--near-filter",),
                {"action": "store_true", "help": "self-filter: score rvg-plus's near filter"},
            ),
            SCENARIOS,
            (("--out",), {"default": "results", "metavar": "DIR", "help": "where plots go"}),
            *OVERRIDES,
        ),
        func=cmd_analyze,
    )


def cmd_analyze(args) -> int:
    kinds = {
        "stability": _stability,
        "timing": _timing,
        "frequency": _frequency,
        "self-filter": _self_filter,
    }
    return kinds[args.kind](args)


def _scenario(args):
    """The scenario an analysis runs (default: elbow), with the overrides."""
    from srs_drake.assembly.scenario import load_scenario

    return load_scenario(args.name or "elbow", args.scenarios, overrides(args))


def _stability(args) -> int:
    from srs_drake.tools.analysis.stability import format_report, plot, stability_report

    rep = stability_report(quick=args.quick)
    print(format_report(rep))
    Path(args.out).mkdir(parents=True, exist_ok=True)
    plot(rep, Path(args.out) / "stability.png")
    print(f"plot: {Path(args.out) / 'stability.png'}")
    write_json_if_asked(args, rep)
    return 0


def _timing(args) -> int:
    from srs_drake.tools.analysis import timing

    scenario = _scenario(args)
    rep = timing.timing_report(scenario)
    print(timing.format_report(rep))
    folder = Path(args.out) / scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    timing.plot(rep, folder / "timing.png")
    write_json_if_asked(args, rep, scenario)
    return 0


def _self_filter(args) -> int:
    from srs_drake.assembly.diagram import check_arm
    from srs_drake.tools.analysis import self_filter

    scenario = _scenario(args)
    check_arm(scenario)
    score = self_filter.self_filter_score(
        scenario, frames=10 if args.quick else 40, near=args.near_filter
    )
    print(self_filter.format_score(score))
    write_json_if_asked(args, score, scenario)
    return 0


def _frequency(args) -> int:
    import numpy as np

    from srs_drake.assembly.simulate import run_scenario
    from srs_drake.tools.analysis import frequency

    scenario = _scenario(args)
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
    write_json_if_asked(args, out, scenario)
    return 0

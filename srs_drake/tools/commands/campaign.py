"""`srs-drake sweep`, `tune` and `oracle`: the randomised campaigns on Dask, the tuning
of the compared methods, and what each draw of a campaign allows at all. The three share
the Dask options, the check of --workers, a row recomputed alone with --run, and the
line that counts what a resumable run computed."""

from __future__ import annotations

from pathlib import Path

from srs_drake.tools.commands.common import (
    DASK_OPTIONS,
    OVERRIDES,
    add_command,
    describe,
    overrides,
    require_extra,
    stderr,
)
from srs_drake.tools.outputs import dumps, provenance

N = {"type": int, "metavar": "N"}
REPORT_ONLY = (("--report-only",), {"action": "store_true", "help": "only rewrite the report"})


def add_parsers(sub) -> None:
    _add_sweep(sub)
    _add_tune(sub)
    _add_oracle(sub)


def _add_sweep(sub) -> None:
    add_command(
        sub,
        "sweep",
        help="a randomised campaign of every method on Dask (default: a local cluster)",
        description=describe(cmd_sweep),
        options=(
            (("config",), {"metavar": "CONFIG", "help": "campaign file or shipped campaign name"}),
            *DASK_OPTIONS,
            (("--out",), {"default": "results/sweep", "metavar": "DIR", "help": "output folder"}),
            (("--runs",), {**N, "help": "override the runs per method"}),
            (("--limit",), {**N, "help": "compute at most N new rows"}),
            (
                ("--run",),
                {"type": int, "metavar": "I", "help": "only recompute draw I, print its row"},
            ),
            (("--method",), {"metavar": "M", "help": "the method for --run (default: the first)"}),
            REPORT_ONLY,
            *OVERRIDES,
        ),
        func=cmd_sweep,
    )


def _add_tune(sub) -> None:
    add_command(
        sub,
        "tune",
        help="tune the compared methods with equal effort (Optuna, on Dask)",
        description="Searches each method of FILE (a tuning YAML file, or a shipped name: "
        "tuning) with the same budget of single-draw runs on its tuning campaign's draws; "
        "writes OUT/trials.csv, tuning.json, frozen.yaml and report.md, and resumes from "
        "the trials already in OUT.",
        options=(
            (("file",), {"metavar": "FILE", "nargs": "?", "default": "tuning"}),
            *DASK_OPTIONS,
            (("--out",), {"default": "diagrams/tuning", "metavar": "DIR", "help": "output folder"}),
        ),
        func=cmd_tune,
    )


def _add_oracle(sub) -> None:
    add_command(
        sub,
        "oracle",
        help="what each draw of a campaign allows at all: a certified trajectory per draw",
        description=describe(cmd_oracle),
        options=(
            (("folder",), {"metavar": "FOLDER", "help": "a campaign's output folder"}),
            (
                ("--config",),
                {"metavar": "FILE", "help": "the campaign file (default: FOLDER's name)"},
            ),
            (("--run",), {"type": int, "metavar": "I", "help": "only draw I: print its verdict"}),
            *DASK_OPTIONS,
            (("--limit",), {**N, "help": "compute at most N new draws"}),
            REPORT_ONLY,
        ),
        func=cmd_oracle,
    )


def _print_row(row: dict, config) -> int:
    """One row recomputed alone (--run), printed as JSON with its provenance, so that it
    can be compared with the row a folder holds."""
    print(dumps(dict(row, provenance=provenance(config)), indent=2))
    return 0


def _check_workers(args) -> None:
    from srs_drake.tools.campaign import CampaignError

    if args.workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {args.workers}")


def _say_counts(command: str, counts: dict, noun: str, table) -> None:
    """What a resumable run did: computed, failed, and skipped because already there."""
    stderr(
        f"{command}: {counts['computed']} {noun} computed ({counts['failed']} failed), "
        f"{counts['skipped']} already in {table}"
    )


def cmd_sweep(args) -> int:
    """Runs CONFIG's campaign (a campaign YAML file, or the name of a shipped one:
    campaign; --runs 20 for a quick look) on Dask distributed: a local cluster of
    --workers processes, or the scheduler at --scheduler (its workers need srs-drake
    installed). Rows go to OUT/results.csv as they finish; running it again resumes,
    skipping the rows already there. Then writes OUT/report.md, OUT/summary.json and the
    plots.
    """
    from srs_drake.assembly.diagram import check_arm
    from srs_drake.tools.campaign import (
        CampaignError,
        check_out_dir,
        load_campaign,
        resolve_campaign_path,
        run_campaign,
        run_one,
        write_report,
    )

    config = load_campaign(resolve_campaign_path(args.config), overrides(args))
    check_arm(config.scenario)  # a model problem before any row is computed
    if args.runs is not None:
        if args.runs < 1:
            raise CampaignError(f"--runs must be >= 1, got {args.runs}")
        config.runs = args.runs
    if args.run is not None:  # recompute one row, e.g. to check that it reproduces
        method = args.method or config.methods[0]
        if method not in config.methods:
            raise CampaignError(f"--method must be one of {config.methods}, got {method!r}")
        return _print_row(run_one(config, args.run, method), config)
    _check_workers(args)
    out = Path(args.out)
    if not args.report_only:
        require_extra("distributed", "sweep")
        check_out_dir(config, out)
        counts = run_campaign(
            config,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            limit=args.limit,
            progress=stderr,
        )
        _say_counts("sweep", counts, "rows", out / "results.csv")
    table, _ = write_report(config, out)
    print(table)
    print(f"report: {out / 'report.md'}")
    return 0


def cmd_tune(args) -> int:
    from srs_drake.assembly.scenario import resolve_scenarios_path
    from srs_drake.tools.campaign.tuning import load_tuning, tune

    require_extra("optuna", "sweep")
    require_extra("distributed", "sweep")
    t = load_tuning(resolve_scenarios_path(args.file))
    for method, (value, params) in tune(t, args.out, args.workers, args.scheduler, stderr).items():
        print(f"{method}: objective {value:.4f} with {params}")
    print(f"wrote {args.out}/trials.csv, tuning.json, frozen.yaml, report.md")
    return 0


def cmd_oracle(args) -> int:
    """For each draw of the campaign in FOLDER (a sweep's output folder, of a shipped
    campaign named like it or of --config), searches a joint trajectory within the arm's
    budget that keeps clear of the obstacle, the floor and the arm itself from one
    camera frame after the obstacle's first sight, certifies it by re-simulation and
    bisects the extra reaction delay it tolerates. Writes FOLDER/oracle.csv (resumable,
    on Dask like sweep), then the campaign's report with every method's collisions split
    by it.
    """
    from srs_drake.tools.campaign import CampaignError, write_report
    from srs_drake.tools.campaign.oracle import folder_campaign, oracle_row, run_oracle

    config = folder_campaign(args.folder, args.config)
    if args.run is not None:
        if not 0 <= args.run < config.runs:
            raise CampaignError(f"--run must be in 0..{config.runs - 1}, got {args.run}")
        return _print_row(oracle_row(config, args.run), config)
    _check_workers(args)
    if not args.report_only:
        require_extra("distributed", "sweep")
        counts = run_oracle(
            config,
            args.folder,
            workers=args.workers,
            scheduler=args.scheduler,
            limit=args.limit,
            progress=stderr,
        )
        _say_counts("oracle", counts, "draws", f"{args.folder}/oracle.csv")
    write_report(config, args.folder)
    print(f"report: {args.folder}/report.md")
    return 0

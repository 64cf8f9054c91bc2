"""Randomised campaigns: many sampled approaches, each run with every method, on Dask.

A campaign file (YAML, loaded with yaml_load_typed into CampaignConfig) holds a base
scenario and the ranges to sample. Run i draws, from numpy's generator seeded with
[seed, i] alone, a start pose (the task configuration, perturbed), a task motion (the tip
moving back and forth along a horizontal direction), an obstacle speed, a target point on
the arm (by arc length along S-E-W-T, where the arm will be when the obstacle arrives if
nothing reacts), an approach direction and the camera's noise seed. The obstacle comes
from `approach_distance` away, parks on the target point for `park` seconds and leaves the
way it came. Every method runs on the same draws, so the methods are compared pairwise.

Rows (one per run and method) are appended to results.csv as they finish; a campaign
started again skips the rows it has, and a run that raises is recorded with its error.
`run_one(config, i, method)` recomputes any row exactly (all but the wall-clock columns).

The package: config (the file), sampling (one run's draws), table (results.csv), runner
(Dask), statistics (Wilson intervals, paired counts), report (tables and plots).
"""

from srs_drake.tools.campaign.config import (
    CampaignConfig,
    CampaignError,
    load_campaign,
    resolve_campaign_path,
    validate_campaign,
)
from srs_drake.tools.campaign.report import breakdown, format_summary, plot_campaign, write_report
from srs_drake.tools.campaign.runner import check_out_dir, make_client, run_campaign, run_one
from srs_drake.tools.campaign.sampling import campaign_arm, sample_run
from srs_drake.tools.campaign.statistics import paired_counts, summarize, wilson_interval
from srs_drake.tools.campaign.table import (
    COLUMNS,
    DRAW_KEYS,
    RESULT_KEYS,
    TIMING_KEYS,
    ResultsTable,
    format_cell,
    read_rows,
)

__all__ = [
    "COLUMNS",
    "DRAW_KEYS",
    "RESULT_KEYS",
    "TIMING_KEYS",
    "CampaignConfig",
    "CampaignError",
    "ResultsTable",
    "breakdown",
    "campaign_arm",
    "check_out_dir",
    "format_cell",
    "format_summary",
    "load_campaign",
    "make_client",
    "paired_counts",
    "plot_campaign",
    "read_rows",
    "resolve_campaign_path",
    "run_campaign",
    "run_one",
    "sample_run",
    "summarize",
    "validate_campaign",
    "wilson_interval",
    "write_report",
]

"""Where the oracle's rows live: oracle.csv beside a campaign folder's results.csv,
computed on Dask as the sweep's rows are, resumed from the rows there, and refused when
the folder's campaign or the settings of its rows differ from what would compute them (a
folder never mixes rows of two campaigns or two searches).
"""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

from srs_drake.tools.campaign.config import CampaignConfig
from srs_drake.tools.campaign.oracle.schema import (
    ORACLE_COLUMNS,
    ORACLE_TEXT,
    OracleSettings,
    empty_row,
)
from srs_drake.tools.campaign.oracle.verdict import oracle_row


def folder_campaign(folder, config_file=None) -> CampaignConfig:
    """The campaign whose rows a folder holds: config_file, or the shipped campaign named
    like the folder; refused (CampaignError) unless it is the campaign of the folder's
    campaign.json (the methods and their settings aside: the oracle does not run them).
    Its runs: those of results.csv."""
    import json

    from srs_drake.tools.campaign.config import (
        CampaignError,
        load_campaign,
        resolve_campaign_path,
    )
    from srs_drake.tools.campaign.runner import check_fingerprint, fingerprint
    from srs_drake.tools.campaign.table import read_rows
    from srs_drake.tools.outputs import dumps

    folder = Path(folder)
    meta = folder / "campaign.json"
    if not meta.is_file():
        raise CampaignError(f"{folder}: no campaign.json here (not a campaign folder)")
    path = resolve_campaign_path(config_file or folder.name)
    if not path.is_file():
        raise CampaignError(
            f"{folder}: no shipped campaign named {folder.name!r}; give its file with --config"
        )
    config = load_campaign(path)
    check_fingerprint(
        meta,
        json.loads(dumps(fingerprint(config))),
        config,
        lambda keys: (
            f"{folder}: its campaign.json is not {path.name}'s campaign (differs in "
            f"{keys}); give the right file with --config"
        ),
        ignored=("methods", "method_settings"),
    )
    runs = [r["run"] for r in read_rows(folder / "results.csv")]
    config.runs = max(runs) + 1 if runs else config.runs
    return config


def _check_settings(folder: Path, settings: OracleSettings, config) -> None:
    """oracle.json holds the settings of the folder's oracle rows; resuming with others
    is refused."""
    import json

    from srs_drake.tools.campaign.runner import check_fingerprint
    from srs_drake.tools.outputs import dumps

    path = folder / "oracle.json"
    check_fingerprint(
        path,
        json.loads(dumps(dc.asdict(settings))),
        config,
        lambda keys: (
            f"{path}: rows of other oracle settings ({keys}); remove oracle.csv "
            "and oracle.json to recompute"
        ),
    )


def run_oracle(
    config: CampaignConfig, folder, settings: OracleSettings | None = None, **run
) -> dict:
    """Every draw of the campaign not yet in folder/oracle.csv, on Dask as the sweep's
    rows (run: run_campaign's workers, scheduler, limit and progress, which the two share
    through run_tasks), appended as it finishes. Returns {"computed", "failed",
    "skipped"}."""
    from srs_drake.tools.campaign.runner import run_tasks
    from srs_drake.tools.campaign.table import ResultsTable

    settings = settings or OracleSettings()
    folder = Path(folder)
    _check_settings(folder, settings, config)
    table = ResultsTable(folder / "oracle.csv", ORACLE_COLUMNS, ("run",), ORACLE_TEXT)

    def failed(i, error):
        return empty_row(run=i, error=error)

    def describe(i, row):
        if row["error"]:
            return f"run {i}: error {row['error']}"
        verdict = "avoidable" if row["avoidable"] is True else "not shown avoidable"
        return f"run {i}: {verdict}, slack {row['slack_s']:.3f} s"

    tasks = {
        i: (oracle_row, (config, i, settings), f"srs-drake-oracle-{i}") for i in range(config.runs)
    }
    return run_tasks(tasks, table, failed, describe, "oracle", **run)


def read_oracle(folder) -> dict:
    """{run: row} of folder/oracle.csv ({} if there is none)."""
    from srs_drake.tools.campaign.table import read_rows

    rows = read_rows(Path(folder) / "oracle.csv", ORACLE_COLUMNS, ORACLE_TEXT)
    return {r["run"]: r for r in rows}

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
    from srs_drake.tools.campaign.runner import fingerprint, recorded_fingerprint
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
    ignored = ("provenance", "methods", "method_settings")
    theirs = {k: v for k, v in recorded_fingerprint(meta).items() if k not in ignored}
    mine = {k: v for k, v in json.loads(dumps(fingerprint(config))).items() if k not in ignored}
    keys = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
    if keys:
        raise CampaignError(
            f"{folder}: its campaign.json is not {path.name}'s campaign (differs in "
            f"{', '.join(keys)}); give the right file with --config"
        )
    runs = [r["run"] for r in read_rows(folder / "results.csv")]
    config.runs = max(runs) + 1 if runs else config.runs
    return config


def _check_settings(folder: Path, settings: OracleSettings, config) -> None:
    """oracle.json holds the settings of the folder's oracle rows; resuming with others
    is refused."""
    import json

    from srs_drake.tools.campaign.config import CampaignError
    from srs_drake.tools.outputs import dumps, write_json

    path = folder / "oracle.json"
    mine = json.loads(dumps(dc.asdict(settings)))
    if not path.is_file():
        write_json(path, mine, config)
        return
    theirs = json.loads(path.read_text())
    theirs.pop("provenance", None)
    if theirs != mine:
        keys = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        raise CampaignError(
            f"{path}: rows of other oracle settings ({', '.join(keys)}); remove oracle.csv "
            "and oracle.json to recompute"
        )


def run_oracle(
    config: CampaignConfig,
    folder,
    workers: int = 2,
    scheduler: str | None = None,
    limit: int | None = None,
    progress=None,
    settings: OracleSettings | None = None,
) -> dict:
    """Every draw of the campaign not yet in folder/oracle.csv, on Dask (as the sweep),
    appended as it finishes. Returns {"computed", "skipped", "failed"}."""
    from srs_drake.tools.campaign.runner import run_tasks
    from srs_drake.tools.campaign.table import ResultsTable

    settings = settings or OracleSettings()
    folder = Path(folder)
    _check_settings(folder, settings, config)
    table = ResultsTable(folder / "oracle.csv", ORACLE_COLUMNS, ("run",), ORACLE_TEXT)
    todo = [i for i in range(config.runs) if i not in table.done]
    skipped = config.runs - len(todo)
    if limit is not None:
        todo = todo[: max(0, int(limit))]

    def failed(i, error):
        return empty_row(run=i, error=error)

    def describe(i, row):
        if row["error"]:
            return f"run {i}: error {row['error']}"
        verdict = "avoidable" if row["avoidable"] is True else "not shown avoidable"
        return f"run {i}: {verdict}, slack {row['slack_s']:.3f} s"

    counts = run_tasks(
        {i: (oracle_row, (config, i, settings), f"srs-drake-oracle-{i}") for i in todo},
        table,
        workers,
        scheduler,
        progress,
        failed,
        describe,
        label="oracle",
    )
    counts["skipped"] = skipped
    return counts


def read_oracle(folder) -> dict:
    """{run: row} of folder/oracle.csv ({} if there is none)."""
    from srs_drake.tools.campaign.table import read_rows

    rows = read_rows(Path(folder) / "oracle.csv", ORACLE_COLUMNS, ORACLE_TEXT)
    return {r["run"]: r for r in rows}

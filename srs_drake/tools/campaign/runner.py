"""Running a campaign on Dask distributed (a local cluster on 127.0.0.1 or a scheduler),
resuming from the rows already written; run_one recomputes one row."""

import dataclasses as dc
import logging
import math
import time
import traceback
from pathlib import Path

from srs_drake.assembly.methods import get_method, method_names
from srs_drake.assembly.scenario import (
    Overrides,
    Scenario,
    one_line,
)
from srs_drake.tools.campaign.config import CampaignConfig, CampaignError
from srs_drake.tools.campaign.sampling import SAMPLER_VERSION, sample_run
from srs_drake.tools.campaign.table import COLUMNS, RESULT_KEYS, ResultsTable, read_rows
from srs_drake.tools.outputs import dumps, write_json


def run_one(config: CampaignConfig, index: int, method: str) -> dict:
    """The row of run `index` with `method`. An error in the run (not in the arguments)
    is recorded in the row's `error` column with NaN results."""
    from srs_drake.assembly.simulate import run_method

    if method not in method_names():
        raise ValueError(f"unknown method {method!r}; known: {', '.join(method_names())}")
    t0 = time.perf_counter()
    row = {"method": method, "run": int(index), "seed": int(config.seed), "error": ""}
    try:
        scenario, draws = sample_run(config, index)
        settings = config.method_settings.get(method)
        if settings:
            scenario = Overrides(settings).apply(
                scenario, Scenario, f"method_settings.{method}", CampaignError
            )
        row.update(draws)
        _, _, metrics = run_method(scenario, method, progress=False)
        row.update({k: metrics[k] for k in RESULT_KEYS})
    except Exception as e:  # noqa: BLE001 (recorded, the campaign goes on)
        last = traceback.extract_tb(e.__traceback__)[-1]
        # Where it was raised, without the line number (the row must not change with an
        # edit elsewhere in the file).
        row["error"] = (
            f"{type(e).__name__}: {one_line(e)} (in {Path(last.filename).stem}.{last.name})"
        )
    row["wall_s"] = time.perf_counter() - t0
    return {k: row.get(k, math.nan) for k in COLUMNS}


def fingerprint(config: CampaignConfig) -> dict:
    """What the rows depend on: the whole config but the number of runs, the keys only
    a real arm reads (the LCM bus, the driver, the camera's channel) and the sections of
    methods the campaign does not run (Method.own_section), the world's keys where the
    campaign leaves them empty (no static boxes, `camera` alone, no person's arm: folders
    recorded before those keys existed stay theirs), the keys added later where they hold
    the value that changes nothing (_LATER_KEYS; the escape plan's keys unless it is the
    plan), and the sampler's version (a folder of rows drawn by another sampler is
    refused)."""
    d = dc.asdict(config)
    d.pop("runs")
    if config.obstacle_kind == "sphere":  # keys that postdate the sphere campaigns
        d.pop("obstacle_kind")
        d.pop("human")
    for key in ("source", "name", "lcm_url", "camera_lcm_url", "driver"):
        d["scenario"].pop(key, None)
    for name in method_names():  # a method's own section, where it does not run
        own = get_method(name).own_section
        if own and name not in config.methods:
            d["scenario"].pop(own, None)
    d["scenario"]["camera"].pop("channel", None)
    for key in ("boxes", "cameras"):
        if not d["scenario"].get(key):
            d["scenario"].pop(key, None)
    for obstacle in [d["scenario"]["obstacle"], *d["scenario"]["obstacles"]]:
        if obstacle.get("shape") != "human_arm":
            obstacle.pop("human_arm", None)
    plus = d["scenario"].get("rvg_plus")
    if plus and not plus.get("known_world") and not d["scenario"].get("boxes"):
        plus.pop("world_margin", None)  # no row reads it
    for section, key, neutral in _LATER_KEYS:  # at the value every recorded row had
        if section in d["scenario"] and d["scenario"][section].get(key) == neutral:
            d["scenario"][section].pop(key)
    barrier = d["scenario"].get("barrier")
    if barrier and barrier.get("plan", "arm-angle") == "arm-angle":
        for key in [k for k in barrier if k.startswith("escape_") or k == "offset_cost"]:
            barrier.pop(key)  # the escape plan's keys: no row reads them
    d["sampler_version"] = SAMPLER_VERSION
    return d


# Keys added after folders were recorded, each with the value that leaves a row as it was
# before the key existed: left out of the fingerprint at that value, so that the folders
# recorded before them stay theirs (at any other value the rows differ: refused).
_LATER_KEYS = (
    ("qp", "known_world", False),
    ("rvg_plus", "known_world", False),
    ("barrier", "free_return", False),
    ("barrier", "plan", "arm-angle"),
    ("barrier", "hidden_depth", 0.0),
    ("barrier", "nearest_branch", False),
    ("barrier", "late_share", 0.0),
    ("barrier", "early_slack_cost", 300.0),
    ("barrier", "late_gain", 0.0),
    ("barrier", "late_safety_distance", 0.0),
    ("barrier", "plan_horizon", 0.0),
)


_PER_METHOD = ("methods", "method_settings")

# Scenario keys that campaign.json files written before they moved still hold and that no
# row read (the shared front end's copies overwrote them, and with the near filter off
# they were unused): left out of the recorded fingerprint, so those folders stay theirs.
_UNREAD_KEYS = (("extractor", "near_margin"), ("extractor", "link_distance"))


def recorded_fingerprint(path) -> dict:
    """A folder's campaign.json as a fingerprint to compare with one of today's: without
    its provenance and the keys that never changed a row."""
    import json

    theirs = json.loads(Path(path).read_text())
    theirs.pop("provenance", None)
    scenario = theirs.get("scenario", {})
    for section, key in _UNREAD_KEYS:
        if isinstance(scenario.get(section), dict):
            scenario[section].pop(key, None)
    return theirs


def check_fingerprint(path, mine: dict, config, refusal, ignored=(), also=None) -> dict | None:
    """The one check of a folder's fingerprint file (campaign.json, oracle.json) against
    `mine`, today's (JSON-normalised): where path has none, records mine (with the
    provenance of the run that starts the folder) and returns None; else returns the
    recorded one (recorded_fingerprint), or raises CampaignError(refusal(keys)), keys
    naming the top-level keys that differ (those in `ignored` aside) and then what
    also(recorded) names. A folder never mixes rows of two configurations."""
    path = Path(path)
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, mine, config)
        return None
    theirs = recorded_fingerprint(path)
    keys = sorted(
        k for k in set(mine) | set(theirs) if k not in ignored and mine.get(k) != theirs.get(k)
    )
    keys += also(theirs) if also else []
    if keys:
        raise CampaignError(refusal(", ".join(keys)))
    return theirs


def check_out_dir(config: CampaignConfig, out_dir) -> None:
    """An output folder belongs to one campaign: its config (but `runs`) is kept in
    campaign.json (with the provenance of the run that started it), and resuming with
    another config is refused (rows would mix). Methods may be added to a folder: a
    method's rows depend on the shared config and its own method_settings only, so only a
    method that already has rows must keep its settings; campaign.json then lists every
    method and the settings of each."""
    import json

    mine = json.loads(dumps(fingerprint(config)))
    new = mine["method_settings"]

    def settings_changed(theirs) -> list[str]:
        done = {r["method"] for r in read_rows(Path(out_dir) / "results.csv")}
        old = theirs.get("method_settings", {})
        return [f"method_settings.{m}" for m in sorted(done) if old.get(m, []) != new.get(m, [])]

    path = Path(out_dir) / "campaign.json"
    theirs = check_fingerprint(
        path,
        mine,
        config,
        lambda keys: (
            f"{out_dir} holds a campaign with another configuration (differs in "
            f"{keys}); use another --out or remove it"
        ),
        _PER_METHOD,
        settings_changed,
    )
    if theirs is None:
        return
    methods = list(theirs.get("methods", [])) + [
        m for m in mine["methods"] if m not in theirs.get("methods", [])
    ]
    merged = dict(
        mine, methods=methods, method_settings={**theirs.get("method_settings", {}), **new}
    )
    if merged != theirs:
        write_json(path, merged, config)


def _bar(total: int, label: str = "sweep"):
    """Rows done, rate and time left on a terminal (tqdm); disabled otherwise."""
    import sys

    from tqdm import tqdm

    return tqdm(total=total, unit="row", desc=label, disable=not sys.stderr.isatty())


def make_client(workers: int = 2, scheduler: str | None = None):
    """A Dask client: to `scheduler` (an address such as tcp://host:8786) if given, else a
    local cluster of `workers` single-threaded processes, everything (the scheduler's
    status page too, on a free port) listening on 127.0.0.1 only."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler)
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        memory_limit=0,
        # Closing a local cluster can race a worker's heartbeat, which distributed logs as
        # an ERROR with a traceback (dask/distributed#7105): benign, so the workers' logs
        # are kept to CRITICAL. A run's own errors come back in its row.
        silence_logs=logging.CRITICAL,
    )
    return Client(cluster)


def run_campaign(
    config: CampaignConfig,
    out_dir,
    workers: int = 2,
    scheduler: str | None = None,
    limit: int | None = None,
    progress=None,
) -> dict:
    """Runs every (run, method) not yet in out_dir/results.csv on Dask, appending rows as
    they finish. limit: stop after that many new rows. Returns {"computed": n, "skipped":
    n, "failed": n}."""
    check_out_dir(config, out_dir)

    def failed(task, error):
        i, m = task
        row = {k: math.nan for k in COLUMNS}
        row.update(method=m, run=i, seed=config.seed, error=error)
        return row

    def describe(task, row):
        i, m = task
        if row["error"]:
            return f"run {i} {m}: error {row['error']}"
        return f"run {i} {m}: clearance {row['min_clearance_m'] * 100:+.1f} cm"

    tasks = {
        (i, m): (run_one, (config, i, m), f"srs-drake-run-{i}-{m}")
        for i in range(config.runs)
        for m in config.methods
    }
    table = ResultsTable(Path(out_dir) / "results.csv")
    return run_tasks(tasks, table, failed, describe, "sweep", workers, scheduler, limit, progress)


def run_tasks(
    tasks, table, failed, describe, label, workers=2, scheduler=None, limit=None, progress=None
) -> dict:
    """The one resumable loop of the sweep and the oracle: every task {task: (function,
    args, Dask key)} of the folder whose row is not yet in `table` (the first `limit` of
    them) computed on Dask, each row appended as it finishes (a task whose worker was
    lost: failed(task, error)). Returns {"computed": n, "failed": n (rows with an error),
    "skipped": n (already there)}."""
    from distributed import as_completed

    todo = [task for task in tasks if task not in table.done]
    skipped = len(tasks) - len(todo)
    if limit is not None:
        todo = todo[: max(0, int(limit))]
    tasks = {task: tasks[task] for task in todo}
    counts = {"computed": 0, "failed": 0}
    if not tasks:
        return dict(counts, skipped=skipped)
    client = make_client(workers, scheduler)
    if progress and getattr(client, "dashboard_link", None):
        progress(f"{label}: Dask dashboard at {client.dashboard_link}")
    bar = _bar(len(tasks), label)
    try:
        futures = {
            client.submit(fn, *args, pure=False, key=key): task
            for task, (fn, args, key) in tasks.items()
        }
        t0 = time.perf_counter()
        for future in as_completed(futures):
            task = futures[future]
            try:
                row = future.result()
            except Exception as e:  # noqa: BLE001 (a worker lost, say: recorded)
                row = failed(task, f"{type(e).__name__}: {one_line(e)}")
            table.append(row)
            counts["computed"] += 1
            counts["failed"] += bool(row["error"])
            bar.update(1)
            if bar.disable and progress:
                done = counts["computed"]
                eta = (time.perf_counter() - t0) / done * (len(tasks) - done)
                progress(f"[{done}/{len(tasks)}] {describe(task, row)}  (eta {eta / 60:.1f} min)")
    finally:
        bar.close()
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None:
            cluster.close()
    return dict(counts, skipped=skipped)

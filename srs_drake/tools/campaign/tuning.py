"""Tuning with equal effort (`srs-drake tune`): each compared method searched by Optuna on
draws of its own, with the same budget of single-draw runs, on an objective fixed before
the search.

A tuning file (YAML) names a campaign file whose draws the trials run on (its seed is the
tuning seed, which no evaluation may use), the number of trials and of draws per trial (the
same for every method: the budget is trials x draws runs), the sampler's seed, and per
method the parameters searched, each a scenario key with its [low, high] range (uniform).
Every trial of every method runs on the same draws: the first `draws` runnable ones of
the tuning campaign (a draw whose start pose fails for every method is skipped), so trials
differ only by their parameters. The objective: the number of collisions (obstacle, floor
or the arm's own links) plus the median peak tip deviation (m; below 1, so collisions come
first). Optuna's TPE sampler (seeded) proposes each trial; its runs go to Dask like a
sweep's.

Writes into the output folder: trials.csv (method, trial, parameters as JSON, draws,
collisions, median tip deviation, objective), tuning.json (the tuning seed, the budget,
the objective, the search spaces, the sampler, the draws), frozen.yaml (each method's best
parameters as `method_settings` entries for a campaign file) and report.md. A folder with
trials already in it resumes: the trials it has are replayed into the study first.
"""

import csv
import dataclasses as dc
import json
from pathlib import Path

import numpy as np

from srs_drake.tools.campaign.config import CampaignError, load_campaign, resolve_campaign_path
from srs_drake.tools.campaign.runner import make_client, run_one
from srs_drake.tools.campaign.sampling import sample_run
from srs_drake.tools.outputs import write_json

OBJECTIVE = (
    "collisions (obstacle, floor or self) over the trial's draws + the median of the "
    "draws' peak tip position deviation (m)"
)
TRIAL_COLUMNS = (
    "method",
    "trial",
    "parameters",
    "draws",
    "collisions",
    "median_tip_deviation_m",
    "objective",
)


@dc.dataclass
class TuningConfig:
    campaign: str = "tuning-draws"  # a campaign file (shipped name or path): the draws
    trials: int = 16
    draws: int = 10  # per trial
    sampler_seed: int = 0
    # method -> {scenario key: [low, high]}
    methods: dict[str, dict[str, list[float]]] = dc.field(default_factory=dict)


def load_tuning(path) -> TuningConfig:
    """A tuning file (CampaignError naming the file and key on any problem)."""
    from pydrake.common.yaml import yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise CampaignError(f"{path}: no such tuning file")
    try:
        t = yaml_load_typed(schema=TuningConfig, filename=str(path))
    except Exception as e:  # noqa: BLE001
        raise CampaignError(f"{path}: {' '.join(str(e).split())}") from None
    where = str(path)
    if t.trials < 1 or t.draws < 1:
        raise CampaignError(f"{where}: 'trials' and 'draws' must be >= 1")
    campaign = load_campaign(resolve_campaign_path(_relative(t.campaign, path)))
    for method, space in t.methods.items():
        if method not in campaign.methods:
            raise CampaignError(
                f"{where}: 'methods.{method}' is not a method of {t.campaign} ({campaign.methods})"
            )
        for key, bounds in space.items():
            if len(bounds) != 2 or not bounds[0] < bounds[1]:
                raise CampaignError(
                    f"{where}: 'methods.{method}.{key}' must be [low, high], got {bounds}"
                )
    t.campaign = str(resolve_campaign_path(_relative(t.campaign, path)))
    return t


def _relative(name: str, path: Path) -> str:
    candidate = path.parent / name
    return str(candidate) if candidate.is_file() else name


def tuning_draws(campaign, n: int) -> list[int]:
    """The first n runs of the campaign whose draws can be run."""
    out, i = [], 0
    while len(out) < n and i < 50 * n:
        try:
            sample_run(campaign, i)
            out.append(i)
        except ValueError:
            pass
        i += 1
    return out


def _settings(params: dict) -> list[str]:
    return [f"{k}={v!r}" for k, v in sorted(params.items())]


def _score(rows) -> tuple[int, float, float]:
    """(collisions, median tip deviation, objective) of a trial's rows; a failed run
    counts as a collision."""
    collisions = sum(bool(r["error"]) or bool(r["collided"]) for r in rows)
    dev = [r["max_tip_position_deviation_m"] for r in rows if not r["error"]]
    median = float(np.median(dev)) if dev else 1.0
    return collisions, median, collisions + min(median, 0.999)


def _read_trials(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def tune(t: TuningConfig, out_dir, workers: int = 2, scheduler=None, progress=print) -> dict:
    """Runs the search of every method (resuming from out_dir/trials.csv); returns
    {method: (best objective, best parameters)}."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    campaign = load_campaign(t.campaign)
    draws = tuning_draws(campaign, t.draws)
    write_json(out / "tuning.json", _description(t, campaign, draws))
    trials_path = out / "trials.csv"
    done = _read_trials(trials_path)
    new_file = not trials_path.is_file()
    client = None
    best = {}
    with trials_path.open("a", newline="") as f:
        writer = csv.writer(f)
        if new_file:
            writer.writerow(TRIAL_COLUMNS)
        for method, space in t.methods.items():
            sampler = optuna.samplers.TPESampler(seed=t.sampler_seed)
            study = optuna.create_study(direction="minimize", sampler=sampler)
            dists = {
                k: optuna.distributions.FloatDistribution(float(lo), float(hi))
                for k, (lo, hi) in space.items()
            }
            old = [r for r in done if r["method"] == method]
            for r in old:  # replay what the folder has
                study.add_trial(
                    optuna.trial.create_trial(
                        params=json.loads(r["parameters"]),
                        distributions=dists,
                        value=float(r["objective"]),
                    )
                )
            for k in range(len(old), t.trials):
                trial = study.ask(dists)
                config = dc.replace(campaign, method_settings={method: _settings(trial.params)})
                if client is None:
                    client = make_client(workers, scheduler)
                futures = [client.submit(run_one, config, i, method, pure=False) for i in draws]
                rows = [fu.result() for fu in futures]
                collisions, median, objective = _score(rows)
                study.tell(trial, objective)
                writer.writerow(
                    [
                        method,
                        k,
                        json.dumps(trial.params, sort_keys=True),
                        len(rows),
                        collisions,
                        repr(median),
                        repr(objective),
                    ]
                )
                f.flush()
                progress(
                    f"tune {method} trial {k + 1}/{t.trials}: {collisions} collisions, "
                    f"median tip deviation {median * 1e3:.0f} mm"
                )
            best[method] = (study.best_value, study.best_params)
    if client is not None:
        client.close()
    write_frozen(out, best)
    write_tuning_report(out, t, draws)
    return best


def _description(t: TuningConfig, campaign, draws) -> dict:
    return {
        "tuning_seed": int(campaign.seed),
        "tuning_campaign": Path(t.campaign).name,
        "draws": draws,
        "budget_runs_per_method": t.trials * len(draws),
        "trials_per_method": t.trials,
        "objective": OBJECTIVE,
        "search": "Optuna TPESampler (uniform priors on the ranges), seed "
        f"{t.sampler_seed}; every trial on the same draws",
        "spaces": t.methods,
    }


def write_frozen(out: Path, best: dict) -> None:
    """frozen.yaml: each method's best parameters as campaign method_settings."""
    lines = [
        "# The tuned parameters (srs-drake tune: the best trial of each method), as",
        "# `method_settings` for a campaign file.",
        "method_settings:",
    ]
    for method, (value, params) in best.items():
        lines.append(f"  {method}:  # objective {value:.4f}")
        lines += [f'    - "{s}"' for s in _settings(params)]
    (out / "frozen.yaml").write_text("\n".join(lines) + "\n")


def write_tuning_report(out: Path, t: TuningConfig, draws) -> str:
    """report.md from trials.csv: per method its budget, the best and the median trial."""
    rows = _read_trials(out / "trials.csv")
    text = [
        "# Tuning",
        "",
        f"Objective (fixed before the search): {OBJECTIVE}. Every trial of every method ran "
        f"on the same {len(draws)} draws (runs {draws} of {Path(t.campaign).name}).",
        "",
        "| method | trials | runs | best objective | best: collisions / median tip dev (mm) "
        "| median trial's objective | best parameters |",
        "|---|---|---|---|---|---|---|",
    ]
    for method in t.methods:
        mine = [r for r in rows if r["method"] == method]
        if not mine:
            continue
        values = [float(r["objective"]) for r in mine]
        b = mine[int(np.argmin(values))]
        runs = sum(int(r["draws"]) for r in mine)
        text.append(
            f"| {method} | {len(mine)} | {runs} | {min(values):.4f} | {b['collisions']} / "
            f"{1e3 * float(b['median_tip_deviation_m']):.0f} | {float(np.median(values)):.4f} "
            f"| {b['parameters']} |"
        )
    report = "\n".join(text) + "\n"
    (out / "report.md").write_text(report)
    return report

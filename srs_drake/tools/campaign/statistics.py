"""Collision rates with Wilson 95 % intervals, per method and paired between methods."""

import math

import numpy as np

from srs_drake.assembly.methods import method_names

Z95 = 1.959963984540054
DEPTH_BANDS = (0.01, 0.02, 0.05)  # m: collisions deeper than these are counted apart


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default); (nan, nan) for
    n = 0."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def _order(name: str) -> tuple[int, str]:
    """The registry's order; a method no longer registered after them, by name."""
    names = method_names()
    return (names.index(name), name) if name in names else (len(names), name)


def summarize(rows: list[dict], methods=None) -> dict:
    """Per method: runs, failures, collisions, the rate with its Wilson 95 % interval,
    clearance quantiles, latency and safety counts."""
    methods = methods or sorted({r["method"] for r in rows}, key=_order)
    out = {}
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        ok = [r for r in mine if not r["error"]]
        n, k = len(ok), sum(bool(r["collided"]) for r in ok)
        lo, hi = wilson_interval(k, n)
        c = np.array([r["min_clearance_m"] for r in ok], float)
        lat = np.array([r["reaction_latency_s"] for r in ok], float)
        lat = lat[np.isfinite(lat)]
        out[m] = {
            "runs": len(mine),
            "failed": len(mine) - n,
            "collisions": k,
            "collision_rate": k / n if n else math.nan,
            "collision_rate_ci95": [lo, hi],
            "min_clearance_median_m": float(np.median(c)) if n else math.nan,
            "min_clearance_p05_m": float(np.percentile(c, 5)) if n else math.nan,
            "min_clearance_min_m": float(c.min()) if n else math.nan,
            "reaction_latency_median_s": float(np.median(lat)) if lat.size else math.nan,
            "reaction_latency_p95_s": float(np.percentile(lat, 95)) if lat.size else math.nan,
            "reaction_latency_max_s": float(lat.max()) if lat.size else math.nan,
            "joint_limit_violations": int(sum(r["joint_limit_violations"] for r in ok)),
            "non_finite_runs": int(sum(not r["all_finite"] for r in ok)),
            "ik_failure_runs": int(sum(r["ik_failures"] > 0 for r in ok)),
            "max_joint_speed_ratio": float(
                max((r["max_joint_speed_ratio"] for r in ok), default=math.nan)
            ),
            **_budget_and_contacts(ok),
            **_depth_and_cost(ok, c),
        }
    return out


def _budget_and_contacts(ok: list[dict]) -> dict:
    """Peak joint acceleration over its limit (commanded, measured) and the collisions by
    what the arm touched (rows of tables written before these columns: NaN, 0)."""
    out = {}
    for key in ("max_commanded_acceleration_ratio", "max_measured_acceleration_ratio"):
        values = [r[key] for r in ok if key in r and np.isfinite(r[key])]
        out[key] = float(max(values, default=math.nan))
    for kind in ("obstacle", "floor", "box", "self"):
        out[f"collisions_{kind}"] = sum(kind in str(r.get("collided_with", "")) for r in ok)
    return out


def _depth_and_cost(ok: list[dict], clearance: np.ndarray) -> dict:
    """Collisions deeper than each band, and what avoidance costs the task: the largest
    tip deviation (median and max over runs) and the time to return (median over the runs
    that returned; and how many never did)."""
    out = {
        f"collisions_deeper_than_{round(b * 100)}cm": int(np.count_nonzero(clearance < -b))
        for b in DEPTH_BANDS
    }
    dev = np.array([r["max_tip_position_deviation_m"] for r in ok], float)
    ret = np.array([r["return_time_s"] for r in ok], float)
    back = ret[np.isfinite(ret)]
    out["tip_deviation_median_m"] = float(np.median(dev)) if dev.size else math.nan
    out["tip_deviation_max_m"] = float(dev.max()) if dev.size else math.nan
    out["return_time_median_s"] = float(np.median(back)) if back.size else math.nan
    out["never_returned_runs"] = int(np.count_nonzero(np.isinf(ret)))
    return out


def paired_counts(rows: list[dict], method: str, other: str) -> dict:
    """On the runs both methods finished: how often only one of them collided."""
    by = {}
    for r in rows:
        if not r["error"]:
            by.setdefault(r["run"], {})[r["method"]] = bool(r["collided"])
    both = [v for v in by.values() if method in v and other in v]
    b = sum(v[method] and not v[other] for v in both)
    c = sum(v[other] and not v[method] for v in both)
    return {"runs": len(both), f"only_{method}": b, f"only_{other}": c, "mcnemar_p": mcnemar(b, c)}


def mcnemar(b: int, c: int) -> float:
    """The exact (binomial) two-sided McNemar p-value of b and c discordant pairs: the
    chance of a split at least this uneven if either method were as likely to be the one
    that collided."""
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(b, c) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)

"""The verdict of one draw: observe it, search a certificate from t0, and bisect the
slack.

A draw without a certificate is "not shown avoidable" (never "unavoidable": the search is
local); a draw whose baseline never touches anything is avoidable by doing nothing. The
slack is the largest extra reaction delay beyond t0 for which a certificate is still
found: the arm follows the task for that long first, bisected between 0 and the
baseline's contact, each step trying only the first `bisection_guesses` guesses, the last
success's first (which bounds the bisection's solves).
"""

from __future__ import annotations

import math
import time
import traceback
from pathlib import Path

import numpy as np

from srs_drake.tools.campaign.config import CampaignConfig
from srs_drake.tools.campaign.oracle.certificate import certify
from srs_drake.tools.campaign.oracle.draw import Draw
from srs_drake.tools.campaign.oracle.planner import GUESSES, Planner
from srs_drake.tools.campaign.oracle.schema import OracleSettings, empty_row


def oracle_row(config: CampaignConfig, index: int, settings: OracleSettings | None = None):
    """The oracle's row of campaign draw `index` (ORACLE_COLUMNS)."""
    row = draw_verdict(lambda: Draw.of_campaign(config, index), settings)
    row["run"] = int(index)
    return row


def draw_verdict(make_draw, settings: OracleSettings | None = None, planner=None) -> dict:
    """The oracle's row of the draw make_draw() builds (any error in it recorded in the
    row, so that one bad draw does not stop a campaign's others). planner: the Planner
    class (a test's stand-in)."""
    settings = settings or OracleSettings()
    t_start = time.perf_counter()
    row = empty_row(solve_s=0.0)
    try:
        _fill_verdict(row, make_draw().observe(), settings, planner or Planner)
    except Exception as e:  # noqa: BLE001 (recorded, the others go on)
        from srs_drake.assembly.scenario import one_line

        last = traceback.extract_tb(e.__traceback__)[-1]
        row["error"] = (
            f"{type(e).__name__}: {one_line(e)} (in {Path(last.filename).stem}.{last.name})"
        )
    finally:
        row["wall_s"] = time.perf_counter() - t_start
    return row


def _fill_verdict(row: dict, d: Draw, settings: OracleSettings, planner_class) -> None:
    """The row's columns from the observed draw d: what perception saw, then the
    certificate at t0 and the slack (or doing nothing, if the baseline never touches)."""
    row.update(
        speed_mps=d.speed,
        first_sight_s=d.first_sight,
        reaction_range_entry_s=d.entry,
        baseline_contact_s=d.contact,
        baseline_collided_with=d.contact_with,
    )
    t0 = d.first_sight + float(d.scenario.camera.period)
    row["oracle_start_s"] = t0
    row["first_sight_to_contact_s"] = d.contact - d.first_sight
    if math.isnan(d.contact):  # doing nothing is a certificate
        row.update(_doing_nothing(d))
        return
    attempt = Attempts(d, planner_class(d, settings), t0, row)
    found = None if math.isnan(t0) else attempt(0.0)
    row["avoidable"] = found is not None
    if found is None:
        return
    guess, c, vr, ar = found
    row.update(
        guess=guess,
        certified_min_clearance_m=c,
        max_joint_speed_ratio=vr,
        max_acceleration_ratio=ar,
    )
    lo, hi = 0.0, max(0.0, d.contact - t0)
    for _ in range(settings.bisection_steps):
        mid = 0.5 * (lo + hi)
        if attempt(mid, settings.bisection_guesses) is not None:
            lo = mid
        else:
            hi = mid
    row["slack_s"] = lo


def _doing_nothing(d: Draw) -> dict:
    """The columns of a draw whose baseline never touches: the baseline is the
    certificate, with infinite slack, measured as any certificate is."""
    from srs_drake.assembly.metrics import joint_speed_ratio, measured_acceleration_ratio

    return dict(
        avoidable=True,
        certified_min_clearance_m=float(d.contact_series.min()),
        slack_s=math.inf,
        guess="none",
        max_joint_speed_ratio=joint_speed_ratio(d.arm, d.x[7:]),
        max_acceleration_ratio=measured_acceleration_ratio(d.arm, d.t, d.x[7:]),
    )


class Attempts:
    """The certificate search of one observed draw, called once per reaction delay: the
    guesses in order, the last success's first, each planned and re-simulated. It counts
    the solves and their time into the row as it goes, so that a draw that fails midway
    still reports them."""

    def __init__(self, draw: Draw, planner, t0: float, row: dict):
        self.d, self.planner, self.t0, self.row = draw, planner, t0, row
        self.order = list(GUESSES)

    def __call__(self, delay: float, tries: int | None = None):
        """(guess, clearance, speed ratio, acceleration ratio) of the first certified
        guess with the reaction `delay` s after t0, or None."""
        d, row = self.d, self.row
        t_s, q0, v0 = d.state_at(self.t0 + delay)
        before = d.contact_series[:, d.t < t_s]
        if before.size and before.min() <= 0.0:
            return None
        for guess in list(self.order)[: tries or len(self.order)]:
            t1 = time.perf_counter()
            goal = self.planner.goal(guess, q0, t_s)
            found = None if goal is None else self.planner.solve(t_s, q0, v0, goal)
            row["solve_s"] += time.perf_counter() - t1
            row["solves"] += 1
            if found is None:
                continue
            series, measured = certify(d, t_s, np.r_[q0, v0], found)
            c = float(series.min())
            if c > 0.0:
                if before.size:
                    c = min(c, float(before.min()))
                self.order.remove(guess)
                self.order.insert(0, guess)
                return guess, c, measured["speed"], measured["acceleration"]
        return None

"""The results table: its columns, and results.csv appended one row at a time (synced),
read back skipping a line cut short by an interruption."""

import csv
import math
import os
from pathlib import Path

from srs_drake.assembly.metric_keys import ARM_METRIC_KEYS
from srs_drake.tools.campaign.config import CampaignError

RESULT_KEYS = (
    "min_clearance_m",
    "collided",
    "collided_with",
    "min_floor_clearance_m",
    "min_self_distance_m",
    "reaction_latency_s",
    "return_time_s",
    *ARM_METRIC_KEYS,
    "all_finite",
    "camera_frames",
    "rvg_updates",
)


DRAW_KEYS = (
    "run",
    "seed",
    "attempts",
    "q_start",
    "task_direction_deg",
    "speed_mps",
    "target_fraction",
    "target_x",
    "target_y",
    "target_z",
    "approach_azimuth_deg",
    "approach_elevation_deg",
    "camera_seed",
    "duration_s",
)


TIMING_KEYS = ("wall_s",)


COLUMNS = ("method", *DRAW_KEYS, *RESULT_KEYS, "error", *TIMING_KEYS)


def format_cell(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


INT_KEYS = frozenset(
    ("run", "seed", "attempts", "camera_seed", "joint_limit_violations", "ik_failures")
    + ("camera_frames", "rvg_updates")
)


TEXT_KEYS = frozenset(("method", "q_start", "error", "collided_with"))


def parse_cell(key: str, text: str, text_keys=TEXT_KEYS):
    if key in text_keys:
        return text
    if text in ("true", "false"):
        return text == "true"
    if key in INT_KEYS:
        try:
            return int(text)
        except ValueError:  # "nan": a failed run's empty result
            return math.nan
    return float(text) if text else math.nan


def read_rows(path, columns=COLUMNS, text_keys=TEXT_KEYS) -> list[dict]:
    """The complete rows of a results table (or of another table of `columns`, whose
    `text_keys` are strings); a line cut short by an interruption (the wrong number of
    cells) is skipped."""
    path = Path(path)
    if not path.is_file():
        return []
    rows = []
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            return []
        if tuple(header) != tuple(columns):
            raise CampaignError(f"{path}: not a table of this version (columns {header[:4]}...)")
        for cells in reader:
            if len(cells) != len(columns):
                continue
            try:
                rows.append({k: parse_cell(k, c, text_keys) for k, c in zip(columns, cells)})
            except ValueError:
                continue
    return rows


class ResultsTable:
    """results.csv (or another table of `columns`, one row per `key`), appended one row
    at a time (flushed and synced, so an interrupted campaign loses at most the row being
    written)."""

    def __init__(self, path, columns=COLUMNS, key=("run", "method"), text_keys=TEXT_KEYS):
        self.path = Path(path)
        self.columns, self.key = tuple(columns), tuple(key)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rows = read_rows(self.path, self.columns, text_keys)
        self.done = {self._key(r) for r in rows}
        if not self.path.is_file() or not rows:
            with self.path.open("w", newline="") as f:
                csv.writer(f).writerow(self.columns)
        else:
            self._rewrite_if_torn(rows)

    def _key(self, row):
        k = tuple(row[c] for c in self.key)
        return k if len(k) > 1 else k[0]

    def _rewrite_if_torn(self, rows):
        text = self.path.read_text()
        if text.count("\n") != len(rows) + 1 or not text.endswith("\n"):
            with self.path.open("w", newline="") as f:  # drop the torn line
                w = csv.writer(f)
                w.writerow(self.columns)
                for r in rows:
                    w.writerow([format_cell(r[k]) for k in self.columns])

    def append(self, row: dict) -> None:
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow([format_cell(row[k]) for k in self.columns])
            f.flush()
            os.fsync(f.fileno())
        self.done.add(self._key(row))

"""Public import path of simulation and metrics; they live in srs_drake.assembly."""

from srs_drake.assembly.simulate import METRIC_KEYS, RunResult, run_method, run_scenario  # noqa: F401

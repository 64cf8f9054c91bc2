"""A real public description: the KUKA LBR iiwa 14 R820 URDF that the pybullet package
ships (STL collision meshes, OBJ visuals, a massless base, no transmissions), read and
run as a user would, through srs_drake/scenarios/iiwa.yaml."""

import json
import subprocess
import sys

import numpy as np
import pytest

from srs_drake.assembly.scenario import load_scenarios, resolve_scenarios_path
from srs_drake.kinematics import SrsArm
from srs_drake.plant.models import model_path

IIWA = "package://pybullet_data/kuka_iiwa/model.urdf"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SRS_DRAKE_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


def test_the_iiwa_urdf_is_the_shipped_arms_kinematics():
    arm = SrsArm.from_model_file(IIWA, tip_frame="lbr_iiwa_link_7", tip_offset=(0, 0, 0.045))
    shipped = SrsArm.from_model_file(model_path("srs_arm.sdf"))
    for name in ("d_bs", "d_se", "d_ew", "d_wt"):
        assert getattr(arm, name) == pytest.approx(getattr(shipped, name), abs=1e-9)
    assert arm.srs_offset[1] < 1e-9  # exactly S-R-S: no warning
    q = np.array([0.3, 0.6, -0.2, -1.6, 0.4, 0.9, 0.1])
    R, p = arm.tip_pose_matrix(q)
    R0, p0 = shipped.tip_pose_matrix(q)
    assert np.allclose(p, p0, atol=1e-9) and np.allclose(R @ R0.T, np.eye(3), atol=1e-9)


@pytest.mark.slow
def test_the_paper_experiments_on_the_iiwa_meshes(tmp_path):
    """Each experiment gains >= 3 cm of clearance over its baseline, none collides, no
    joint-limit violation; minor-risk moves the tip < 2 mm and 2 mrad. Two processes,
    two experiments each."""
    names = list(load_scenarios(resolve_scenarios_path("iiwa")))
    assert names == ["tip", "wrist", "elbow", "minor-risk"]
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "srs_drake.tools.cli",
                "run",
                "--scenarios",
                "iiwa",
                "--no-replay",
                "--out",
                str(tmp_path / f"p{k}"),
                *pair,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for k, pair in enumerate((names[:2], names[2:]))
    ]
    for proc in procs:
        out, err = proc.communicate(timeout=1800)
        assert proc.returncode == 0, err[-2000:]
    for k, name in enumerate(names):
        m = json.loads((tmp_path / f"p{k // 2}" / name / "metrics.json").read_text())
        assert not m["collided"] and m["joint_limit_violations"] == 0, (name, m)
        assert m["min_clearance_m"] - m["min_clearance_baseline_m"] >= 0.03, (name, m)
        if name == "minor-risk":
            assert m["max_tip_position_deviation_m"] < 2e-3
            assert m["max_tip_orientation_deviation_rad"] < 2e-3

"""The baseline systems on their own: TaskPoseSource and ProximitySpeedScale."""

import math

import numpy as np
import pytest

from srs_drake.core.peer_settings import StopOnlyConfig, proximity_scale
from srs_drake.core.pose import pack_pose
from srs_drake.kinematics import SrsArm
from srs_drake.systems.proximity_speed_scale import ProximitySpeedScale
from srs_drake.systems.task_pose_source import TaskPoseSource

ARM = SrsArm()
Q = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0])


def test_proximity_scale_shape():
    d_thr, s0 = 0.25, 1e-3
    assert proximity_scale(d_thr, d_thr, s0) == 1.0 and proximity_scale(1.0, d_thr, s0) == 1.0
    assert proximity_scale(0.0, d_thr, s0) == 0.0 and proximity_scale(-0.1, d_thr, s0) == 0.0
    assert proximity_scale(math.nan, d_thr, s0) == 0.0
    assert abs(proximity_scale(1e-12, d_thr, s0) - s0) < 1e-9
    d = np.linspace(1e-6, 0.4, 4001)
    s = np.array([proximity_scale(x, d_thr, s0) for x in d])
    assert np.all(np.diff(s) >= 0.0) and np.all((s > 0.0) & (s <= 1.0))
    # exp(k (d - d_thr)) with k = ln(1 / s0) / d_thr: the half-way value is sqrt(s0).
    assert abs(proximity_scale(d_thr / 2, d_thr, s0) - math.sqrt(s0)) < 1e-12


def test_proximity_speed_scale_takes_the_nearest_found_point_and_never_raises_the_input():
    sys_ = ProximitySpeedScale(StopOnlyConfig(0.25, 1e-3), num_points=2)
    ctx = sys_.CreateDefaultContext()
    rng = np.random.default_rng(4)
    for _ in range(500):
        s_in = rng.uniform(0.0, 1.0)
        d = rng.uniform(-0.05, 0.5, 2)
        found = rng.random(2) < 0.6
        sys_.GetInputPort("speed_scale_in").FixValue(ctx, [s_in])
        sys_.GetInputPort("obstacle_distance").FixValue(ctx, d)
        sys_.GetInputPort("obstacle_found").FixValue(ctx, found.astype(float))
        out = sys_.GetOutputPort("speed_scale").Eval(ctx)[0]
        expected = proximity_scale(d[found].min(), 0.25, 1e-3) if found.any() else 1.0
        assert out == min(s_in, expected)
    with pytest.raises(ValueError, match="d_thr"):
        ProximitySpeedScale(StopOnlyConfig(0.0))


def test_task_pose_source_interpolates_and_holds():
    rows = [[0.5, 0.0, 0.0, 0.0, 0.0], [1.5, 0.1, -0.2, 0.05, 0.3], [2.0, 0.1, -0.2, 0.05, 0.3]]
    src = TaskPoseSource(ARM, Q, rows)
    ctx = src.CreateDefaultContext()
    R, p = ARM.tip_pose_matrix(Q)
    psi = ARM.arm_angle(Q)
    for t, f in ((0.0, 0.0), (0.5, 0.0), (1.0, 0.5), (1.5, 1.0), (9.0, 1.0)):
        ctx.SetTime(t)
        expected = pack_pose(p + f * np.array([0.1, -0.2, 0.05]), R, psi + f * 0.3)
        np.testing.assert_allclose(src.get_output_port().Eval(ctx), expected, atol=1e-15)
    constant = TaskPoseSource(ARM, Q)
    c2 = constant.CreateDefaultContext()
    c2.SetTime(3.0)
    np.testing.assert_array_equal(constant.get_output_port().Eval(c2), pack_pose(p, R, psi))
    with pytest.raises(ValueError, match="increase"):
        TaskPoseSource(ARM, Q, [[1.0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0]])

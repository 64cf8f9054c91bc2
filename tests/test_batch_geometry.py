"""The vectorised kinematics and distances used for the metrics equal the scalar ones."""

import math

import numpy as np

from srs_drake.assembly.metrics import tip_deviation
from srs_drake.core.geometry import (
    closest_point_on_segment,
    closest_point_on_triangle,
    segment_distances,
    triangle_distances,
)
from srs_drake.core.so3 import rotation_angle_between

from .conftest import random_q


def test_fk_batch_equals_the_scalar_fk(parsed):
    arm = parsed.arm
    q = random_q(arm, np.random.default_rng(11), 2000)
    fk = arm.fk_batch(q)
    for k in range(q.shape[0]):
        pts = arm.points(q[k])
        for name in ("S", "P", "E", "A", "W", "T"):
            assert np.allclose(fk[name][k], pts[name], atol=1e-12, rtol=0)
        R, _ = arm.tip_pose_matrix(q[k])
        assert np.allclose(fk["R_WT"][k], R, atol=1e-12, rtol=0)
        assert abs(math.remainder(fk["psi"][k] - arm.arm_angle(q[k]), 2 * math.pi)) < 1e-10


def test_fk_batch_marks_the_undefined_arm_angle():
    from srs_drake.kinematics import srs_arm_from_model_file
    from srs_drake.plant.models import ARM, model_path

    arm = srs_arm_from_model_file(model_path(ARM))
    fk = arm.fk_batch(np.zeros((1, 7)))  # stretched upright: the wrist on the joint-1 axis
    assert np.isnan(fk["psi"][0])


def test_batch_distances_equal_the_closest_points():
    rng = np.random.default_rng(12)
    n = 5000
    a, b, c = (rng.normal(size=(n, 3)) for _ in range(3))
    p = rng.normal(size=(n, 3)) * 1.5
    b[:50] = a[:50]  # degenerate segments and triangles
    c[50:100] = 0.5 * (a[50:100] + b[50:100])
    seg = segment_distances(a, b, p)
    tri = triangle_distances(a, b, c, p)
    for k in range(n):
        s_ref = np.linalg.norm(p[k] - closest_point_on_segment(a[k], b[k], p[k]))
        t_ref = np.linalg.norm(p[k] - closest_point_on_triangle(a[k], b[k], c[k], p[k]))
        assert abs(seg[k] - s_ref) < 1e-9
        assert abs(tri[k] - t_ref) < 1e-9


def test_tip_deviation_equals_the_scalar_measures(arm):
    rng = np.random.default_rng(13)
    q = random_q(arm, rng, 500, margin=0.2)
    q_task = random_q(arm, rng, 500, margin=0.2)
    task = np.zeros((13, 500))
    for k in range(500):
        R, p = arm.tip_pose_matrix(q_task[k])
        task[:3, k], task[3:12, k], task[12, k] = p, R.ravel(), arm.arm_angle(q_task[k])
    dev_p, dev_R, dev_psi = tip_deviation(arm, q.T, task)
    for k in range(500):
        R, p = arm.tip_pose_matrix(q[k])
        assert abs(dev_p[k] - np.linalg.norm(p - task[:3, k])) < 1e-12
        assert abs(dev_R[k] - rotation_angle_between(R, task[3:12, k].reshape(3, 3))) < 1e-7
        ref = abs(math.remainder(arm.arm_angle(q[k]) - task[12, k], 2 * math.pi))
        assert abs(dev_psi[k] - ref) < 1e-10

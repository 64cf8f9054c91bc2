"""The known world's compiled closest points (core.known_world) against brute force."""

import numpy as np
import pytest

from srs_drake.core import known_world as kw
from srs_drake.core.damper_qp import SEGMENTS
from srs_drake.core.obstacle_path import BoxSpec


def _random_box(rng):
    return BoxSpec(
        size=list(rng.uniform(0.02, 0.8, 3)),
        position=list(rng.uniform(-0.5, 0.5, 3)),
        rpy_deg=list(rng.uniform(-180.0, 180.0, 3)),
    )


def _box_arrays(box):
    return box.rotation(), np.asarray(box.position, float), 0.5 * np.asarray(box.size, float)


def test_point_box_matches_the_box_spec_and_its_normal_is_the_gradient():
    rng = np.random.default_rng(11)
    for _ in range(2000):
        box = _random_box(rng)
        p = rng.uniform(-1.0, 1.0, 3)
        d, n = kw.point_box(p, *_box_arrays(box))
        assert d == pytest.approx(float(box.signed_distance(p[None])[0]), abs=1e-12)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-12)
        # the gradient: a small step along n changes the distance by the step (away
        # from the box's medial surfaces, where the gradient is not defined)
        step = 1e-6
        ahead = float(box.signed_distance((p + step * n)[None])[0])
        if d > 1e-4:
            assert ahead - d == pytest.approx(step, rel=1e-3)


def test_segment_box_is_the_minimum_over_the_segment():
    rng = np.random.default_rng(12)
    s_dense = np.linspace(0.0, 1.0, 4001)
    for _ in range(2000):
        box = _random_box(rng)
        a, b = rng.uniform(-1.0, 1.0, 3), rng.uniform(-1.0, 1.0, 3)
        s, d, n = kw.segment_box(a, b, *_box_arrays(box))
        dense = box.signed_distance(a + s_dense[:, None] * (b - a))
        # never above the dense minimum, and the point it names is at that distance
        assert d <= dense.min() + 1e-12
        assert d == pytest.approx(float(box.signed_distance((a + s * (b - a))[None])[0]), abs=1e-12)
        # the dense grid is 1/4000 of the segment apart: within one step's distance
        assert d >= dense.min() - np.linalg.norm(b - a) / 4000.0 - 1e-12
        assert 0.0 <= s <= 1.0 and np.linalg.norm(n) == pytest.approx(1.0)


def _arm_points(rng):
    S = np.array([0.0, 0.0, 0.36]) + rng.normal(0.0, 0.02, 3)
    E = S + rng.normal(0.0, 1.0, 3) * 0.2
    W = E + rng.normal(0.0, 1.0, 3) * 0.2
    T = W + rng.normal(0.0, 1.0, 3) * 0.1
    return np.array([S, E, W, T])


def test_world_contacts_are_the_closest_pairs_by_brute_force():
    rng = np.random.default_rng(13)
    radii = np.array([0.08, 0.07, 0.06, 0.05])
    base = np.zeros(3)
    s_dense = np.linspace(0.0, 1.0, 2001)
    for _ in range(500):
        boxes = [_random_box(rng) for _ in range(rng.integers(0, 3))]
        world = kw.world_array(rng.uniform(-0.1, 0.1), boxes)
        P = _arm_points(rng)
        seg, s, d, n = kw.world_contacts(P, radii, base, world)
        assert len(d) == kw.world_pairs(world) == 5 + 3 * len(boxes)
        for row in range(len(d)):
            a, b = P[SEGMENTS[seg[row]][0]], P[SEGMENTS[seg[row]][1]]
            dense = a + s_dense[:, None] * (b - a)
            r = radii[SEGMENTS[seg[row]][3]]
            if row < 3:  # the floor
                want = (dense[:, 2] - world[0]).min() - r
                assert seg[row] == row and n[row] == pytest.approx([0.0, 0.0, 1.0])
            elif row < 5:  # the base column
                foot = base + np.linspace(0.0, 1.0, 2001)[:, None] * (P[0] - base)
                gaps = np.linalg.norm(dense[:, None, :] - foot[None, ::20, :], axis=2)
                want = gaps.min() - r - radii[0]
                assert d[row] <= want + 1e-12
                assert d[row] >= want - 0.02 * np.linalg.norm(P[0] - base) - 1e-9
                continue
            else:
                box = boxes[(row - 5) // 3]
                want = box.signed_distance(dense).min() - r
            step = np.linalg.norm(b - a) / 2000.0
            assert want - step - 1e-12 <= d[row] <= want + 1e-12
            # the normal points from the world body toward the arm's point
            point = a + s[row] * (b - a)
            if row >= 5 and d[row] + r > 1e-4:
                box = boxes[(row - 5) // 3]
                ahead = float(box.signed_distance((point + 1e-6 * n[row])[None])[0])
                assert ahead > float(box.signed_distance(point[None])[0])


def test_a_world_without_boxes_has_the_fixed_pairs():
    world = kw.world_array(0.0)
    assert kw.world_pairs(world) == kw.FIXED_PAIRS == 5
    P = np.array([[0.0, 0.0, 0.36], [0.0, 0.2, 0.7], [0.0, 0.5, 0.3], [0.0, 0.6, 0.1]])
    seg, s, d, n = kw.world_contacts(P, np.full(4, 0.05), np.zeros(3), world)
    # the hand's lowest point is the tip, 0.1 m up: 0.05 m of clearance
    assert (seg[2], s[2], d[2]) == (2, 1.0, pytest.approx(0.05))


def test_world_damper_rows_are_the_rate_of_each_contact_distance():
    """2000 random states of the shipped arm near a floor and a box: each active world
    row times qdot is minus the rate of its contact's distance (a central difference of
    world_contacts along qdot), and its bound is NEO's damper of that distance."""
    from srs_drake.assembly.diagram import build_diagram
    from srs_drake.assembly.scenario import load_scenario
    from srs_drake.core.damper_qp import ArmAxes, world_damper_rows

    s = load_scenario("elbow")
    arm = build_diagram(s, method="none").arm
    axes = ArmAxes(arm)
    radii = np.array([0.08, 0.07, 0.06, 0.05])
    base = np.asarray(arm.p_WB, float)
    rng = np.random.default_rng(14)
    d_i, d_s, gain = 0.3, 0.05, 1.0
    checked = 0
    for _ in range(2000):
        q = np.clip(np.asarray(s.arm.q_task) + rng.uniform(-1.2, 1.2, 7), arm.q_lower, arm.q_upper)
        _, _, P, _ = axes.at(q)
        box = BoxSpec(
            size=list(rng.uniform(0.05, 0.4, 3)),
            position=list(P[rng.integers(1, 4)] + rng.normal(0.0, 0.2, 3)),
            rpy_deg=list(rng.uniform(-180.0, 180.0, 3)),
        )
        world = kw.world_array(P[1:, 2].min() - rng.uniform(0.1, 0.3), [box])
        m = kw.world_pairs(world)
        A, bu = np.zeros((m, 7)), np.zeros(m)
        o, z, P, _ = axes.at(q)
        world_damper_rows(o, z, P, radii, base, world, True, d_i, d_s, gain, A, bu, 0, 0)
        _, _, d, _ = kw.world_contacts(P, radii, base, world)
        qdot = rng.normal(0.0, 1.0, 7)
        eps = 1e-6
        d_p = kw.world_contacts(axes.at(q + eps * qdot)[2], radii, base, world)[2]
        d_m = kw.world_contacts(axes.at(q - eps * qdot)[2], radii, base, world)[2]
        rate = (d_p - d_m) / (2.0 * eps)
        for j in range(m):
            if d[j] >= d_i:
                assert bu[j] >= 1e29 and not A[j].any()
                continue
            assert bu[j] == pytest.approx(gain * (d[j] - d_s) / (d_i - d_s))
            seg = kw.world_contacts(P, radii, base, world)[0][j]
            # outside the body a closest point is unique and the distance smooth (inside
            # a box it is a kink of the face distances: the row is a subgradient there)
            if d[j] + radii[SEGMENTS[seg][3]] > 1e-3:
                assert A[j] @ qdot == pytest.approx(-rate[j], rel=1e-4, abs=1e-6), j
                checked += 1
    assert checked > 2000, checked

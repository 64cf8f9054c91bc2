"""The vectorised kinematics and distances used for the metrics equal the scalar ones."""

import math

import numpy as np

from srs_drake.assembly.metrics import tip_deviation
from srs_drake.core.geometry import (
    ConvexPolytope,
    closest_point_on_segment,
    closest_point_on_triangle,
    point_triangle_distances,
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


def _hull_distance_by_definition(hull: ConvexPolytope, p) -> float:
    """The signed distance of one point from its definition: inside, the largest facet
    plane distance; outside, the least distance to any facet triangle (every one)."""
    plane = hull.normals @ p - hull.offsets
    if plane.max() <= 0.0:
        return float(plane.max())
    a, ab, bc = hull.starts[0], hull.edges[0], hull.edges[1]
    d = point_triangle_distances(p[None, :], a, a + ab, a + ab + bc)
    return float(d.min())


def test_compiled_hull_distance_equals_its_definition():
    """Random convex polytopes (affine images of icospheres, 80 to 1,280 facets; fixed
    seed) and 6,000 points in and around them: the compiled signed distance equals the
    definition (inside: the deepest facet plane; outside: the nearest triangle, all of
    them measured) to 1e-12 m; with an `upper` cap, a point nearer than the cap gets its
    exact distance and any other a value between the cap and its distance; bounds()
    brackets the distance."""
    import trimesh

    rng = np.random.default_rng(81)
    outside = capped = 0
    for _ in range(20):
        mesh = trimesh.creation.icosphere(subdivisions=int(rng.integers(1, 4)))
        A = rng.normal(size=(3, 3)) * 0.1
        mesh.vertices = mesh.vertices @ A.T + rng.normal(size=3) * 0.05
        hull = ConvexPolytope(mesh.vertices, mesh.faces)
        scale = np.abs(mesh.vertices).max()
        points = rng.normal(size=(300, 3)) * scale
        got = hull.signed_distance(points)
        want = np.array([_hull_distance_by_definition(hull, p) for p in points])
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)
        outside += int((want > 0.0).sum())
        lower, upper = hull.bounds(points)
        assert np.all(lower <= want + 1e-12) and np.all(want <= upper + 1e-12)
        cap = rng.uniform(0.0, 2.0 * scale, points.shape[0])
        short = hull.signed_distance(points, upper=cap)
        exact = want < cap
        np.testing.assert_allclose(short[exact], want[exact], rtol=0.0, atol=1e-12)
        assert np.all(short[~exact] <= want[~exact] + 1e-12)
        assert np.all(short[~exact] >= cap[~exact] - 1e-12)
        capped += int((~exact).sum())
    assert outside > 2000 and capped > 500


def test_hull_distance_gradient_is_the_closest_features_direction():
    """Random convex polytopes and 6,000 points in and around them: the gradient that
    comes with the compiled distance is a unit vector, and moving a point along it by a
    small step changes the distance by that step, to first order: it equals central
    differences to 1e-6 wherever the one-sided slopes agree (at a kink, where two facets
    or features are equally near, no gradient exists)."""
    import trimesh

    rng = np.random.default_rng(82)
    h, checked = 1e-6, 0
    for _ in range(20):
        mesh = trimesh.creation.icosphere(subdivisions=int(rng.integers(1, 4)))
        A = rng.normal(size=(3, 3)) * 0.1
        mesh.vertices = mesh.vertices @ A.T + rng.normal(size=3) * 0.05
        hull = ConvexPolytope(mesh.vertices, mesh.faces)
        points = rng.normal(size=(300, 3)) * np.abs(mesh.vertices).max()
        d, g = hull.signed_distance_gradient(points)
        np.testing.assert_array_equal(d, hull.signed_distance(points))
        np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)
        for e in np.eye(3):
            ahead = (hull.signed_distance(points + h * e) - d) / h
            behind = (d - hull.signed_distance(points - h * e)) / h
            smooth = np.abs(ahead - behind) < 1e-3  # a kink's one-sided slopes differ by O(1)
            central = 0.5 * (ahead + behind)
            np.testing.assert_allclose((g @ e)[smooth], central[smooth], rtol=0.0, atol=1e-6)
            checked += int(smooth.sum())
    assert checked > 17000

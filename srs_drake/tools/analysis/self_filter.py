"""How well the extractor's geometric self-filter separates the arm from an obstacle,
scored against the renderer's ground truth: RgbdSensor's label image.

On random arm configurations (around the scenario's q_task) with a sphere placed at a
random clearance from the arm's collision geometry, the scenario's camera renders a
depth and a label image of the same frame. Every valid pixel inside the workspace box
is back-projected and classified by the extractor's own test (farther than self_margin
from the arm's capsules: kept): four part capsules on an arm of primitives, one capsule
per link on a mesh arm, as the diagram builds them. Reported: the share of the arm's
pixels that the filter removes, and the share of the obstacle's pixels that it keeps
over the frames whose true clearance (ArmGeometry: the arm's collision geometry) is at
least 3 cm, and apart for 1-3 cm. With near=True the self-filter of rvg-plus: per-link
capsules on every arm and obstacle points beyond front_end.near_margin kept when they
join the obstacle (core.perception.self_filter). With the scenario's camera noise on, the
depth gets the Kinect's axial noise as the DepthSensor adds it (seeded).
"""

import numpy as np

FAR_CLEARANCE = 0.03  # m: an obstacle at least this far from the arm must be kept


def self_filter_score(
    scenario, frames: int = 40, seed: int = 0, spread: float = 0.6, near: bool = False
) -> dict:
    """Scores the self-filter of `scenario`'s arm, camera and extractor settings (near:
    rvg-plus's)."""
    rig = _LabelRig(scenario, frames, near, seed)
    rng = np.random.default_rng(seed)
    counts = {"arm": [0, 0], "far": [0, 0], "near": [0, 0]}  # [pixels, right ones]
    for k in range(frames):
        q = np.clip(rig.q_task + rng.uniform(-spread, spread, 7), rig.arm.q_lower, rig.arm.q_upper)
        pts = rig.arm.points(q)
        chain = [pts[n] for n in ("S", "E", "W", "T")]
        i = rng.integers(0, 3)
        on_arm = chain[i] + rng.uniform(0.0, 1.0) * (chain[i + 1] - chain[i])
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        # The sphere's surface 1-15 cm from the arm's, measured on its collision geometry.
        center = _place(rig, q, on_arm, direction, rng.uniform(0.01, 0.15))
        arm_px, obstacle_px, clearance = rig.frame(k, q, center)
        counts["arm"][0] += arm_px.size
        counts["arm"][1] += int(np.count_nonzero(~arm_px))
        band = "far" if clearance >= FAR_CLEARANCE else "near"
        counts[band][0] += obstacle_px.size
        counts[band][1] += int(np.count_nonzero(obstacle_px))
    share = {k: (v[1] / v[0] if v[0] else float("nan")) for k, v in counts.items()}
    return {
        "frames": frames,
        "filter": "near (rvg-plus)" if near else "margin",
        "noise": bool(scenario.camera.noise),
        "capsules": "per link" if rig.links is not None else "per part",
        "capsule_radii_m": [
            float(r) for r in (rig.links.r if rig.links is not None else rig.radii)
        ],
        "arm_pixels": counts["arm"][0],
        "arm_pixels_removed_share": share["arm"],
        "obstacle_pixels_3cm_plus": counts["far"][0],
        "obstacle_pixels_kept_share_3cm_plus": share["far"],
        "obstacle_pixels_1_3cm": counts["near"][0],
        "obstacle_pixels_kept_share_1_3cm": share["near"],
    }


def format_score(score: dict) -> str:
    return (
        f"self-filter ({score['filter']}{', noise' if score['noise'] else ''}) over "
        f"{score['frames']} frames (capsules {score['capsules']}, radii "
        f"{', '.join(f'{r:.3f}' for r in score['capsule_radii_m'])} m): arm pixels removed "
        f"{100 * score['arm_pixels_removed_share']:.2f} % of {score['arm_pixels']}; obstacle "
        f"pixels kept {100 * score['obstacle_pixels_kept_share_3cm_plus']:.2f} % at >= 3 cm "
        f"({score['obstacle_pixels_3cm_plus']} px), "
        f"{100 * score['obstacle_pixels_kept_share_1_3cm']:.2f} % at 1-3 cm "
        f"({score['obstacle_pixels_1_3cm']} px)"
    )


def _place(rig, q, on_arm, direction, clearance: float) -> np.ndarray:
    """A sphere centre along `direction` from a point of the arm whose true clearance is
    `clearance` (bisection on the distance along the ray)."""
    lo, hi = 0.0, 0.6
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        c = on_arm + mid * direction
        d = rig.geometry.clearance(q[None, :], c[None, :], rig.radius)[0]
        lo, hi = (mid, hi) if d < clearance else (lo, mid)
    return on_arm + hi * direction


class _LabelRig:
    """The arm, a floor, one sphere and the scenario's camera with depth and labels."""

    def __init__(self, s, frames: int, near: bool = False, seed: int = 0):
        from pydrake.geometry import (
            ClippingRange,
            ColorRenderCamera,
            DepthRange,
            DepthRenderCamera,
            MakeRenderEngineVtk,
            RenderCameraCore,
            RenderEngineVtkParams,
        )
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.sensors import CameraInfo, RgbdSensor

        from srs_drake.core.obstacle_path import ObstacleSpec
        from srs_drake.core.perception import CameraIntrinsics, look_at
        from srs_drake.plant.arm_geometry import ArmGeometry
        from srs_drake.plant.arm_plant import add_arm_plant
        from srs_drake.plant.arm_preparation import prepare_arm
        from srs_drake.plant.arm_reader import read_srs_arm
        from srs_drake.systems.scripted_obstacle import ScriptedObstacle

        self.s, self.radius = s, 0.05
        self.q_task = np.asarray(s.arm.q_task, float)
        model = prepare_arm(s.arm)
        b = DiagramBuilder()
        self.plant, sg, self.inst = add_arm_plant(b, model=model, q0=None, floor=True)
        tip = self.plant.GetFrameByName(model.tip_frame_name, self.inst)
        self.arm = read_srs_arm(self.plant, self.inst, tip, model.srs_tolerance)
        self.geometry = ArmGeometry(self.plant, sg, self.inst, self.arm, tip)
        self.radii = self.geometry.capsule_radii()
        self.links = self.geometry.link_capsules() if self.geometry.has_hulls or near else None
        self.params = s.extractor
        self.near = s.front_end if near else None  # the near filter's numbers
        self.noise = np.random.default_rng([seed, 1]) if s.camera.noise else None
        # The sphere jumps to frame k's place at t = k (waypoints set per frame).
        spec = ObstacleSpec([[float(k), 0.0, 5.0, 0.0] for k in range(frames)], self.radius)
        self.obstacle = b.AddSystem(ScriptedObstacle(sg, [spec]))
        b.Connect(
            self.obstacle.GetOutputPort("geometry_pose"),
            sg.get_source_pose_port(self.obstacle.source_id),
        )
        sg.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        cam = s.camera
        info = CameraInfo(width=cam.width, height=cam.height, fov_y=cam.fov_y)
        core = RenderCameraCore("vtk", info, ClippingRange(0.05, 12.0), RigidTransform())
        self.p_WC = np.asarray(cam.position, float)
        self.R_WC = look_at(self.p_WC, cam.target)
        X_WC = RigidTransform(RotationMatrix(self.R_WC), self.p_WC)
        self.sensor = b.AddSystem(
            RgbdSensor(
                sg.world_frame_id(),
                X_WC,
                ColorRenderCamera(core, False),
                DepthRenderCamera(core, DepthRange(0.1, 10.0)),
            )
        )
        b.Connect(sg.get_query_output_port(), self.sensor.query_object_input_port())
        self.intr = CameraIntrinsics.from_camera_info(info)
        self.diagram = b.Build()
        self.ctx = self.diagram.CreateDefaultContext()
        self.arm_labels = [int(i) for i in self.plant.GetBodyIndices(self.inst)]

    def frame(self, k: int, q, center):
        """(removed-or-not of the arm's pixels as kept flags, kept flags of the obstacle's
        pixels, the true clearance) of one frame."""
        from srs_drake.core.perception import (
            ArmCapsules,
            NearFilter,
            kinect_axial_sigma,
            self_filter,
        )
        from srs_drake.systems.scripted_obstacle import OBSTACLE_LABEL_BASE

        self.obstacle.specs[0].waypoints[k] = [float(k), *map(float, center)]
        self.ctx.SetTime(float(k))  # the obstacle's pose is a function of time
        plant_ctx = self.plant.GetMyMutableContextFromRoot(self.ctx)
        self.plant.SetPositions(plant_ctx, self.inst, q)
        sensor_ctx = self.sensor.GetMyContextFromRoot(self.ctx)
        depth = np.asarray(self.sensor.depth_image_32F_output_port().Eval(sensor_ctx).data)[..., 0]
        label = np.asarray(self.sensor.label_image_output_port().Eval(sensor_ctx).data)[..., 0]
        if self.noise is not None:
            with np.errstate(invalid="ignore", over="ignore"):
                depth = depth + self.noise.standard_normal(depth.shape) * kinect_axial_sigma(depth)
        p, lab = self._points(depth, label)
        if self.links is not None:
            capsules = self.links(q)
        else:
            capsules = ArmCapsules.from_points(self.arm.points(q), self.arm.p_WB, self.radii)
        near = None
        if self.near is not None:

            def exact(points):
                return self.geometry.surface_distance(q, points)

            near = NearFilter(self.near.near_margin, self.near.link_distance, exact)
        kept = self_filter(p, capsules.surface_distance(p), self.params, near)
        is_arm = np.isin(lab, self.arm_labels)
        is_obstacle = lab == OBSTACLE_LABEL_BASE
        clearance = float(self.geometry.clearance(q[None, :], center[None, :], self.radius)[0])
        return kept[is_arm], kept[is_obstacle], clearance

    def _points(self, depth, label):
        """World points and labels of the valid pixels inside the workspace box."""
        cam, box = self.s.camera, self.s.extractor
        v, u = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]]
        ok = np.isfinite(depth) & (depth >= cam.z_min) & (depth <= cam.z_max)
        z = depth[ok].astype(float)
        ray = np.stack(
            [
                (u[ok] - self.intr.cx) / self.intr.fx,
                (v[ok] - self.intr.cy) / self.intr.fy,
                np.ones(z.size),
            ],
            1,
        )
        p = (ray * z[:, None]) @ self.R_WC.T + self.p_WC
        inside = np.all((p >= box.box_min) & (p <= box.box_max), axis=1)
        return p[inside], label[ok][inside]

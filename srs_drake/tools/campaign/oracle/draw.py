"""One draw as the oracle sees it, and the observation diagram that watches it.

The oracle may not react before the project's own perception could have: first sight is
the capture time of the first frame in which the shared front end reports the obstacle,
in a run where the arm follows the task as with no method. That run's state log is also
the baseline every certificate starts from (the plant state at t0) and the clearance a
certificate must keep before t0.
"""

from __future__ import annotations

import math

import numpy as np

from srs_drake.tools.campaign.config import CampaignConfig


def observation_method():
    """The pipeline the observation diagram runs: the shared front end (the near
    self-filter, as every method but the paper's rvg) without the tracker's memory, no
    reaction system, no speed scale: the arm follows the task. Not a registered method
    (no scenario can name it): a Method of its own for DiagramAssembly."""
    from srs_drake.assembly.methods import Method

    return Method(
        "observation", "observation", "perception watching, nothing reacting", front_end="shared"
    )


def observation_diagram(scenario):
    """The observation diagram: the plant and the obstacle's path, the arm following the
    task through the CommandStream as with no method, and the camera, the depth sensor
    and the shared front end watching without anything reacting; the loggers of
    build_diagram plus each frame's capture time, which dates first sight."""
    from srs_drake.assembly.diagram import DiagramAssembly

    a = DiagramAssembly(scenario, observation_method(), 1e-3)
    a.add_plant()
    a.add_obstacles()
    a.add_joint_control()
    a.add_perception()
    a.add_method_system()  # none: the stream follows the task
    a.add_loggers()
    a.log("capture_time", a.systems["depth_sensor"].GetOutputPort("capture_time"))
    return a.build()


class Draw:
    """One draw as the oracle sees it: the scenario (its obstacle a campaign's sphere on
    a path of waypoints start, start, target, target, start, or a person's arm reaching
    from rest to a target and back), where on the arm it aims (the arc length fraction of
    S-E-W-T) and its speed, then (observe) the no-reaction run watched by perception.

    The plan sees the obstacle as spheres (`centers`, `radii`): a sphere as itself, a
    capsule (each segment of a person's arm) as spheres along its axis at most a radius
    apart, each of radius sqrt(r^2 + (h / 2)^2) for a spacing h, so that together they
    cover the capsule (the plan is conservative by at most 0.12 r; its certificate is
    judged on the exact clearance)."""

    def __init__(self, scenario, target_fraction: float, speed: float):
        self.scenario = scenario
        self.fraction, self.speed = float(target_fraction), float(speed)
        self.spec = scenario.obstacle
        if self.spec.shape == "human_arm":
            reach = self.spec.human_arm
            self.t_arrive = float(reach.start + reach.duration)
            self.start = np.asarray(reach.rest_point(), float)
            self.target = np.asarray(reach.target, float)
        else:
            wp = np.asarray(self.spec.waypoints, float)
            self.t_arrive = float(wp[2, 0])
            self.start, self.target = wp[1, 1:], wp[2, 1:]
        self.duration = float(scenario.duration)
        self.bodies = self.spec.bodies()
        self.capsules = any(body.shape != "sphere" for body in self.bodies)
        self._cover = []  # (body, fraction along its axis from -1/2 to 1/2)
        radii = []
        for body in self.bodies:
            r, length = float(body.radius), float(body.length if body.shape != "sphere" else 0.0)
            n = 1 if length <= 0.0 else int(math.ceil(length / r)) + 1
            h = length / (n - 1) if n > 1 else 0.0
            for k in range(n):
                self._cover.append((body, (k / (n - 1) - 0.5) if n > 1 else 0.0))
                radii.append(r if n == 1 else math.sqrt(r * r + 0.25 * h * h))
        self.radii = np.array(radii)
        self.boxes = list(scenario.boxes)

    @classmethod
    def of_campaign(cls, config: CampaignConfig, index: int) -> Draw:
        from srs_drake.tools.campaign.sampling import sample_run

        scenario, draws = sample_run(config, index)
        return cls(scenario, draws["target_fraction"], draws["speed_mps"])

    def observe(self):
        """The no-reaction run with perception: baseline state log, first sight, the
        reaction range's entry and the baseline's first contact."""
        from srs_drake.assembly.metrics import reaction_onset
        from srs_drake.assembly.simulate import simulate

        built = observation_diagram(self.scenario)
        logs, _ = simulate(built, progress=False)
        self.built, self.arm, self.geometry = built, built.arm, built.geometry
        self.t, self.x = logs["arm_state"]
        found_t, found = logs["obstacle_found"]
        seen = np.flatnonzero(found.max(axis=0) > 0.0)
        self.first_sight = math.nan
        if seen.size:
            capture_t, capture = logs["capture_time"]
            k = min(int(np.searchsorted(capture_t, found_t[seen[0]])), capture_t.size - 1)
            self.first_sight = float(capture[0, k])
        onset = reaction_onset(built, logs)
        self.entry = float(self.t[onset][0]) if onset.any() else math.nan
        self.contact_series = contact_series(self, self.x[:7].T, self.t, logs["clearance"])
        bad = np.flatnonzero(self.contact_series.min(axis=0) < 0.0)
        self.contact = float(self.t[bad[0]]) if bad.size else math.nan
        self.contact_with = ""
        if bad.size:
            names = ("obstacle", "floor", "self", "box")
            self.contact_with = ",".join(
                n for n, row in zip(names, self.contact_series) if row.min() < 0.0
            )
        return self

    def centers(self, times) -> np.ndarray:
        """(N, S, 3): the obstacle's covering spheres' centres (class docstring) at each
        time (one sphere: the obstacle's centre)."""
        out = np.empty((np.atleast_1d(times).size, len(self._cover), 3))
        for n, t in enumerate(np.atleast_1d(times)):
            poses = {}
            for j, (body, along) in enumerate(self._cover):
                if id(body) not in poses:
                    poses[id(body)] = (
                        body.pose(t) if body.shape != "sphere" else (None, body.position(t))
                    )
                R, p = poses[id(body)]
                out[n, j] = p if R is None else p + along * float(body.length) * R[:, 2]
        return out

    def state_at(self, t: float):
        """The baseline's plant state at the first logged step at or after t."""
        k = min(int(np.searchsorted(self.t, t - 1e-9)), self.t.size - 1)
        return float(self.t[k]), self.x[:7, k].copy(), self.x[7:, k].copy()


def contact_series(draw: Draw, q: np.ndarray, t: np.ndarray, clearance=None) -> np.ndarray:
    """(3 or 4, N): clearance to the obstacle, the floor, the arm itself and, where the
    scenario declares boxes, the boxes at each sample (self and boxes: every 10th
    sample, held between); the baseline and every certificate are judged by it alike. A
    sphere's clearance is exact at every sample; a capsule's (a person's arm) is the
    clearance monitor's log `clearance` (times, values), exact at its 10 ms samples and
    held between, as the campaigns' metrics take it."""
    from srs_drake.plant.arm_contact import box_clearance, floor_clearance, self_contact

    g = draw.geometry
    if draw.capsules:
        t_log, values = clearance
        k = np.clip(np.searchsorted(t_log, t, side="right") - 1, 0, t_log.size - 1)
        obstacle = np.asarray(values, float).reshape(-1)[k]
    else:
        obstacle = g.clearance(q, draw.centers(t)[:, 0], float(draw.radii[0]))
    floor = floor_clearance(g, q)
    own_links = self_contact(draw.built.model, draw.scenario.arm.q_task)
    own = np.repeat(own_links.min_distance(q[::10]), 10)[: q.shape[0]]
    if not draw.boxes:
        return np.stack([obstacle, floor, own])
    boxes = [float(box_clearance(draw.built.model, x, draw.boxes).min()) for x in q[::10]]
    return np.stack([obstacle, floor, own, np.repeat(boxes, 10)[: q.shape[0]]])

"""The method registry (assembly.methods): one entry per method, read by the loader, the
diagram, the real-arm processes and the reports; a new method is one entry plus its
system, shown here by a toy method that exists only in this test."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.systems.framework import LeafSystem

from srs_drake.assembly import methods
from srs_drake.assembly.diagram import build_diagram
from srs_drake.assembly.methods import Method, get_method, method_names, register, unregister
from srs_drake.assembly.scenario import (
    Overrides,
    ScenarioError,
    load_scenarios,
    resolve_scenarios_path,
)
from srs_drake.assembly.simulate import run_method
from srs_drake.core.pose import POSE_SIZE


class RaiseTheTarget(LeafSystem):
    """A toy reaction: the task pose, 5 cm higher whenever an obstacle is seen."""

    def __init__(self, num_points: int):
        super().__init__()
        self._task = self.DeclareVectorInputPort("task_pose", POSE_SIZE)
        self._found = self.DeclareVectorInputPort("obstacle_found", num_points)
        self.DeclareVectorOutputPort("pose_target", POSE_SIZE, self._calc)

    def _calc(self, context, output):
        pose = np.array(self._task.Eval(context))
        if np.any(self._found.Eval(context) > 0.5):
            pose[2] += 0.05
        output.SetFromVector(pose)


def _add_toy(a):
    system = a.add("raise_the_target", RaiseTheTarget(a.s.reaction.num_points))
    a.connect_obstacle(system)
    a.builder.Connect(a.task.get_output_port(), system.GetInputPort("task_pose"))
    return system


@pytest.fixture
def toy():
    register(Method("toy", "a toy", "raises the target when it sees something", reaction=_add_toy))
    try:
        yield
    finally:
        unregister("toy")
    assert "toy" not in method_names()


def test_a_method_added_in_one_entry_loads_builds_and_runs(toy):
    path = resolve_scenarios_path(None)
    s = load_scenarios(path, Overrides(["method=toy", "duration=1.2"]))["elbow"]
    assert s.method == "toy"
    built = build_diagram(s)
    assert "raise_the_target" in built.systems and "obstacle_extractor" in built.systems
    _, logs, metrics = run_method(s, "toy", progress=False)
    assert metrics["all_finite"]
    # The toy reacted: its target rose by 5 cm once the camera saw the obstacle.
    task, command = logs["task_pose"][1], logs["pose_command"][1]
    assert np.max(command[2] - task[2]) > 0.01


def test_an_unknown_method_is_refused_naming_the_known_ones():
    with pytest.raises(ScenarioError, match="must be one of rvg, "):
        load_scenarios(resolve_scenarios_path(None), Overrides(["method=toy"]))
    with pytest.raises(ValueError, match="unknown method 'toy'; known: rvg"):
        get_method("toy")


def test_the_registry_says_what_each_method_puts_in_the_diagram():
    s = load_scenarios(resolve_scenarios_path(None))["elbow"]
    for name in method_names():
        m = get_method(name)
        built = build_diagram(dc.replace(s, duration=0.1), method=name)
        names = set(built.systems)
        assert ("obstacle_extractor" in names) == m.perceives, name
        assert ("obstacle_tracker" in names) == m.tracked, name
        assert ("command_stream" in names) == (not m.joint_command), name
        assert ("proximity_speed_scale" in names) == m.speed_scale, name
        assert ("reaction_vector_generator" in names) == (m.reaction is methods.add_rvg), name


def test_a_name_is_registered_once():
    with pytest.raises(ValueError, match="exists"):
        register(Method("rvg", "again", "a second rvg"))
    with pytest.raises(ValueError, match="joint command needs a reaction"):
        Method("broken", "b", "joint command without a system", command="joint")

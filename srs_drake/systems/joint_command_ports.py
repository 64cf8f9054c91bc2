"""The output ports of a system that commands the joint controller itself (the QP peer,
the path barrier): its desired state, desired acceleration and pose command, read from
its discrete groups q_d, v_d and a_d."""

import numpy as np

from srs_drake.core.pose import POSE_SIZE, pack_pose


def declare_joint_command_outputs(system, arm, groups) -> None:
    """Declares on `system` (a LeafSystem whose discrete groups `groups` hold q_d, v_d and
    a_d, 7 each): desired_state [q_d, v_d] (14), desired_acceleration a_d (7) and
    pose_command (13: the tip pose and arm angle of q_d; psi 0 where the arm angle is
    undefined), in that order."""

    def desired(context, output):
        q = context.get_discrete_state(groups["q_d"]).value()
        v = context.get_discrete_state(groups["v_d"]).value()
        output.SetFromVector(np.concatenate([q, v]))

    def pose(context, output):
        q = context.get_discrete_state(groups["q_d"]).value()
        R, p = arm.tip_pose_matrix(q)
        try:
            psi = arm.arm_angle(q)
        except ArithmeticError:
            psi = 0.0
        output.SetFromVector(pack_pose(p, R, psi))

    q_d, v_d = (
        system.discrete_state_ticket(groups["q_d"]),
        system.discrete_state_ticket(groups["v_d"]),
    )
    system.DeclareVectorOutputPort("desired_state", 14, desired, {q_d, v_d})
    system.DeclareStateOutputPort("desired_acceleration", groups["a_d"])
    system.DeclareVectorOutputPort("pose_command", POSE_SIZE, pose, {q_d})

"""The vOTG and the IK stream as one compiled tick, for the fused 1 kHz command system.

VectorOtg and AnalyticIk are two systems: at tick k the IK emits step_k = IK(command_k,
step_{k-1}) and the vOTG moves command_k to command_{k+1} with step_k's speed scale. The
same sequence, computed one update at a time: if the state holds command_k and step_k,
then

    command_{k+1} = vOTG(command_k, target_k, speed scale of step_k)
    step_{k+1}    = IK(command_{k+1}, step_k)

so one call per tick does both, and step_k can be output from the state (no computation
when the controller reads it). Same kernels as the two systems (pose_otg.vector_otg_tick,
ik_stream.ik_tick), so the commands are the same bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from srs_drake.core import ik_stream
from srs_drake.core.pose_otg import vector_otg_tick


@njit(cache=True)
def command_tick(
    command, rest, step, votg_settings, ik_settings, target, has_target, scale, tol, work
):
    """One tick in place: the vOTG on (command, rest) with the speed scale `scale` (the
    speed scale of `step`, or what a system between the two made of it), then the IK
    stream from `step` onto the new command (ik_settings: ik_stream.stream_tick's
    [kernel constants, settings])."""
    vector_otg_tick(command, rest, votg_settings, target, has_target, scale, tol)
    last = step.copy()
    ik_stream.stream_tick(ik_settings, command, last, step, work)


def first_step(command, ik_settings) -> np.ndarray:
    """step_0: the IK stream's step for the initial command (from the initial configuration
    at rest)."""
    step = np.empty(ik_stream.STEP_SIZE)
    ik_stream.stream_tick(
        ik_settings, command, np.zeros(ik_stream.STEP_SIZE), step, np.empty((8, 8))
    )
    return step

# `srs-drake sweep final-4-slow --out DIR` (a folder of its name): the pre-registered final
# judgement of the path barrier's freeze 4 (docs/benchmark.md). The held-out slow set-up
# on the seed int(hash[:8], 16) + 1 = 1244786126, hash the freeze commit
# 4a31edcd36a0c48599276023eb41645e4e67ca67 ("Freeze: ..."), written after it, so that no
# design choice saw these draws. The path barrier with its frozen parameters
# (diagrams/freeze-4/frozen.yaml: freeze 3's with the late tier and the plan 0.5 s ahead);
# none as it is. NEO (qp-vel) and rvg-plus with the known world and the settings they had
# in final-2 and final-3 (diagrams/tuning-known-world/frozen.yaml), not re-tuned: their
# code is unchanged.
description: "Final judgement 4, slow approaches (0.2-0.5 m/s): path-barrier (freeze 4), NEO, rvg-plus, none"
runs: 216
seed: 1244786126
methods: [path-barrier, qp-vel, rvg-plus, none]
start_pose_spread: 0.3
task_amplitude: 0.08
task_speed: 0.08
obstacle_radius: 0.05
speed: [0.2, 0.5]
approach_distance: 0.75
hold: 0.1
park: 1.0
after: 0.5
target_range: [0.2, 1.0]
scenario:
  reaction:
    attraction: 0.2
  camera:
    width: 320
    height: 240
    noise: true
method_settings:
  path-barrier:
    - "barrier.approach_gain=9.348386697927907"
    - "barrier.horizon=0.11407423275046391"
    - "barrier.influence_distance=0.380836827130399"
    - "barrier.safety_distance=0.06467305680931962"
    - "barrier.task_gain=5.058551264312509"
    - "barrier.braking_share=0.1"
    - "barrier.hidden_depth=0.05"
    - "barrier.late_share=0.5"
    - "barrier.late_gain=30"
    - "barrier.late_safety_distance=0.03"
    - "barrier.plan_horizon=0.5"
    - "barrier.clear_enough=0.25"
    - "barrier.early_slack_cost=100"
  rvg-plus:  # objective 2.2300
    - "reaction.attraction=0.3372216480780631"
    - "reaction.k_psi=2.8296416399885618"
    - "reaction.k_theta=2.402568717128095"
    - "reaction.rho=0.2122785919698005"
    - "rvg_plus.contact_horizon=0.32809573268363523"
    - "rvg_plus.known_world=true"
  qp-vel:  # objective 0.2478
    - "qp.damper_gain=0.824230100118927"
    - "qp.influence_distance=0.5230975222462603"
    - "qp.null_gain=1.5996710023115677"
    - "qp.safety_distance=0.08514566027579193"
    - "qp.task_gain=1.439536430356549"
    - "qp.known_world=true"

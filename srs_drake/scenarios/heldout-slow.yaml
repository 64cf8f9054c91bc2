# `srs-drake sweep heldout-slow`: the benchmark's held-out draws. The randomised campaign's set-up (campaign.yaml: 0.2-0.5 m/s from 0.75 m away),
# on a seed no design or tuning campaign uses (5101; the design campaigns use 2026 and
# 2027, the tuning draws 4242), every method under the one physical budget (10 rad/s^2)
# and, but for the paper's rvg, the one perception front end.
description: "Held out, slow approaches (0.2-0.5 m/s): rvg, rvg-plus, NEO, none"
runs: 216
seed: 5101
methods: [rvg, rvg-plus, qp-vel, none]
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
# The tuned parameters (diagrams/tuning/frozen.yaml, from srs-drake tune on the tuning
# draws); rvg and none run as they are.
method_settings:
  rvg-plus:  # objective 2.2300
    - "reaction.attraction=0.3372216480780631"
    - "reaction.k_psi=2.8296416399885618"
    - "reaction.k_theta=2.402568717128095"
    - "reaction.rho=0.21227859196980053"
    - "rvg_plus.contact_horizon=0.32809573268363523"
  qp-vel:  # objective 0.2479
    - "qp.damper_gain=0.824230100118927"
    - "qp.influence_distance=0.5230975222462603"
    - "qp.null_gain=1.5996710023115677"
    - "qp.safety_distance=0.08514566027579193"
    - "qp.task_gain=1.439536430356549"

# The known world for the peers (issue 34 item 2): NEO and rvg-plus with their tuned
# parameters and the floor and base column known,
# on the fast design draws (seed 7004, the draws of diagrams/design-barrier-3); never a held-out or final seed.
description: "Known world on, fast design draws: NEO and rvg-plus"
runs: 80
seed: 7004
methods: [qp-vel, rvg-plus]
start_pose_spread: 0.3
task_amplitude: 0.08
task_speed: 0.08
obstacle_radius: 0.05
speed: [0.5, 1.6]
approach_distance: 1.2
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
  rvg-plus:  # objective 2.2300 (diagrams/tuning/frozen.yaml)
    - "reaction.attraction=0.3372216480780631"
    - "reaction.k_psi=2.8296416399885618"
    - "reaction.k_theta=2.402568717128095"
    - "reaction.rho=0.21227859196980053"
    - "rvg_plus.contact_horizon=0.32809573268363523"
    - "rvg_plus.known_world=true"
  qp-vel:  # objective 0.2479 (diagrams/tuning/frozen.yaml)
    - "qp.damper_gain=0.824230100118927"
    - "qp.influence_distance=0.5230975222462603"
    - "qp.null_gain=1.5996710023115677"
    - "qp.safety_distance=0.08514566027579193"
    - "qp.task_gain=1.439536430356549"
    - "qp.known_world=true"

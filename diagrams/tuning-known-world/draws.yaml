# The draws of srs_drake/scenarios/tuning-draws.yaml (the same set-up and seed, 4242: the
# draws every tuning used), for NEO and rvg-plus with the known world (the floor and their
# base column: qp.known_world, rvg_plus.known_world), the world the path barrier knows.
description: "Tuning draws (0.2-1.6 m/s), NEO and rvg-plus with the known world"
runs: 216
seed: 4242
methods: [rvg-plus, qp-vel]
start_pose_spread: 0.3
task_amplitude: 0.08
task_speed: 0.08
obstacle_radius: 0.05
speed: [0.2, 1.6]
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
  qp:
    known_world: true
  rvg_plus:
    known_world: true

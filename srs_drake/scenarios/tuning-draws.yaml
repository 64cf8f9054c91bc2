# The draws `srs-drake tune` tunes on (srs_drake/scenarios/tuning.yaml): the randomised
# campaign's set-up with obstacles at 0.2-1.6 m/s (slow and fast together), starting 1.2 m
# from the target, on a seed of their own (4242: neither the design campaigns' 2026 and
# 2027 nor any held-out campaign's). Only the tuned methods run here.
description: "Tuning draws (0.2-1.6 m/s), the tuned methods"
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

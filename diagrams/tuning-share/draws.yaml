# The draws of srs_drake/scenarios/tuning-draws.yaml (the same set-up and seed, 4242, so the
# same draws rvg-plus, NEO and freeze 1 were tuned on), for the path barrier with the
# arm-angle plan and a braking share of 0.1, as designed on the design draws
# (design-barrier/, -2/, -3/: a row counts on a tenth of the link's acceleration budget,
# so that it brakes the closing early enough where the link cannot outrun the obstacle).
description: "Tuning draws (0.2-1.6 m/s), the path barrier with braking share 0.1"
runs: 216
seed: 4242
methods: [path-barrier]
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
  barrier:
    braking_share: 0.1

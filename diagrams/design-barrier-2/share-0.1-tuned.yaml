# This file: braking share 0.1 with the five parameters its own tuning chose
# (diagrams/tuning-share/frozen.yaml), before freezing them.
# This file: braking share 0.1 (0.5 tuned), today's code (free_return on), beside its
# twin of the other share on the same draws.
# Design draws of the path barrier's second version: the fast campaign's set-up (0.5-1.6
# m/s from 1.2 m away) on a seed of its own, 7003, that no benchmark, tuning, held-out or
# final campaign uses; the path barrier with its tuned parameters (not re-tuned).
description: "Design draws 2, fast approaches (0.5-1.6 m/s): path-barrier, braking share 0.1, tuned (diagrams/tuning-share/)"
runs: 80
seed: 7003
methods: [path-barrier]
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
  path-barrier:  # objective 0.2732
    - "barrier.approach_gain=6.216612880637995"
    - "barrier.horizon=0.6343815478730818"
    - "barrier.influence_distance=0.6835366390780069"
    - "barrier.safety_distance=0.05342195980740755"
    - "barrier.task_gain=3.6382896753671528"
    - "barrier.braking_share=0.1"

# This file: braking share 0.5 (0.5 tuned), today's code (free_return on), beside its
# twin of the other share on the same draws.
# Design draws of the path barrier's second version: the fast campaign's set-up (0.5-1.6
# m/s from 1.2 m away) on a seed of its own, 7003, that no benchmark, tuning, held-out or
# final campaign uses; the path barrier with its tuned parameters (not re-tuned).
description: "Design draws 2, fast approaches (0.5-1.6 m/s): path-barrier, braking share 0.5"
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
  path-barrier:  # objective 0.2835
    - "barrier.approach_gain=9.348386697927907"
    - "barrier.horizon=0.11407423275046391"
    - "barrier.influence_distance=0.380836827130399"
    - "barrier.safety_distance=0.06467305680931962"
    - "barrier.task_gain=5.058551264312509"
    - "barrier.braking_share=0.5"

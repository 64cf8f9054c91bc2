# Design draws 4: the path barrier's freeze 2 on the slow design draws (seed 7002, which
# no benchmark, tuning, held-out or final campaign uses) beside its hidden-depth
# correction: a link behind a perceived point along the camera's ray counts as up to
# hidden_depth closer (the camera sees the obstacle's near side only).
# Freeze 2's own rows on these draws (today's code gives the same collisions and medians):
# diagrams/design-barrier/slow-share-0.1/. This file: barrier.hidden_depth 0.05.
description: "Design draws 4, slow approaches (0.2-0.5 m/s): path-barrier, freeze 2 with barrier.hidden_depth 0.05"
runs: 40
seed: 7002
methods: [path-barrier]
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
  path-barrier:  # objective 0.2835
    - "barrier.approach_gain=9.348386697927907"
    - "barrier.horizon=0.11407423275046391"
    - "barrier.influence_distance=0.380836827130399"
    - "barrier.safety_distance=0.06467305680931962"
    - "barrier.task_gain=5.058551264312509"
    - "barrier.braking_share=0.1"
    - "barrier.hidden_depth=0.05"

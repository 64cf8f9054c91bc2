# Design draws 5: the path barrier's median tip deviation. On the design draws freeze 3
# deviates more than NEO on 70 of 77 fast draws (median 384 mm against 273 mm, seed 7004;
# NEO's rows: diagrams/known-world/fast-on/) at the same collisions. Freeze 3 on these
# draws: diagrams/design-barrier-4/fast-7004-hidden-0.05/. Seed 7004 is a design seed:
# no benchmark, tuning, held-out or final campaign uses it. This file: barrier.point_rows false (no row against the perceived point itself, only against its predicted path: on draw 76 the point rows make the arm run ahead of a 0.66 m/s obstacle for 0.7 m instead of stepping out of its path).
description: "Design draws 5, fast approaches (0.5-1.6 m/s), seed 7004: path-barrier, freeze 3 with barrier.point_rows=false"
runs: 80
seed: 7004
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
    - "barrier.braking_share=0.1"
    - "barrier.hidden_depth=0.05"
    - "barrier.point_rows=false"

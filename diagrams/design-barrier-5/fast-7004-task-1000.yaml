# Design draws 5: the path barrier's median tip deviation. On the design draws freeze 3
# deviates more than NEO on 70 of 77 fast draws (median 384 mm against 273 mm, seed 7004;
# NEO's rows: diagrams/known-world/fast-on/) at the same collisions. Freeze 3 on these
# draws: diagrams/design-barrier-4/fast-7004-hidden-0.05/. Seed 7004 is a design seed:
# no benchmark, tuning, held-out or final campaign uses it. This file: barrier.task_cost 1000 (the tip task 10 times stiffer against the rows).
description: "Design draws 5, fast approaches (0.5-1.6 m/s), seed 7004: path-barrier, freeze 3 with barrier.task_cost=1000"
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
    - "barrier.task_cost=1000"

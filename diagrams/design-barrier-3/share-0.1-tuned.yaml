# This file: braking share 0.1 with the five parameters its own tuning chose
# (diagrams/tuning-share/frozen.yaml), before freezing them.
# Design draws 3: a fresh seed (7004) that no benchmark, tuning, held-out or final campaign
# uses, to check the escape plan as designed on design-barrier-2 (escape-7's settings, the
# barrier's parameters as freeze 1 tuned them) on draws its design did not see. This file:
# the arm-angle plan beside it, the same draws. This file: the arm-angle plan with
# barrier.braking_share 0.1 (0.5 tuned): a row counts on a smaller share of the link's
# acceleration budget, so it brakes the closing earlier (draw 51: the barrier waited until
# 0.12 m of an obstacle at 0.55 m/s near the shoulder, where the link cannot escape faster).
description: "Design draws 3, fast approaches (0.5-1.6 m/s): path-barrier, arm-angle plan, braking share 0.1, tuned (diagrams/tuning-share/)"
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
  path-barrier:  # objective 0.2732
    - "barrier.approach_gain=6.216612880637995"
    - "barrier.horizon=0.6343815478730818"
    - "barrier.influence_distance=0.6835366390780069"
    - "barrier.safety_distance=0.05342195980740755"
    - "barrier.task_gain=3.6382896753671528"
    - "barrier.braking_share=0.1"

# Design draws 6: freeze 3 with the late tier and a longer-sighted arm-angle plan (slow, seed 7002, late share 0.5, early rows 100).
# Every obstacle row has a twin at the physical braking limit (here late_share 0.5, gain 30 1/s,
# d_s 3 cm) at full weight, while the row itself trades against the tip's task; the plan
# scores paths 0.5 s ahead with the elbow's clearance capped at 0.25 m. Design seeds only.
description: "Design draws 6 (slow, seed 7002, late share 0.5, early rows 100): path-barrier, freeze 3 + late tier + plan 0.5 s"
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
    - "barrier.late_share=0.5"
    - "barrier.late_gain=30"
    - "barrier.late_safety_distance=0.03"
    - "barrier.plan_horizon=0.5"
    - "barrier.clear_enough=0.25"
    - "barrier.early_slack_cost=100"

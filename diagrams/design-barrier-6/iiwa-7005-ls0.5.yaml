# Design draws 6 on the iiwa (the held-out iiwa set-up, slow approaches on the iiwa 14
# meshes) on a seed of its own, 7005, that no benchmark, tuning, held-out or final campaign
# uses: the late-tier candidate (late share 0.5, early rows 100, plan 0.5 s) beside NEO.
description: "Design draws 6 (iiwa, slow, seed 7005, late share 0.5, early rows 100): path-barrier, freeze 3 + late tier + plan 0.5 s; NEO"
runs: 40
seed: 7005
methods: [path-barrier, qp-vel]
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
  arm:
    model: package://pybullet_data/kuka_iiwa/model.urdf
    tip_frame: lbr_iiwa_link_7
    tip_offset: [0.0, 0.0, 0.045]
    velocity_limits: [1.4835, 1.4835, 1.7453, 1.3090, 2.2689, 2.3562, 2.3562]
    acceleration_limits: [10, 10, 10, 10, 10, 10, 10]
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
  qp-vel:  # objective 0.2478
    - "qp.damper_gain=0.824230100118927"
    - "qp.influence_distance=0.5230975222462603"
    - "qp.null_gain=1.5996710023115677"
    - "qp.safety_distance=0.08514566027579193"
    - "qp.task_gain=1.439536430356549"
    - "qp.known_world=true"

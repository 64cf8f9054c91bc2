# `srs-drake sweep heldout-human-2cam`: heldout-human's
# draws (the same seed, the same first camera's frames) with a second depth camera on the
# arm's other side, behind the base; the extractor fuses both.
description: "A person's reach, two cameras: path-barrier, NEO, rvg-plus, rvg, none"
runs: 216
seed: 35035
methods: [path-barrier, qp-vel, rvg-plus, rvg, none]
obstacle_kind: human_arm
start_pose_spread: 0.3
task_amplitude: 0.08
task_speed: 0.08
hold: 0.3
after: 0.8
target_range: [0.2, 1.0]
human:
  shoulder_distance: [0.45, 0.68]
  shoulder_height: [1.05, 1.45]
  min_standoff: 0.45
  peak_speed: [0.5, 1.5]
  hold: [0.5, 1.5]
  swivel_deg: [0.0, 60.0]
  table_probability: 0.5
scenario:
  reaction:
    attraction: 0.2
  cameras:
    - width: 320
      height: 240
      noise: true
    - position: [-1.3, 0.0, 1.2]
      target: [0.35, 0.0, 0.6]
      width: 320
      height: 240
      noise: true
method_settings:
  path-barrier:  # freeze 3 (diagrams/freeze-3/frozen.yaml)
    - "barrier.approach_gain=9.348386697927907"
    - "barrier.horizon=0.11407423275046391"
    - "barrier.influence_distance=0.380836827130399"
    - "barrier.safety_distance=0.06467305680931962"
    - "barrier.task_gain=5.058551264312509"
    - "barrier.braking_share=0.1"
    - "barrier.hidden_depth=0.05"
  rvg-plus:  # objective 2.2300
    - "reaction.attraction=0.3372216480780631"
    - "reaction.k_psi=2.8296416399885618"
    - "reaction.k_theta=2.402568717128095"
    - "reaction.rho=0.2122785919698005"
    - "rvg_plus.contact_horizon=0.32809573268363523"
    - "rvg_plus.known_world=true"
  qp-vel:  # objective 0.2478
    - "qp.damper_gain=0.824230100118927"
    - "qp.influence_distance=0.5230975222462603"
    - "qp.null_gain=1.5996710023115677"
    - "qp.safety_distance=0.08514566027579193"
    - "qp.task_gain=1.439536430356549"
    - "qp.known_world=true"

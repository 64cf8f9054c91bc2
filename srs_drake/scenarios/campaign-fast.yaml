# The fast campaign of the README (`srs-drake sweep campaign-fast`): the randomised
# campaign's set-up with obstacles at 0.5-1.6 m/s (1.6 m/s is the approach speed of the
# human body that ISO 13855 uses for safety distances), starting 1.2 m from the target so
# that even the fastest one starts beyond every method's reaction range; its own seed, so
# that its draws are new ones. Everything else as in campaign.yaml: a 5 cm sphere parks
# 1 s on a point of the arm and leaves, the tip moves +-8 cm at 8 cm/s, Kinect noise in
# the 320x240 depth mode, lambda = 0.2.
description: "Fast approaches (0.5-1.6 m/s), every method"
runs: 216
seed: 2027
methods: [rvg, rvg-event, rvg-plus, rvg-plus-event, qp, qp-vel, tip-only, none]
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

# The randomised campaign of the README (`srs-drake sweep campaign`): 216
# draws, each run with every method on the same draw. A draw whose task comes within
# 0.05 rad of a joint limit fails its run (14 do), so 202 complete per method.
# A 5 cm sphere at 0.2-0.5 m/s comes from 0.75 m away (outside the reaction range) in a
# direction uniform on the sphere, parks 1 s on a point of the arm (uniform by arc length
# along S-E-W-T from 20 % of the way out from the shoulder: closer in, the arm angle barely
# moves the upper arm, a stated limit of the method), and leaves; meanwhile the tip moves
# back and forth by +-8 cm at 8 cm/s (the arm is working), from a start pose within
# +-0.3 rad of the task configuration. The Kinect's 320x240 depth mode with its axial noise.
# An approach that would pass within 0.1 m of the fixed base column (base to shoulder) is
# redrawn (sampler 2; this redrew run 78 alone).
description: "RVG vs baselines, random approaches (0.2-0.5 m/s, Kinect noise)"
runs: 216
seed: 2026
# rvg+<fix>: the paper's RVG with one fix of rvg-plus alone (the ablation).
methods: [rvg, rvg-event, tip-only, stop-only, none, qp, qp-vel, rvg-plus, rvg-plus-event,
          rvg+memory, rvg+never-freeze, rvg+early, rvg+near-filter, path-barrier]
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

# Scenarios beyond the paper: `srs-drake run --scenarios beyond`.
# Each is compared with its `baseline` method (default: no avoidance). The fault scenarios
# are the paper's elbow experiment (lambda = 0) with one depth-sensor fault each, so that
# their clearance can be compared with the clean elbow run.
# Task pose q = (0, 0.6, 0, -1.6, 0, 0.9, 0): S (0, 0, 0.36), E (0.237, 0, 0.707),
# A (0.399, 0, 0.589), W (0.561, 0, 0.471), T (0.566, 0, 0.345); the Kinect at (1.85, 0, 1).

crossing:
  description: "A sphere crosses the arm plane over the forearm at 0.3 m/s and leaves; lambda 0.2 brings the arm back (return time)."
  duration: 8.0
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.40, 0.70, 0.66]
      - [0.3, 0.40, 0.70, 0.66]
      - [4.967, 0.40, -0.70, 0.66]
  reaction:
    attraction: 0.2

two-obstacles:
  description: "Two hands: one onto the elbow from the side, one down onto the wrist; the RVG sums the reactions to the 2 nearest clusters (weights K = 1, 1)."
  duration: 6.0
  obstacles:
    - radius: 0.05
      waypoints:
        - [0.0, 0.237, 0.65, 0.707]
        - [0.3, 0.237, 0.65, 0.707]
        - [2.467, 0.237, 0.0, 0.707]
    - radius: 0.05
      waypoints:
        - [0.0, 0.561, 0.0, 1.071]
        - [0.8, 0.561, 0.0, 1.071]
        - [2.8, 0.561, 0.0, 0.471]
  reaction:
    num_points: 2
    weights: [1.0, 1.0]
    attraction: 0.2

hidden:
  description: "The obstacle comes from the side and parks behind the forearm, mostly hidden from the camera by the arm itself."
  duration: 6.0
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.312, 0.74, 0.564]
      - [0.3, 0.312, 0.74, 0.564]
      - [2.633, 0.312, 0.04, 0.564]
  reaction:
    attraction: 0.2

elbow-noise:
  description: "Exp. 3 with the Kinect-v1 axial depth noise (sigma 1.2 mm + 1.9 mm (z - 0.4)^2)."
  duration: 6.0
  obstacle: &elbow
    radius: 0.05
    waypoints:
      - [0.0, 0.237, 0.65, 0.707]
      - [0.3, 0.237, 0.65, 0.707]
      - [2.467, 0.237, 0.0, 0.707]
  camera: { noise: true, seed: 1 }

elbow-dropped-frames:
  description: "Exp. 3 with 30 % of the frames dropped (the last image is held) and 2 % of the pixels missing, plus the noise."
  duration: 6.0
  obstacle: *elbow
  camera: { noise: true, frame_drop: 0.3, pixel_dropout: 0.02, seed: 2 }

elbow-latency-1:
  description: "Exp. 3 with 1 frame (33 ms) of sensor latency."
  duration: 6.0
  obstacle: *elbow
  camera: { latency_frames: 1 }

elbow-latency-2:
  description: "Exp. 3 with 2 frames (67 ms) of sensor latency."
  duration: 6.0
  obstacle: *elbow
  camera: { latency_frames: 2 }

elbow-latency-3:
  description: "Exp. 3 with 3 frames (100 ms) of sensor latency."
  duration: 6.0
  obstacle: *elbow
  camera: { latency_frames: 3 }

elbow-latency-4:
  description: "Exp. 3 with 4 frames (133 ms) of sensor latency."
  duration: 6.0
  obstacle: *elbow
  camera: { latency_frames: 4 }

elbow-event:
  description: "Exp. 3 with the event-triggered RVG, compared with the periodic one."
  duration: 6.0
  obstacle: *elbow
  method: rvg-event
  baseline: rvg

elbow-stop-only:
  description: "Exp. 3 compared with the stop-only velocity scaling baseline (which cannot move the still arm away)."
  duration: 6.0
  obstacle: *elbow
  baseline: stop-only

human-reach:
  description: "A person beside the arm reaches for its elbow (fingertip peak 1.1 m/s, minimum jerk), holds 1.5 s and pulls back; a table stands at the arm's other side (the known world: rendered, not an obstacle, a collision if hit). The shared front end and srs-drake's path barrier; baseline: no avoidance."
  duration: 7.0
  method: path-barrier
  obstacle:
    shape: human_arm
    human_arm:
      shoulder: [0.25, 0.58, 1.12]
      target: [0.237, 0.0, 0.707]
      start: 0.5
      duration: 0.9
      hold: 1.5
      swivel_deg: 20.0
  boxes:
    - size: [0.6, 0.5, 0.04]
      position: [0.45, -0.8, 0.43]

hidden-two-cameras:
  description: "The hidden scenario with a second depth camera on the opposite side of the arm (both 30 Hz, synchronised): what the first camera cannot see behind the forearm, the second does."
  duration: 6.0
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.312, 0.74, 0.564]
      - [0.3, 0.312, 0.74, 0.564]
      - [2.633, 0.312, 0.04, 0.564]
  reaction:
    attraction: 0.2
  cameras:
    - {}
    - position: [-1.3, 0.0, 1.2]
      target: [0.35, 0.0, 0.6]

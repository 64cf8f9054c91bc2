# The paper's four experiments (paper.yaml) on a real KUKA LBR iiwa 14 R820 description
# with meshes: the URDF that the pybullet package ships (pip install pybullet; it has STL
# collision meshes, a massless base and no transmissions). Its kinematics are the shipped
# srs_arm.sdf's (d_bs 0.36, d_se 0.42, d_ew 0.40 m), so the obstacle paths are the same;
# the link surfaces are the real robot's. The tip is the flange, 45 mm beyond link 7's
# frame. The file's velocity limits (10 rad/s) are replaced by the data sheet's.

tip:
  description: "Exp. 1 on the iiwa 14 meshes: the obstacle approaches the tip; the tip moves away (RV_T)."
  duration: 6.0
  arm: &iiwa
    model: package://pybullet_data/kuka_iiwa/model.urdf
    tip_frame: lbr_iiwa_link_7
    tip_offset: [0.0, 0.0, 0.045]
    velocity_limits: [1.4835, 1.4835, 1.7453, 1.3090, 2.2689, 2.3562, 2.3562]
    acceleration_limits: [10, 10, 10, 10, 10, 10, 10]  # rad/s^2: the benchmark's budget
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.566, 0.65, 0.345]
      - [0.3, 0.566, 0.65, 0.345]
      - [2.467, 0.566, 0.0, 0.345]

wrist:
  description: "Exp. 2 on the iiwa 14 meshes: the obstacle comes down onto the wrist in the arm plane."
  duration: 6.0
  arm: *iiwa
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.561, 0.0, 1.071]
      - [0.3, 0.561, 0.0, 1.071]
      - [2.3, 0.561, 0.0, 0.471]

elbow:
  description: "Exp. 3 on the iiwa 14 meshes: the obstacle comes across the arm plane onto the elbow."
  duration: 6.0
  arm: *iiwa
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.237, 0.65, 0.707]
      - [0.3, 0.237, 0.65, 0.707]
      - [2.467, 0.237, 0.0, 0.707]

minor-risk:
  description: "Exp. 4 on the iiwa 14 meshes: the obstacle passes 13 cm beside the elbow; Gamma = {arm}."
  duration: 4.0
  arm: *iiwa
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.237, 0.13, 1.15]
      - [0.3, 0.237, 0.13, 1.15]
      - [2.967, 0.237, 0.13, 0.35]
  reaction:
    modes: [arm]

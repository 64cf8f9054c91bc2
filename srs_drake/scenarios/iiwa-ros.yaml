# The paper's four experiments (paper.yaml) on the ROS-Industrial KUKA LBR iiwa 14 R820
# support package, unchanged, as the rtb-data package ships it (pip install rtb-data; it
# is in the test extra). Here as its URDF (urdf/lbr_iiwa_14_r820.urdf).
# The package has STL collision and COLLADA visual meshes, no inertial elements, effort
# limits 0, frame links (base, tool0) and 0.44 mm between the first two shoulder axes;
# the velocity limits are the file's (the data sheet's). Its kinematics are the shipped srs_arm.sdf's,
# so the obstacle paths are the same; the tip is tool0, the flange, 126 mm beyond the
# wrist point.

tip:
  description: "Exp. 1 on the ROS-Industrial iiwa 14 (URDF): the obstacle approaches the tip; the tip moves away (RV_T)."
  duration: 6.0
  arm: &iiwa
    model: package://rtbdata/xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf
    packages:
      kuka_lbr_iiwa_support: package://rtbdata/xacro/kuka_description/kuka_lbr_iiwa
    tip_frame: tool0
    acceleration_limits: [10, 10, 10, 10, 10, 10, 10]  # rad/s^2: the benchmark's budget
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.566, 0.65, 0.345]
      - [0.3, 0.566, 0.65, 0.345]
      - [2.467, 0.566, 0.0, 0.345]

wrist:
  description: "Exp. 2 on the ROS-Industrial iiwa 14 (URDF): the obstacle comes down onto the wrist in the arm plane."
  duration: 6.0
  arm: *iiwa
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.561, 0.0, 1.071]
      - [0.3, 0.561, 0.0, 1.071]
      - [2.3, 0.561, 0.0, 0.471]

elbow:
  description: "Exp. 3 on the ROS-Industrial iiwa 14 (URDF): the obstacle comes across the arm plane onto the elbow."
  duration: 6.0
  arm: *iiwa
  obstacle:
    radius: 0.05
    waypoints:
      - [0.0, 0.237, 0.65, 0.707]
      - [0.3, 0.237, 0.65, 0.707]
      - [2.467, 0.237, 0.0, 0.707]

minor-risk:
  description: "Exp. 4 on the ROS-Industrial iiwa 14 (URDF): the obstacle passes 13 cm beside the elbow; Gamma = {arm}."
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

"""The names of a run's metrics, without Drake: METRIC_KEYS, the keys of metrics.json
(scripts rely on them, so they are fixed; new ones are added at the end), and
ARM_METRIC_KEYS, those of the arm's own motion (metrics.arm_metrics), which the
campaign's results table holds too. A leaf module, so that the campaign's table (read
by the command line before any simulation) names them without importing the simulation.
"""

ARM_METRIC_KEYS = (
    "max_tip_position_deviation_m",
    "max_tip_orientation_deviation_rad",
    "max_arm_angle_excursion_rad",
    "max_joint_speed_ratio",
    "max_commanded_acceleration_ratio",
    "max_measured_acceleration_ratio",
    "joint_limit_violations",
    "ik_failures",
)

METRIC_KEYS = (
    "scenario",
    "method",
    "baseline",
    "duration_s",
    "min_clearance_m",
    "min_clearance_baseline_m",
    "collided",
    "collided_with",
    "collided_baseline",
    "min_floor_clearance_m",
    "min_self_distance_m",
    *ARM_METRIC_KEYS,
    "reaction_latency_s",
    "return_time_s",
    "camera_frames",
    "rvg_updates",
    "realtime_factor",
    "min_box_clearance_m",
)

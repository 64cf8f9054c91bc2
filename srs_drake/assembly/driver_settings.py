"""The robot's side of a real arm: how the controller talks to its driver (the scenario's
`driver` section and `lcm_url`). Drake's iiwa driver (and SimIiwaDriver, which plays it
in `srs-drake robot-sim`) publishes IIWA_STATUS every status_period and takes
IIWA_COMMAND: joint positions, and in position_and_torque mode a feed-forward torque
added to its own gravity compensation and joint control.

Assembly, not math: only the scenario's loader and the real-arm processes read these
settings, and nothing in them is computed. A leaf module (it imports only core.checks)
so that the loader can import it without the real-arm package, which imports the
loader."""

from dataclasses import dataclass

from srs_drake.core.checks import Parameters

CONTROL_MODES = ("position", "position_and_torque")
# LCM's default multicast group, on the loopback only (ttl=0).
DEFAULT_LCM_URL = "udpm://239.241.129.92:20185?ttl=0"
# The depth images' bus: the same group on the next port. UDP multicast hands every
# datagram of a bus to every process on it, so on one bus the two 1 kHz loops would
# also receive, reassemble and drop every frame (about 190 KB each, 30 a second); on a
# bus of their own only the camera and perception see them.
DEFAULT_CAMERA_LCM_URL = "udpm://239.241.129.92:20186?ttl=0"


@dataclass
class DriverConfig(Parameters):
    """The arm's driver and the controller's safety margins."""

    control_mode: str = "position"  # one of CONTROL_MODES
    status_period: float = 0.005  # IIWA_STATUS period (s); commands go out at the same rate
    # The controller refuses to start when a joint is farther than this from arm.q_task
    # (rad), unless told to move there slowly first.
    start_tolerance: float = 0.05
    # How long the controller waits for the first IIWA_STATUS, and robot-sim for the first
    # IIWA_COMMAND (s).
    wait: float = 60.0
    # The controller gives up (exit 3, nothing sent) when no IIWA_STATUS came within this
    # many seconds of its start (its own start-up included), and a perception process
    # when no pose command came from its command process within it (s).
    connect_timeout: float = 10.0
    status_channel: str = "IIWA_STATUS"
    command_channel: str = "IIWA_COMMAND"

    def validate(self) -> None:
        """ParameterError naming the field out of range."""
        self.require(
            self.control_mode in CONTROL_MODES,
            "control_mode",
            f"must be one of {', '.join(CONTROL_MODES)}, got {self.control_mode!r}",
        )
        for name in ("status_period", "start_tolerance", "wait", "connect_timeout"):
            value = getattr(self, name)
            self.require(value > 0.0, name, f"must be > 0, got {value}")
        for name in ("status_channel", "command_channel"):
            self.require(bool(getattr(self, name)), name, "must not be empty")

"""Public import path of the kinematics math; it lives in srs_drake.core.kinematics."""

from srs_drake.core.kinematics import *  # noqa: F403
from srs_drake.core.kinematics import __all__  # noqa: F401

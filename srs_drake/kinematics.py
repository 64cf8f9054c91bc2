"""Public import path of the S-R-S kinematics (srs_drake.core.kinematics) and of the two
builder functions that read an arm from a Drake model (the plant adapters of
srs_drake.plant.arm_reader):

- srs_arm_from_plant(plant, model_instance, tip_frame=None, tolerance=1e-6)
- srs_arm_from_model_file(path, tip_frame="tip", tolerance=1e-3, tip_offset=(0, 0, 0),
  packages=None)

SrsArm here is the core class itself.
"""

from srs_drake.core.kinematics import *  # noqa: F403
from srs_drake.core.kinematics import __all__ as _core_all
from srs_drake.plant.arm_reader import load_srs_arm as srs_arm_from_model_file
from srs_drake.plant.arm_reader import read_srs_arm as srs_arm_from_plant

__all__ = [*_core_all, "srs_arm_from_model_file", "srs_arm_from_plant"]

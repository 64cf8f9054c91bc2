"""Public import path of the S-R-S kinematics (srs_drake.core.kinematics) and of the two
builder functions that read an arm from a Drake model (the plant adapters of
srs_drake.plant.arm_reader):

- srs_arm_from_plant(plant, model_instance, tip_frame=None, tolerance=1e-6)
- srs_arm_from_model_file(path, tip_frame="tip", tolerance=1e-3, tip_offset=(0, 0, 0),
  packages=None)

SrsArm here is the core class itself.
"""

from srs_drake.core.kinematics import *  # noqa: F403
from srs_drake.core.kinematics import SrsArm
from srs_drake.core.kinematics import __all__ as _core_all
from srs_drake.plant.arm_reader import load_srs_arm, read_srs_arm

__all__ = [*_core_all, "srs_arm_from_model_file", "srs_arm_from_plant"]


def srs_arm_from_plant(plant, model_instance, tip_frame=None, tolerance: float = 1e-6) -> SrsArm:
    """Reads an S-R-S arm from a finalized MultibodyPlant: the chain from the instance's
    base to its frame "tip" unless tip_frame is given; a non-S-R-S arm raises ValueError
    naming the joint that breaks the pattern."""
    return read_srs_arm(plant, model_instance, tip_frame, tolerance)


def srs_arm_from_model_file(
    path,
    tip_frame: str = "tip",
    tolerance: float = 1e-3,
    tip_offset=(0.0, 0.0, 0.0),
    packages=None,
) -> SrsArm:
    """Same as srs_arm_from_plant, from a model file (a shipped model's name, a path or an
    ArmDescription; base welded at the world origin unless the file welds it): the tip is
    frame `tip_frame` moved by `tip_offset` (m, in that frame), package:// URIs resolve
    through `packages` (name -> folder) and any package.xml above the file, meshes are
    converted (plant.arm_description), and axis offsets up to `tolerance` (m) are accepted
    as S-R-S. A model problem raises ModelError (a ValueError), one line."""
    return load_srs_arm(path, tip_frame, tolerance, tip_offset, packages)

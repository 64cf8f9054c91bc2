"""Public import path of the S-R-S kinematics; it lives in srs_drake.core.kinematics.

SrsArm here is the core class with the two constructors that read a Drake model (plant
adapters, srs_drake.plant.arm_reader): SrsArm.from_plant and SrsArm.from_model_file.
"""

from srs_drake.core import kinematics as _core
from srs_drake.core.kinematics import *  # noqa: F403
from srs_drake.core.kinematics import __all__  # noqa: F401
from srs_drake.plant.arm_reader import load_srs_arm, read_srs_arm


class SrsArm(_core.SrsArm):
    __doc__ = _core.SrsArm.__doc__

    @classmethod
    def from_plant(cls, plant, model_instance, tip_frame=None, tolerance: float = 1e-6):
        """Reads an S-R-S arm from a finalized MultibodyPlant (plant.arm_reader.read_srs_arm:
        the chain from the instance's base to its frame "tip" unless tip_frame is given;
        a non-S-R-S arm raises ValueError naming the joint that breaks the pattern)."""
        return read_srs_arm(plant, model_instance, tip_frame, tolerance, cls)

    @classmethod
    def from_model_file(
        cls,
        path,
        tip_frame: str = "tip",
        tolerance: float = 1e-3,
        tip_offset=(0.0, 0.0, 0.0),
        packages=None,
    ):
        """Same as from_plant, from a URDF/SDF file (a shipped model's name or a path; base
        welded at the world origin unless the file welds it): the tip is frame `tip_frame`
        moved by `tip_offset` (m, in that frame), package:// URIs resolve through
        `packages` (name -> folder) and any package.xml above the file, STL/DAE meshes are
        converted (plant.arm_description), and axis offsets up to `tolerance` (m) are
        accepted as S-R-S. A model problem raises ModelError (a ValueError), one line."""
        return load_srs_arm(path, tip_frame, tolerance, cls, tip_offset, packages)

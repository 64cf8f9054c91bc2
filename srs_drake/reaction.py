"""Public import path of the RVG math; it lives in srs_drake.core.reaction (the reaction
vectors and eq. (9)) and srs_drake.core.feasibility (the feasible target)."""

from srs_drake.core.feasibility import *  # noqa: F403
from srs_drake.core.feasibility import __all__ as _feasibility_all
from srs_drake.core.reaction import *  # noqa: F403
from srs_drake.core.reaction import __all__ as _reaction_all

__all__ = [*_reaction_all, *_feasibility_all]

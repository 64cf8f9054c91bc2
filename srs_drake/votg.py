"""Public import path of the vOTG math; it lives in srs_drake.core.votg and
srs_drake.core.votg_groups."""

from srs_drake.core.votg import *  # noqa: F403
from srs_drake.core.votg import __all__ as _tick_all
from srs_drake.core.votg_groups import *  # noqa: F403
from srs_drake.core.votg_groups import __all__ as _group_all

__all__ = [*_tick_all, *_group_all]

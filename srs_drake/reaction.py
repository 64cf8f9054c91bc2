"""Public import path of the reaction math; it lives in srs_drake.core.reaction."""

from srs_drake.core.reaction import *  # noqa: F403
from srs_drake.core.reaction import __all__  # noqa: F401

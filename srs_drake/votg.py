"""Public import path of the votg math; it lives in srs_drake.core.votg."""

from srs_drake.core.votg import *  # noqa: F403
from srs_drake.core.votg import __all__  # noqa: F401

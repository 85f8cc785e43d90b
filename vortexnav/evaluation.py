"""The old name of :mod:`vortexnav.evaluate.recordings` (``vortexnav evaluate`` on recordings),
kept so that ``from vortexnav.evaluation import evaluate`` goes on working."""

from vortexnav.evaluate.recordings import *  # noqa: F403
from vortexnav.evaluate.recordings import __all__  # noqa: F401

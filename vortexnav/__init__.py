"""vortexnav: visual teach-and-repeat navigation with vortex-field obstacle avoidance.

A reproduction of A. Cherubini and F. Chaumette, "A redundancy-based approach for obstacle
avoidance in mobile robot navigation" (IROS 2010). The pure core (``vortexnav.core``) holds the
controller, the Jacobians, the activation function, the occupancy grid and the vortex field; it
imports numpy only.
"""

from vortexnav.errors import (
    ConfigError,
    DatabaseError,
    OutputExistsError,
    ParameterError,
    RecordingError,
    VortexnavError,
)
from vortexnav.params import Params

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DatabaseError",
    "OutputExistsError",
    "ParameterError",
    "Params",
    "RecordingError",
    "VortexnavError",
    "__version__",
]

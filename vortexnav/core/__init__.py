"""The pure mathematical core: numpy only, no simulator, no file formats, no CLI.

Conventions (robot frame F_R of the paper, Fig. 1): x' points to the robot's right, z' forward;
angles (theta, omega, phi, alpha) are counter-clockwise positive seen from above (world z up);
the normalized image abscissa X = x/z grows to the right of the image.
"""

from vortexnav.core.activation import activation
from vortexnav.core.camera import Intrinsics
from vortexnav.core.grid import GridMemory, GridSpec, occupancy
from vortexnav.core.redundancy import projected_gradient_law, pseudo_inverse
from vortexnav.core.switching import KeySwitch
from vortexnav.core.visual import (
    Command,
    closed_form_law,
    generic_law,
    primary_jacobian,
    primary_jacobian_pinv,
    primary_projector,
    visual_row,
)
from vortexnav.core.vortex import heading_alpha, vortex_field

__all__ = [
    "Command",
    "GridMemory",
    "GridSpec",
    "Intrinsics",
    "KeySwitch",
    "activation",
    "closed_form_law",
    "generic_law",
    "heading_alpha",
    "occupancy",
    "primary_jacobian",
    "primary_jacobian_pinv",
    "primary_projector",
    "projected_gradient_law",
    "pseudo_inverse",
    "visual_row",
    "vortex_field",
]

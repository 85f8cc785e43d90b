"""The names a run chooses among, with their one-line summaries: the command line's choices.

Plain data, no numpy, so that the options of ``vortexnav replay`` and their ``--help`` load
nothing else. The behaviour behind each name lives in its module, which takes the names (and
the summaries) from here: the vision modes in :mod:`vortexnav.nav.platform`, the log levels
in :mod:`vortexnav.nav.logger`, the renderers of :mod:`vortexnav.world.specs`, the rules of
:data:`vortexnav.nav.switching.SWITCH_RULES` and the tasks of
:data:`vortexnav.nav.primary.PRIMARY_TASKS`, the avoidance methods of
:data:`vortexnav.nav.avoidance.AVOIDANCE` (``tests/test_startup.py`` checks that
the registries list these names in this order, and that each summary quotes its module's
constants).
"""

from __future__ import annotations

__all__ = [
    "AVOIDANCE_NAMES",
    "LOG_LEVELS",
    "PRIMARY_TASK_SUMMARIES",
    "RENDERERS",
    "SWITCH_RULE_SUMMARIES",
    "VISION_MODES",
]

RENDERERS = ("tiny", "numpy")
"""What can draw a camera's frames (:data:`vortexnav.world.specs.RENDERERS`, a world's
``[camera] renderer``): pybullet's tiny renderer, or :mod:`vortexnav.sim.raster`."""

VISION_MODES = ("rendered", "analytic")
"""How a :class:`~vortexnav.nav.platform.SimPlatform` sees features (DESIGN.md "Vision
modes"); rendered is the default and the paper's pipeline."""

LOG_LEVELS = ("full", "light")
"""What a run records. ``full`` (the default): every topic of DESIGN.md. ``light`` (for sweeps
and Monte-Carlo studies): ``/control`` with every field, ``/robot/pose`` at every step,
``/obstacles`` once a second and the metadata record, which is all that ``vortexnav evaluate``
and the sweep reports read; no camera image, calibration, features, scan, TF, grid, vortex or
key image (so such a recording cannot be replayed open loop, built into a database, or drawn as
Fig. 4's stages)."""

SWITCH_RULE_SUMMARIES = {
    "raw": "the paper: e < tau and the mean e rises",
    "matched-set": "e rises on the features matched at both steps",
    "fallback": "the paper's, plus a skip once the next key looks closer 5 steps",
    "median": "the paper's test on the median of the last 3 steps' e (noisy image matches)",
    "relocalise": "the paper's, plus a jump to the best of key images i-1..i+3 when e > tau for "
    "1 s or n_matched halves",
    "robust": "e from the median change on the features matched at both steps, a rise of "
    "1.2 px, or the image no longer expands (the last key: only so)",
}
"""Every key-image switching rule by name, "raw" (the paper's) first, and what it does
(:mod:`vortexnav.nav.switching`; the numbers are its FALLBACK_STEPS, MedianRule.MEDIAN_STEPS,
RELOC_WINDOW, RELOC_STUCK_S and ROBUST_RISE_PX)."""

PRIMARY_TASK_SUMMARIES = {
    "paper": "the paper: s1 = [X, integral of v], law (13)",
    "lateral": "s1 = [X - k sigma, integral of v], sigma the offset from the key's line over z, "
    "by resection against the neighbouring key images (k = 2)",
}
"""Every primary task by name, "paper" first, and what it is (:mod:`vortexnav.nav.primary`;
k is its LATERAL_GAIN)."""

AVOIDANCE_NAMES = ("vortex", "tentacles", "tentacles-predict", "tentacles-predict-static", "none")
"""Every avoidance method by name, "vortex" (the paper's) first
(:mod:`vortexnav.nav.avoidance`, docs/avoidance.md)."""

"""The navigator as parts (DESIGN.md, "Next phase").

::

    Platform.observe(t_ns) -> Observation                        SimPlatform | RecordingPlatform
    Navigator.step(obs)    -> NavOutput
        FrontEnd.match(obs, key)       -> Matches -> X, X^, e     IdentityFrontEnd | ...
        SwitchRule.update(step)        -> Decision                RawRule | MatchedSetRule | ...
        Avoidance.update(scan points)  -> alpha, H, mu, f         Vortex | Tentacle | NoAvoidance
        law (13)                       -> (v, omega, phi_dot)
    Platform.act(command, dt) -> Applied
    RunLogger.sensors(obs) / .step(step, obs, out, applied)   -> sinks (the MCAP recorder, ...)

The paper's method is the default of every part. Nothing here imports pybullet at import time.
The names below are imported on first use, so ``import vortexnav.nav.switching`` (the CLI's rule
names) loads neither pybullet nor the MCAP layer.
"""

import importlib

_WHERE = {
    "avoidance": (
        "AVOIDANCE",
        "Avoidance",
        "NoAvoidance",
        "PredictingTentacleAvoidance",
        "TentacleAvoidance",
        "VortexAvoidance",
        "make_avoidance",
    ),
    "frontend": ("FrontEnd", "IdentityFrontEnd"),
    "logger": ("RunLogger", "Sink", "control_record"),
    "navigator": ("Navigator",),
    "platform": ("Platform", "SimPlatform", "StageClock"),
    "switching": (
        "SWITCH_RULES",
        "Decision",
        "FallbackRule",
        "MatchedSetRule",
        "RawRule",
        "SwitchRule",
        "SwitchStep",
        "make_switch_rule",
    ),
    "types": (
        "Applied",
        "AvoidanceOutput",
        "Contact",
        "Features",
        "Intrinsics",
        "Matches",
        "NavOutput",
        "Observation",
        "Pose2D",
        "ScanData",
    ),
}
_MODULE_OF = {name: module for module, names in _WHERE.items() for name in names}

__all__ = [
    "AVOIDANCE",
    "SWITCH_RULES",
    "Applied",
    "Avoidance",
    "AvoidanceOutput",
    "Contact",
    "Decision",
    "FallbackRule",
    "Features",
    "FrontEnd",
    "IdentityFrontEnd",
    "Intrinsics",
    "MatchedSetRule",
    "Matches",
    "NavOutput",
    "Navigator",
    "NoAvoidance",
    "Observation",
    "Platform",
    "Pose2D",
    "PredictingTentacleAvoidance",
    "RawRule",
    "RunLogger",
    "ScanData",
    "SimPlatform",
    "Sink",
    "StageClock",
    "SwitchRule",
    "SwitchStep",
    "TentacleAvoidance",
    "VortexAvoidance",
    "control_record",
    "make_avoidance",
    "make_switch_rule",
]


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'vortexnav.nav' has no attribute {name!r}")
    return getattr(importlib.import_module(f"vortexnav.nav.{module}"), name)

"""The simulated robot and its sensors.

``vortexnav.sim.simulator`` is the pybullet side, imported lazily. The sensor and robot specs
belong to the world (:mod:`vortexnav.world.specs`); they are re-exported here.
"""

from vortexnav.world.specs import CameraSpec, RobotSpec, ScannerSpec

__all__ = [
    "CameraFrame",
    "CameraSpec",
    "Contact",
    "FeatureObs",
    "RobotSpec",
    "RobotState",
    "Scan",
    "ScannerSpec",
    "SceneView",
    "Simulator",
    "StepApplied",
]

_LAZY = {
    "Contact",
    "FeatureObs",
    "CameraFrame",
    "RobotState",
    "Scan",
    "SceneView",
    "Simulator",
    "StepApplied",
}


def __getattr__(name: str):
    if name in _LAZY:
        from vortexnav.sim import simulator

        return getattr(simulator, name)
    raise AttributeError(f"module 'vortexnav.sim' has no attribute {name!r}")

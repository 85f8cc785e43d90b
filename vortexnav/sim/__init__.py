"""The simulated robot and its sensors.

``vortexnav.sim.camera`` holds the pure sensor/robot specs; ``vortexnav.sim.simulator`` the
pybullet side (imported lazily, so the specs can be used without pybullet).
"""

from vortexnav.sim.camera import CameraSpec, RobotSpec, ScannerSpec

__all__ = [
    "CameraSpec",
    "Contact",
    "FeatureObs",
    "Frame",
    "RobotSpec",
    "RobotState",
    "Scan",
    "ScannerSpec",
    "Simulator",
    "StepApplied",
]

_LAZY = {"Contact", "FeatureObs", "Frame", "RobotState", "Scan", "Simulator", "StepApplied"}


def __getattr__(name: str):
    if name in _LAZY:
        from vortexnav.sim import simulator

        return getattr(simulator, name)
    raise AttributeError(f"module 'vortexnav.sim' has no attribute {name!r}")

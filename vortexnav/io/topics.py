"""The topic names of vortexnav recordings (DESIGN.md, "MCAP recordings"), in one place.

Producers (teach, replay, the run logger) and consumers (the database builder, the recording
platform, evaluation) both take the names from here.
"""

IMAGE = "/camera/image"
CALIBRATION = "/camera/calibration"
FEATURES = "/camera/features"
"""JSON: the ideal features of each frame, ``ids`` (n,), ``uv_px`` and ``XY`` (2n,) flattened."""
SCAN = "/scan"
TF = "/tf"
POSE = "/robot/pose"
CONTROL = "/control"
GRID = "/grid"
VORTEX = "/vortex"
OBSTACLES = "/obstacles"
KEY_IMAGE = "/key_image"

SENSOR_TOPICS = (IMAGE, CALIBRATION, FEATURES, SCAN, TF, POSE)
"""What every teach and replay recording carries for each frame."""

"""The topic names of vortexnav recordings (DESIGN.md, "MCAP recordings"), in one place, and
the roles by which a recording of another program is read (:data:`ROLES`).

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
GROUND_TRUTH_POSE = "/ground_truth/pose"
"""foxglove.PoseInFrame: a simulated teach drive's true pose, written only when the recorded
odometry (``/robot/pose``, ``/tf`` world -> base_link) drifts; read by evaluation only (Δ
against where the key images were really taken), never by build-db or a navigator."""

SENSOR_TOPICS = (IMAGE, CALIBRATION, FEATURES, SCAN, TF, POSE)
"""What every teach and replay recording carries for each frame."""

# the frames of ``/tf`` (DESIGN.md): world -> base_link -> camera_pan -> camera and
# base_link -> scanner
WORLD_FRAME = "world"
ROBOT_FRAME = "base_link"
PAN_FRAME = "camera_pan"
CAMERA_FRAME = "camera"
SCANNER_FRAME = "scanner"
Q_PAN_TO_OPTICAL = (-0.5, 0.5, -0.5, 0.5)
"""xyzw of the camera's optical frame (z forward, x right, y down) in the camera_pan frame (x
forward, y left, z up)."""

ROLES: dict[str, tuple[str, ...]] = {
    "image": (
        "sensor_msgs/msg/Image",
        "sensor_msgs/msg/CompressedImage",
        "foxglove.CompressedImage",
        "foxglove.RawImage",
    ),
    "info": ("sensor_msgs/msg/CameraInfo", "foxglove.CameraCalibration"),
    "scan": ("sensor_msgs/msg/LaserScan", "foxglove.LaserScan"),
    "pose": ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped", "foxglove.PoseInFrame"),
    "joint": ("sensor_msgs/msg/JointState",),
}
"""The topics a recording of another program is read by (:mod:`vortexnav.io.source`): each
role and the message types that fill it (the command line's ``--ROLE-topic`` options)."""

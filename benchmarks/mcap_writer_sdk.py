"""Should the MCAP writer move onto foxglove-sdk? Writing cost of the two ways, measured.

Writes the same per-step messages as a replay (a 320x240 JPEG frame, the calibration, a 181-ray
scan, three transforms, the pose and a 30-field ``/control`` JSON message) for ``--steps``
steps, (a) with vortexnav's Recorder (protobuf messages built in ``io/messages.py``, the
``mcap`` writer) and (b) with foxglove-sdk's typed messages (``foxglove.messages``) and its
MCAP writer. Prints the time per step and the file size of each.

    python benchmarks/mcap_writer_sdk.py [--steps 900]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np


def _inputs(steps: int):
    import cv2

    rng = np.random.default_rng(0)
    rgb = (rng.random((240, 320, 3)) * 255).astype(np.uint8)
    rgb = cv2.GaussianBlur(rgb, (9, 9), 3)  # about a rendered frame's JPEG size
    jpeg = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
    ranges = np.where(rng.random(181) < 0.2, rng.uniform(0.5, 3.0, 181), np.inf)
    control = {f"f{i:02d}": float(rng.normal()) for i in range(30)}
    return jpeg, ranges, control


def write_recorder(path: Path, steps: int) -> float:
    from vortexnav.io.writer import Recorder

    jpeg, ranges, control = _inputs(steps)
    t0 = time.perf_counter()
    with Recorder(path, force=True) as rec:
        for k in range(steps):
            t = k * 33_333_333
            rec.image(t, jpeg)
            rec.calibration(t, width=320, height=240, fx=134.3, fy=134.3, cx=159.5, cy=119.5)
            rec.scan(t, ranges, -math.pi / 2, math.pi / 2)
            yaw = 0.01 * k
            q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
            rec.transforms(
                t,
                [
                    ("world", "base_link", (0.1 * k, 0.0, 0.0), q),
                    ("base_link", "camera_pan", (0.7, 0.0, 0.8), (0.0, 0.0, 0.0, 1.0)),
                    ("base_link", "scanner", (0.5, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)),
                ],
            )
            rec.pose(t, 0.1 * k, 0.0, 0.01 * k)
            rec.json("/control", t, {**control, "step": k})
    return time.perf_counter() - t0


def write_sdk(path: Path, steps: int) -> float:
    import foxglove
    import foxglove.messages as fm
    from foxglove.channels import (
        CameraCalibrationChannel,
        CompressedImageChannel,
        FrameTransformsChannel,
        LaserScanChannel,
        PoseInFrameChannel,
    )

    jpeg, ranges, control = _inputs(steps)
    ctx = foxglove.Context()
    t0 = time.perf_counter()
    with foxglove.open_mcap(str(path), allow_overwrite=True, context=ctx):
        img = CompressedImageChannel("/camera/image", context=ctx)
        cal = CameraCalibrationChannel("/camera/calibration", context=ctx)
        scan = LaserScanChannel("/scan", context=ctx)
        tf = FrameTransformsChannel("/tf", context=ctx)
        pose = PoseInFrameChannel("/robot/pose", context=ctx)
        ctl = foxglove.Channel("/control", message_encoding="json", context=ctx)
        r = ranges.tolist()
        for k in range(steps):
            t = k * 33_333_333
            ts = fm.Timestamp(t // 1_000_000_000, t % 1_000_000_000)
            img.log(
                fm.CompressedImage(timestamp=ts, frame_id="camera", data=jpeg, format="jpeg"),
                log_time=t,
            )
            cal.log(
                fm.CameraCalibration(
                    timestamp=ts,
                    frame_id="camera",
                    width=320,
                    height=240,
                    distortion_model="plumb_bob",
                    D=[0.0] * 5,
                    K=[134.3, 0, 159.5, 0, 134.3, 119.5, 0, 0, 1],
                    R=[1.0, 0, 0, 0, 1, 0, 0, 0, 1],
                    P=[134.3, 0, 159.5, 0, 0, 134.3, 119.5, 0, 0, 0, 1, 0],
                ),
                log_time=t,
            )
            scan.log(
                fm.LaserScan(
                    timestamp=ts,
                    frame_id="scanner",
                    pose=fm.Pose(position=fm.Vector3(), orientation=fm.Quaternion(w=1.0)),
                    start_angle=-math.pi / 2,
                    end_angle=math.pi / 2,
                    ranges=r,
                ),
                log_time=t,
            )
            tfs = []
            for parent, child, xyz, yaw in (
                ("world", "base_link", (0.1 * k, 0.0, 0.0), 0.01 * k),
                ("base_link", "camera_pan", (0.7, 0.0, 0.8), 0.0),
                ("base_link", "scanner", (0.5, 0.0, 0.3), 0.0),
            ):
                tfs.append(
                    fm.FrameTransform(
                        timestamp=ts,
                        parent_frame_id=parent,
                        child_frame_id=child,
                        translation=fm.Vector3(x=xyz[0], y=xyz[1], z=xyz[2]),
                        rotation=fm.Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
                    )
                )
            tf.log(fm.FrameTransforms(transforms=tfs), log_time=t)
            pose.log(
                fm.PoseInFrame(
                    timestamp=ts,
                    frame_id="world",
                    pose=fm.Pose(
                        position=fm.Vector3(x=0.1 * k),
                        orientation=fm.Quaternion(z=math.sin(0.005 * k), w=math.cos(0.005 * k)),
                    ),
                ),
                log_time=t,
            )
            ctl.log({**control, "step": k}, log_time=t)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=900)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="vortexnav-mcap-"))
    for name, fn in (
        ("Recorder (mcap + protobuf)", write_recorder),
        ("foxglove-sdk typed + MCAP", write_sdk),
    ):
        path = work / f"{name.split()[0]}.mcap"
        best = min(fn(path, args.steps) for _ in range(args.repeats))
        print(
            f"{name:28s} {1000 * best / args.steps:6.3f} ms/step "
            f"({100 * best / args.steps / (1 / 30):.2f} % of a 30 Hz step), "
            f"{path.stat().st_size / 1e6:.2f} MB for {args.steps} steps"
        )


if __name__ == "__main__":
    main()

"""Camera frames as JPEG or PNG bytes: the one encoder of every recorded image, and its decoder.

OpenCV and numpy only (no MCAP, no protobuf, no pandas): a replay's simulator side encodes its
held frames here, and :func:`vortexnav.io.messages.compressed_image` wraps the same bytes in a
``foxglove.CompressedImage``; an image front-end decodes its database's key images here, so
that an image replay does not load the recording reader.
"""

from __future__ import annotations

import cv2
import numpy as np

from vortexnav.errors import RecordingError

__all__ = ["decode_jpeg", "encode_image"]


def encode_image(rgb: np.ndarray, *, format: str = "jpeg", jpeg_quality: int = 90) -> bytes:
    """The ``format`` ("jpeg" or "png") bytes of an (H, W, 3) uint8 RGB array.

    >>> encode_image(np.zeros((2, 2, 3), np.uint8))[:2]
    b'\\xff\\xd8'
    """
    img = np.asarray(rgb)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(
            f"image must be an (H, W, 3) uint8 RGB array, got shape {img.shape} {img.dtype}"
        )
    if img.shape[0] == 0 or img.shape[1] == 0:
        raise ValueError(f"image is empty, shape {img.shape}")
    bgr = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2BGR)  # = img[:, :, ::-1]
    if format == "jpeg":
        q = int(jpeg_quality)
        if not 1 <= q <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality}")
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, q])
    elif format == "png":
        ok, buf = cv2.imencode(".png", bgr)
    else:
        raise ValueError(f"image format must be 'jpeg' or 'png', got {format!r}")
    if not ok:  # pragma: no cover - cv2 fails only on invalid input, checked above
        raise ValueError(f"could not encode a {img.shape} image as {format}")
    return buf.tobytes()


def decode_jpeg(data: bytes, *, source: str = "image") -> np.ndarray:
    """Decode JPEG (or PNG) bytes to an (H, W, 3) uint8 RGB array; RecordingError if invalid."""
    buf = np.frombuffer(bytes(data), dtype=np.uint8)
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if bgr is None:
        raise RecordingError(f"{source}: {buf.size} bytes are not a decodable image")
    return np.ascontiguousarray(bgr[:, :, ::-1])

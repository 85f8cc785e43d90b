"""The pinhole camera's intrinsics: one class for every part that needs them (a platform's
observations, a recording's calibration, the image front-end, the database)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["Intrinsics"]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: image size [px], focal lengths and principal point [px].

    Normalized coordinates: X = (u - cx) / fx to the right, Y = (v - cy) / fy down.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_dict(cls, d: Mapping) -> Intrinsics:
        """From a mapping with ``width, height, fx, fy, cx, cy`` (a database's ``camera``)."""
        return cls(
            int(d["width"]),
            int(d["height"]),
            float(d["fx"]),
            float(d["fy"]),
            float(d["cx"]),
            float(d["cy"]),
        )

    def normalized(self, uv_px: np.ndarray) -> np.ndarray:
        """(n, 2) pixel coordinates (column, row) [px] -> (n, 2) normalized coordinates."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        return np.column_stack(((uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy))

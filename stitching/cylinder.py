"""Cylindrical projection of one camera (the paper's forward and backward equations).

A pixel p of a camera with intrinsics K is the ray P = K^-1 p = (X, Y, Z); on the camera's own
cylinder it has longitude lambda = atan2(X, Z) and height v = Y / sqrt(X^2 + Z^2). Cylinder image
coordinates are (f * lambda + cx, f * v + cy) with the camera's own fx as f, so the cylinder image
has the source's size and the principal point stays put. All functions are pure and vectorised;
coordinates follow OpenCV's convention (integer values are pixel centres).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _focal_and_centre(K: np.ndarray) -> tuple[float, float, float]:
    return float(K[0, 0]), float(K[0, 2]), float(K[1, 2])


def source_to_cylinder(x: np.ndarray, y: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward projection: source pixels (any shape) -> cylinder image pixels (same shape)."""
    rays = np.linalg.solve(K, np.stack([x, y, np.ones_like(x)], axis=0).reshape(3, -1)).reshape(
        (3,) + x.shape
    )
    f, cx, cy = _focal_and_centre(K)
    longitude = np.arctan2(rays[0], rays[2])
    height = rays[1] / np.hypot(rays[0], rays[2])
    return f * longitude + cx, f * height + cy


def cylinder_to_source(u: np.ndarray, v: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Backward projection: cylinder image pixels -> source pixels; NaN for rays behind the camera."""
    f, cx, cy = _focal_and_centre(K)
    longitude = (u - cx) / f
    return project_rays((np.sin(longitude), (v - cy) / f, np.cos(longitude)), K)


def project_rays(
    rays: np.ndarray | Sequence[np.ndarray], K: np.ndarray, min_depth: float = 1e-3
) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame rays -> pixel (x, y) through K; NaN where the ray points backwards.

    ``rays`` is a (3, ...) array or three arrays of broadcastable shapes (X, Y, Z): the canvas
    passes a column and a row vector where a component is separable, to skip full-size temporaries.
    """
    depth = rays[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        safe = np.where(depth > min_depth, depth, np.nan)
        x = K[0, 0] * rays[0] / safe + K[0, 1] * rays[1] / safe + K[0, 2]
        y = K[1, 1] * rays[1] / safe + K[1, 2]
    return x, y


def cylinder_maps(K: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Backward maps of the whole cylinder image and its valid mask.

    Returns map_x, map_y (H, W) float32 for ``cv2.remap`` and mask (H, W) bool: True where the
    cylinder pixel comes from inside the source image (so borders are never treated as content).
    """
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    map_x, map_y = cylinder_to_source(u, v, K)
    mask = inside_image(map_x, map_y, width, height)
    return map_x.astype(np.float32), map_y.astype(np.float32), mask


def inside_image(x: np.ndarray, y: np.ndarray, width: int, height: int) -> np.ndarray:
    """True where (x, y) samples the image (pixel centres from 0 to size - 1, half a pixel of slack)."""
    with np.errstate(invalid="ignore"):
        return (x >= -0.5) & (x <= width - 0.5) & (y >= -0.5) & (y <= height - 0.5)

"""Per-camera warps of the stitch methods, as exact functions between source and panorama.

A warp maps a camera's source pixels to continuous panorama coordinates (``forward``) and back
(``backward``). The canvas stage samples ``backward`` on the panorama grid to build the
``cv2.remap`` maps of the contract, so no image is ever resampled twice.

- ``PlacementWarp``: no warp at all, the source shifted by an offset (the identity baseline).
- ``GlobalCylinderWarp``: one cylinder around the ego's z axis, through the camera's rotation
  (``cam2ego``) and K; translation is ignored (rotation-only), so parallax stays as a residual.
- ``CylinderHomographyWarp``: the camera's own cylinder image, then a 3x3 homography into the
  centre camera's cylinder frame (the feature chain, and SV-UDIS's open chains).
- ``PlaneHomographyWarp``: a homography of the plain image (SV-UDIS without the cylinder).
- ``RingCylinderWarp``: the camera's own cylinder shifted on a closed ring (SV-UDIS's loop closure).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from chatstitch.stitching.cylinder import cylinder_to_source, project_rays, source_to_cylinder

Coords = tuple[np.ndarray, np.ndarray]


class Warp(Protocol):
    def forward(self, x: np.ndarray, y: np.ndarray) -> Coords:
        """Source pixels -> panorama coordinates (any matching shapes)."""

    def backward(self, u: np.ndarray, v: np.ndarray) -> Coords:
        """Panorama coordinates -> source pixels; NaN where the camera has no sample.

        u and v may be any broadcastable shapes (the canvas passes a (1, C) row of u and a (R, 1)
        column of v); the results broadcast to their common shape.
        """


@dataclass(frozen=True)
class PlacementWarp:
    offset_x: float
    offset_y: float = 0.0

    def forward(self, x: np.ndarray, y: np.ndarray) -> Coords:
        return x + self.offset_x, y + self.offset_y

    def backward(self, u: np.ndarray, v: np.ndarray) -> Coords:
        return u - self.offset_x, v - self.offset_y


@dataclass(frozen=True)
class GlobalCylinderWarp:
    """Panorama u = focal * (azimuth_left - azimuth), v = focal * height; azimuth CCW from ego x.

    ``azimuth_left`` is the azimuth of panorama column 0; ``period`` (pixels) is set for a closed
    ring so that columns wrap around.
    """

    K: np.ndarray
    cam2ego: np.ndarray
    focal: float
    azimuth_left: float

    def forward(self, x: np.ndarray, y: np.ndarray) -> Coords:
        rays = np.linalg.solve(self.K, np.stack([x, y, np.ones_like(x)]).reshape(3, -1))
        ego = (self.cam2ego[:3, :3] @ rays).reshape((3,) + np.shape(x))
        azimuth = np.arctan2(ego[1], ego[0])
        # Unwrap near this camera's own optical axis, so a camera seen across +-pi stays in one piece.
        axis = self.cam2ego[:3, 2]
        axis_azimuth = np.arctan2(axis[1], axis[0])
        relative = np.angle(np.exp(1j * (azimuth - axis_azimuth)))
        u = self.focal * (self.azimuth_left - axis_azimuth - relative)
        v = -self.focal * ego[2] / np.hypot(ego[0], ego[1])
        return u, v

    def backward(self, u: np.ndarray, v: np.ndarray) -> Coords:
        azimuth = self.azimuth_left - u / self.focal
        # The ego ray (cos, sin, height) is separable in u and v: rotate its parts one by one, so
        # the trigonometry runs once per column and only the sums are full size.
        ego = (np.cos(azimuth), np.sin(azimuth), -v / self.focal)
        cam = [row[0] * ego[0] + row[1] * ego[1] + row[2] * ego[2] for row in self.cam2ego[:3, :3].T]
        return project_rays(cam, self.K)


@dataclass(frozen=True)
class CylinderHomographyWarp:
    """Panorama coordinates = H applied to the camera's own cylinder coordinates."""

    K: np.ndarray
    H: np.ndarray

    def forward(self, x: np.ndarray, y: np.ndarray) -> Coords:
        cu, cv = source_to_cylinder(x, y, self.K)
        return apply_homography(self.H, cu, cv)

    def backward(self, u: np.ndarray, v: np.ndarray) -> Coords:
        cu, cv = apply_homography(np.linalg.inv(self.H), u, v)
        return cylinder_to_source(cu, cv, self.K)


@dataclass(frozen=True)
class PlaneHomographyWarp:
    """Panorama coordinates = H applied to source pixels (the ablation without cylindrical projection)."""

    H: np.ndarray

    def forward(self, x: np.ndarray, y: np.ndarray):
        return apply_homography(self.H, x, y)

    def backward(self, u: np.ndarray, v: np.ndarray):
        return apply_homography(np.linalg.inv(self.H), u, v)


@dataclass(frozen=True)
class RingCylinderWarp:
    """The camera's own cylinder shifted by (offset_x, offset_y) on a panorama ``period`` pixels round."""

    K: np.ndarray
    offset_x: float
    offset_y: float
    period: float

    def forward(self, x: np.ndarray, y: np.ndarray):
        cu, cv = source_to_cylinder(x, y, self.K)
        return cu + self.offset_x, cv + self.offset_y

    def backward(self, u: np.ndarray, v: np.ndarray):
        # Columns are read around the camera's own centre, so a camera across the wrap stays whole.
        centre = self.K[0, 2] + self.offset_x
        du = np.mod(u - centre + self.period / 2, self.period) - self.period / 2
        return cylinder_to_source(du + self.K[0, 2], v - self.offset_y, self.K)


def apply_homography(H: np.ndarray, x: np.ndarray, y: np.ndarray) -> Coords:
    """Apply a 3x3 homography to points; NaN where the point maps behind the projective line."""
    w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(w > 1e-8, w, np.nan)
        return (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w, (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w


def border_points(width: int, height: int, per_side: int = 64) -> Coords:
    """Points along the border of a width x height image (pixel centres), for footprints."""
    xs = np.linspace(0, width - 1, per_side)
    ys = np.linspace(0, height - 1, per_side)
    x = np.concatenate([xs, np.full(per_side, width - 1.0), xs[::-1], np.zeros(per_side)])
    y = np.concatenate([np.zeros(per_side), ys, np.full(per_side, height - 1.0), ys[::-1]])
    return x, y

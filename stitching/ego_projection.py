"""Ego-frame points -> panorama pixels, through the very maps that built the panorama.

A point goes through each camera's cam2ego and K to a source pixel; the source pixel goes to
the panorama by inverting that camera's ``map_x``/``map_y`` (nearest sample, then Newton steps on
the bilinear map), so the mark lands where the stitched image shows the point whatever the warp
(cylinder, homography, mesh, propagation). When several cameras see the point, the one whose
composition mask owns the resulting pixel wins: that is the camera the viewer is looking at.

Parallax can leave a near point shown by no camera: each camera's view of it lands in the part of
the seam its neighbour owns, so the panorama shows the neighbour's view of something else there.
Such points are flagged ``shown = False``. For a mark (``snap_to_shown``) they move to the nearest
pixel a camera that sees them does own, at most ``SEAM_SNAP_MAX_PX`` away: that camera shows the
point's surroundings there, which for a partner's centre is the partner itself.

Rigs without extrinsics get the panorama's angular model: the centre camera is taken to look
along ego x from the ego origin, and its map is extended linearly in longitude. Such marks are
flagged ``approximate``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from chatstitch.errors import InputError
from chatstitch.stitching.cylinder import inside_image, source_to_cylinder
from chatstitch.stitching.rig import Rig

KD_STRIDE_PX = 3
NEWTON_STEPS = 6
NEWTON_TOLERANCE_PX = 0.02
MAX_RESIDUAL_PX = 0.75
# Parallax of a car a few metres away across adjacent cameras' baselines is tens of pixels; much
# further from the point, what its camera shows is no longer its surroundings.
SEAM_SNAP_MAX_PX = 48
# Assumed camera -> ego rotation of the centre camera when a rig has no extrinsics: looking along x.
FORWARD_CAMERA_TO_EGO = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Projection:
    """pixels (N, 2) float64 [u, v] (NaN where not visible); camera (N,) int (-1); visible (N,) bool.

    shown (N,) bool: the pixel is owned by the camera that sees the point there, so the panorama
    shows the point itself; shift_px (N,) float64: how far a mark was moved from where its camera
    puts the point (0 when it was not moved, NaN where not visible).
    """

    pixels: np.ndarray
    camera: np.ndarray
    visible: np.ndarray
    shown: np.ndarray
    shift_px: np.ndarray
    approximate: bool = False


def _bilinear(map_x: np.ndarray, map_y: np.ndarray, q: np.ndarray, wrap: bool) -> np.ndarray:
    """Sample both maps at (M, 2) canvas positions [col, row] -> (M, 2) source positions (NaN outside)."""
    height, width = map_x.shape
    col, row = q[:, 0], q[:, 1]
    c0 = np.floor(col).astype(np.int64)
    r0 = np.floor(row).astype(np.int64)
    fc, fr = col - c0, row - r0
    out = np.full((len(q), 2), np.nan)
    if wrap:
        cols = (c0 % width, (c0 + 1) % width)
        good = (r0 >= 0) & (r0 + 1 < height)
    else:
        cols = (c0, c0 + 1)
        good = (r0 >= 0) & (r0 + 1 < height) & (c0 >= 0) & (c0 + 1 < width)
    if not good.any():
        return out
    r, fr_g, fc_g = r0[good], fr[good, None], fc[good, None]
    a, b = cols[0][good], cols[1][good]
    for index, grid in enumerate((map_x, map_y)):
        top = grid[r, a] * (1 - fc_g[:, 0]) + grid[r, b] * fc_g[:, 0]
        bottom = grid[r + 1, a] * (1 - fc_g[:, 0]) + grid[r + 1, b] * fc_g[:, 0]
        out[good, index] = top * (1 - fr_g[:, 0]) + bottom * fr_g[:, 0]
    return out


class MapInverse:
    """Source pixel -> canvas pixel for one camera, by inverting its (H, W) backward maps."""

    def __init__(self, map_x: np.ndarray, map_y: np.ndarray, wrap: bool = False):
        self.map_x, self.map_y, self.wrap = map_x, map_y, wrap

    @cached_property
    def _tree(self) -> tuple[cKDTree, np.ndarray] | None:
        rows, cols = np.nonzero(np.isfinite(self.map_x[::KD_STRIDE_PX, ::KD_STRIDE_PX]))
        if rows.size == 0:
            return None
        rows, cols = rows * KD_STRIDE_PX, cols * KD_STRIDE_PX
        values = np.stack([self.map_x[rows, cols], self.map_y[rows, cols]], axis=1)
        return cKDTree(values), np.stack([cols, rows], axis=1).astype(np.float64)

    def __call__(self, source: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, 2) source pixels [x, y] -> (M, 2) canvas pixels [u, v] and (M,) bool found."""
        found = np.zeros(len(source), bool)
        result = np.full((len(source), 2), np.nan)
        if self._tree is None or len(source) == 0:
            return result, found
        tree, positions = self._tree
        _, nearest = tree.query(source)
        q = positions[nearest].copy()
        for _ in range(NEWTON_STEPS):
            value = _bilinear(self.map_x, self.map_y, q, self.wrap)
            step = 0.5
            du = (
                _bilinear(self.map_x, self.map_y, q + [step, 0], self.wrap)
                - _bilinear(self.map_x, self.map_y, q - [step, 0], self.wrap)
            ) / (2 * step)
            dv = (
                _bilinear(self.map_x, self.map_y, q + [0, step], self.wrap)
                - _bilinear(self.map_x, self.map_y, q - [0, step], self.wrap)
            ) / (2 * step)
            jacobian = np.stack([du, dv], axis=2)  # (M, 2 source, 2 canvas)
            ok = np.all(np.isfinite(jacobian), axis=(1, 2)) & np.all(np.isfinite(value), axis=1)
            ok &= np.abs(np.linalg.det(np.where(ok[:, None, None], jacobian, np.eye(2)))) > 1e-9
            if not ok.any():
                break
            delta = np.zeros_like(q)
            delta[ok] = np.linalg.solve(jacobian[ok], (source[ok] - value[ok])[..., None])[..., 0]
            q = q + np.clip(delta, -8.0, 8.0)
            if np.all(np.abs(delta[ok]) < NEWTON_TOLERANCE_PX):
                break
        residual = np.linalg.norm(_bilinear(self.map_x, self.map_y, q, self.wrap) - source, axis=1)
        found = np.isfinite(residual) & (residual < MAX_RESIDUAL_PX)
        if self.wrap:
            q[:, 0] %= self.map_x.shape[1]
        result[found] = q[found]
        return result, found


def camera_pixels(rig: Rig, points_ego: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per camera (left to right): (N, 2) source pixels and (N,) bool in front of it and inside its image."""
    out = []
    homogeneous = np.concatenate([points_ego, np.ones((len(points_ego), 1))], axis=1)
    for camera in rig.ordered:
        ego2cam = np.linalg.inv(camera.extrinsics)
        cam = (ego2cam @ homogeneous.T)[:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            pixels = (camera.intrinsics @ cam).T
            pixels = pixels[:, :2] / pixels[:, 2:3]
        out.append((pixels, cam[2] > 1e-3))
    return out


def validate_points(points_ego: np.ndarray) -> np.ndarray:
    points = np.asarray(points_ego, dtype=np.float64)
    if points.ndim == 1 and points.shape == (3,):
        points = points[None]
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(
            f"points must be an (N, 3) array of ego-frame metres, got shape {list(points.shape)}"
        )
    if not np.all(np.isfinite(points)):
        raise InputError("points contain NaN or infinite coordinates")
    return points


def project_points(
    rig: Rig,
    maps: list[tuple[np.ndarray, np.ndarray]],
    masks: list[np.ndarray],
    sizes: list[tuple[int, int]],
    points_ego: np.ndarray,
    wrap: bool,
    inverses: list[MapInverse] | None = None,
    snap_to_shown: bool = False,
) -> Projection:
    """Project (N, 3) ego points onto the panorama; see the module docstring for the rules."""
    points = validate_points(points_ego)
    inverses = inverses or [MapInverse(mx, my, wrap) for mx, my in maps]
    if not rig.has_extrinsics:
        return _approximate(rig, inverses, masks, sizes, points)
    count = len(points)
    candidates = []  # per camera: canvas pixels and found
    for index, ((pixels, in_front), (height, width)) in enumerate(zip(camera_pixels(rig, points), sizes)):
        seen = in_front & inside_image(pixels[:, 0], pixels[:, 1], width, height)
        canvas = np.full((count, 2), np.nan)
        found = np.zeros(count, bool)
        if seen.any():
            canvas[seen], found[seen] = inverses[index](pixels[seen])
        candidates.append((canvas, found))
    projection = _choose_owner(candidates, masks, count)
    if snap_to_shown:
        projection = _snap_to_shown(projection, candidates, masks, wrap)
    return projection


def _nearest_owned(mask: np.ndarray, pixel: np.ndarray, wrap: bool) -> tuple[np.ndarray, float]:
    """The pixel of ``mask`` nearest to ``pixel`` [u, v] within SEAM_SNAP_MAX_PX, its distance (inf: none)."""
    height, width = mask.shape
    radius = SEAM_SNAP_MAX_PX
    u0, v0 = int(round(pixel[0])), int(round(pixel[1]))
    rows = np.arange(max(0, v0 - radius), min(height, v0 + radius + 1))
    cols = np.arange(u0 - radius, u0 + radius + 1)
    cols = cols % width if wrap else cols[(cols >= 0) & (cols < width)]
    owned_r, owned_c = np.nonzero(mask[np.ix_(rows, cols)] > 0)
    if owned_r.size == 0:
        return pixel, float("inf")
    du = cols[owned_c] - pixel[0]
    if wrap:
        du = (du + width / 2) % width - width / 2
    distance = np.hypot(du, rows[owned_r] - pixel[1])
    best = int(np.argmin(distance))
    if distance[best] > radius:
        return pixel, float("inf")
    return np.array([pixel[0] + du[best], float(rows[owned_r[best]])]), float(distance[best])


def _snap_to_shown(projection: Projection, candidates, masks, wrap: bool) -> Projection:
    pixels, camera = projection.pixels.copy(), projection.camera.copy()
    shown, shift = projection.shown.copy(), projection.shift_px.copy()
    width = masks[0].shape[1]
    for point in np.nonzero(projection.visible & ~projection.shown)[0]:
        best = (float("inf"), None, -1)
        for index, (canvas, found) in enumerate(candidates):
            if found[point]:
                target, distance = _nearest_owned(masks[index], canvas[point], wrap)
                if distance < best[0]:
                    best = (distance, target, index)
        if best[1] is not None:
            shift[point], pixels[point], camera[point] = best
            if wrap:
                pixels[point, 0] %= width
            shown[point] = True
    return Projection(pixels, camera, projection.visible, shown, shift, projection.approximate)


def _choose_owner(candidates, masks, count: int) -> Projection:
    pixels = np.full((count, 2), np.nan)
    camera = np.full(count, -1)
    best_rank = np.full(count, -1)
    for index, (canvas, found) in enumerate(candidates):
        height, width = masks[index].shape
        owned = np.zeros(count, bool)
        rows = np.clip(np.round(canvas[found, 1]).astype(int), 0, height - 1)
        cols = np.clip(np.round(canvas[found, 0]).astype(int), 0, width - 1)
        owned[found] = masks[index][rows, cols] > 0
        rank = np.where(owned, 2, np.where(found, 1, -1))
        better = rank > best_rank
        pixels[better] = canvas[better]
        camera[better] = index
        best_rank[better] = rank[better]
    visible = camera >= 0
    return Projection(pixels, camera, visible, best_rank == 2, np.where(visible, 0.0, np.nan))


def _approximate(rig: Rig, inverses: list[MapInverse], masks, sizes, points: np.ndarray) -> Projection:
    """No extrinsics: the centre camera at the ego origin looking along x, its map extended in longitude."""
    centre = len(rig.ordered) // 2
    K = rig.ordered[centre].intrinsics
    height, width = sizes[centre]
    cam = FORWARD_CAMERA_TO_EGO.T @ points.T
    longitude = np.arctan2(cam[0], cam[2])
    lift = cam[1] / np.hypot(cam[0], cam[2])
    # Local affine model of the centre camera's cylinder coordinates -> canvas, from three probes.
    probe_x = np.array([width / 2, width / 2 + width / 8, width / 2])
    probe_y = np.array([height / 2, height / 2, height / 2 + height / 8])
    canvas, found = inverses[centre](np.stack([probe_x, probe_y], axis=1))
    if not found.all():
        raise InputError("cannot locate the centre camera in the panorama; the stitch has no usable maps")
    cyl_u, cyl_v = source_to_cylinder(probe_x, probe_y, K)
    design = np.stack([cyl_u, cyl_v, np.ones(3)], axis=1)
    affine = np.linalg.solve(design, canvas)  # (3, 2)
    f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
    u_cyl, v_cyl = f * longitude + cx, f * lift + cy
    pixels = np.stack([u_cyl, v_cyl, np.ones_like(u_cyl)], axis=1) @ affine
    in_front = np.abs(longitude) < np.pi
    canvas_h, canvas_w = inverses[centre].map_x.shape
    inside = (
        in_front
        & (pixels[:, 0] >= 0)
        & (pixels[:, 0] < canvas_w)
        & (pixels[:, 1] >= 0)
        & (pixels[:, 1] < canvas_h)
    )
    camera = np.full(len(points), -1)
    rows = np.clip(np.round(np.nan_to_num(pixels[:, 1])).astype(int), 0, canvas_h - 1)
    cols = np.clip(np.round(np.nan_to_num(pixels[:, 0])).astype(int), 0, canvas_w - 1)
    for index, mask in enumerate(masks):
        camera[inside & (mask[rows, cols] > 0)] = index
    visible = camera >= 0
    pixels[~visible] = np.nan
    # The owner is read off the masks at the pixel itself, so every visible mark is shown there.
    return Projection(pixels, camera, visible, visible, np.where(visible, 0.0, np.nan), approximate=True)

"""See-through compositing: a partner's rendered 3D asset drawn at its true place on the panorama.

Pipeline for one partner (:func:`composite_scene` does every partner, far to near):

1. ``project_box`` gives the partner's box in panorama pixels (:class:`BoxProjection`).
2. :func:`render_partner` renders the asset from **the camera that sees the partner**
   (``asset_view`` from that camera's centre to the box centre, at the partner's yaw) at the
   panorama's own scale: focal ``= pixels_per_metre * distance`` (checked against the camera's
   focal; else from the 2D box), so one metre at the partner's range spans as many pixels in the
   render as in the panorama. The render frames the projected box plus a margin, principal point
   at its centre; with a calibrated rig only the window the panorama will sample is rendered
   (:func:`render_window`, a crop with the principal point moved accordingly).
   :func:`plan_render` fixes all of it as a :class:`RenderPlan`; ``renderer="field"`` draws the
   plan with the asset's trained radiance field instead of the mesh
   (:mod:`chatstitch.rendering.field_renderer`), and a video's
   :class:`~chatstitch.rendering.frame_cache.FrameCache` re-uses plans' renders between frames.
3. Placement, render pixels -> panorama pixels:

   - **dense** (:func:`dense_warp`, when the rig has extrinsics): for every panorama pixel near
     the box, the camera that owns it, its ray (maps, K, cam2ego) and the point on it at the
     partner's range, seen by the render camera. Exact for the camera the render was made from,
     and it follows the panorama's own cylinder and its seams (the same parallax as the real car
     there); a box split across the two ends of an open panorama gets both parts.
   - **3x3** (:func:`place_render`, without the panorama or extrinsics): the same 8 box corners are
     known in both images, so a homography fitted to them (least squares) carries the render
     onto the box; an affine fit when fewer than 5 corners are usable or the homography is not
     sane; else the render's centre (the asset origin) goes to ``projection.center_pixel`` at
     scale 1, accepted only where the render's box lands on the projected 2D box.

4. :func:`composite_partner` blends it in with a :class:`SeeThrough` style, in float, with soft
   (anti-aliased, straight) alpha: the car at ``opacity`` over what hides it, an outline just
   outside its alpha edge, brighter x-ray edges (Canny of the render inside its silhouette) and an
   optional label (``rendering.overlay``). Only pixels under the render's footprint (dilated by
   the outline) and the label's box change; every other pixel is returned bit for bit.

Occlusion-aware mode (``occlusion=``): with what the scene's pixels show in 3D, e.g.
:func:`panorama_points` (an (H, W, 3) ego-frame point per pixel from a synthetic rig's
``depth/``, compared by distance from the render's camera, which sits at the viewing camera's
centre) or :func:`panorama_range` (an (H, W) range map from each pixel's own camera, which is
less exact for pixels of another camera), the partner's range per pixel comes from the render's
depth. Where the scene is nearer by more than ``max(tolerance_m, tolerance_frac * range)`` the car
is hidden and drawn see-through (``opacity``, x-ray edges, outline); elsewhere it is visible and
drawn opaque, without x-ray or outline. :func:`composite_scene` then draws every car's visible
share first and every hidden share on top, so a car behind a nearer partner still shows through
it. Without an occlusion map the whole car counts as hidden (see-through everywhere).

Wrap-around: on a 360-degree panorama (``wraps=True``) the box's pixels are unwrapped next to its
centre (``project_box`` does that), so a partner across the seam gets one region that runs past
the left or right edge; its columns are taken modulo the width and it is drawn on both sides.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.errors import InputError, validation_message
from chatstitch.rendering.field_renderer import (
    RendererName,
    check_renderer,
    render_field_asset,
    require_field,
)
from chatstitch.rendering.frame_cache import (
    FrameCache,
    box_key,
    quantise_box,
    quantise_focal,
    quantise_lighting,
    quantise_view,
)
from chatstitch.rendering.mesh_renderer import (
    MAX_RENDER_SIDE,
    SUPERSAMPLE,
    Colour,
    Lighting,
    Render,
    box_corners_in_asset,
    render_asset,
)
from chatstitch.rendering.overlay import Style, draw_label, label_box
from chatstitch.stitching.panorama import Panorama
from chatstitch.tools.marks import Mark, draw_marks
from chatstitch.tools.partners import Partner
from chatstitch.tools.perspective import BoxProjection, PartnerBox, project_box
from chatstitch.tools.pose import GeoPose
from chatstitch.tools.view import (
    DEFAULT_CAMERA_POSITION,
    AssetFrame,
    View,
    asset_pose_in_ego,
    asset_view,
    view_camera_pose_cv,
)

BGR = tuple[int, int, int]


class UnrenderableError(InputError):
    """A partner that cannot be rendered from the camera that sees it (the camera is inside its box)."""


RENDER_MARGIN = 1.12
"""The render spans the projected box times this (plus a few pixels), so nothing of the car is cut."""
MIN_BOX_OVERLAP = 0.25
"""A centre-only placement: the render's box and the projected 2D box must overlap this much (IoU)."""
FOCAL_SANITY = (0.2, 5.0)
"""``pixels_per_metre * distance`` is used only within these factors of the camera's focal."""
AUTO_SUPERSAMPLE_MAX_SIDE = 160
"""Renders larger than this (px) skip supersampling in :func:`render_partner`."""
SUN_AZIMUTH_EGO_DEG = 35.0
"""Default sun direction in the ego frame (CCW from x), so every partner is lit from the same side."""


# --------------------------------------------------------------------------- style


class SeeThrough(BaseModel):
    """How a partner is drawn over what hides it (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    opacity: float = Field(default=0.65, ge=0.0, le=1.0, description="the car's opacity where hidden")
    outline: bool = Field(default=True, description="outline just outside the car's alpha edge")
    xray_edges: bool = Field(default=True, description="the render's inner edges drawn brighter where hidden")
    label: str | None = Field(default=None, max_length=200, description="text above the car")
    outline_colour: tuple[int, int, int] = Field(default=(0, 215, 255), description="BGR (amber)")
    xray_colour: tuple[int, int, int] = Field(default=(255, 250, 235), description="BGR (cold white)")
    xray_strength: float = Field(default=0.75, ge=0.0, le=1.0)
    outline_px: int | None = Field(default=None, ge=1, le=32, description="None: overlay line width")
    tolerance_m: float = Field(default=0.75, ge=0.0, le=20.0, description="occlusion range tolerance")
    tolerance_frac: float = Field(default=0.04, ge=0.0, le=0.5, description="... or this share of range")

    @classmethod
    def parse(cls, data: SeeThrough | Mapping[str, Any] | None) -> SeeThrough:
        """``data`` as ``SeeThrough`` (``None`` -> default); failures are one-line ``InputError``."""
        if data is None:
            return cls()
        if isinstance(data, cls):
            return data
        if not isinstance(data, Mapping):
            raise InputError(
                f"see-through style must be a SeeThrough or a mapping; got {type(data).__name__}"
            )
        try:
            return cls.model_validate(dict(data))
        except ValidationError as exc:
            raise InputError(validation_message(exc, "see-through style")) from None

    def overlay_style(self) -> Style:
        return Style(color=self.outline_colour)

    def line_px(self, height: int) -> int:
        return self.outline_px if self.outline_px is not None else self.overlay_style().line_thickness(height)


# --------------------------------------------------------------------------- placement


@dataclass
class Placement:
    """Render pixels -> (unwrapped) panorama pixels: per pixel ("dense") or one 3x3 map."""

    homography: np.ndarray | None
    method: Literal["dense", "homography", "affine", "translation"]
    residual_px: float
    corners_used: int


def _jacobian_scale(hom: np.ndarray, point: np.ndarray) -> float:
    """sqrt(|det J|) of the homography at ``point``: its local linear scale."""
    x, y = point
    w = hom[2, 0] * x + hom[2, 1] * y + hom[2, 2]
    u = (hom[0, 0] * x + hom[0, 1] * y + hom[0, 2]) / w
    v = (hom[1, 0] * x + hom[1, 1] * y + hom[1, 2]) / w
    j = np.array(
        [
            [(hom[0, 0] - u * hom[2, 0]) / w, (hom[0, 1] - u * hom[2, 1]) / w],
            [(hom[1, 0] - v * hom[2, 0]) / w, (hom[1, 1] - v * hom[2, 1]) / w],
        ]
    )
    det = float(np.linalg.det(j))
    return math.copysign(math.sqrt(abs(det)), det)


def _apply(hom: np.ndarray, points: np.ndarray) -> np.ndarray:
    p = np.c_[points, np.ones(len(points))] @ hom.T
    return p[:, :2] / p[:, 2:3]


def place_render(projection: BoxProjection, render: Render) -> Placement | None:
    """One 3x3 map carrying ``render`` onto the panorama (module docstring, step 3), or None.

    None: no usable corner and no centre pixel, or corners that contradict each other (a box on a
    seam whose parts come from cameras that disagree by parallax, or split across the two ends of
    an open panorama) with a centre-only placement that misses the projected 2D box.
    """
    src, z = render.box_corners_px()
    dst = np.asarray(projection.corners, dtype=np.float64)
    ok = np.isfinite(dst).all(axis=1) & (z > 1e-3) & np.isfinite(src).all(axis=1)
    src_ok, dst_ok = src[ok], dst[ok]
    n = int(ok.sum())
    w, h = render.size
    image_corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    centre = render.K[:2, 2]
    size = max(float(np.ptp(dst_ok, axis=0).max()) if n else 0.0, 4.0)

    def sane(hom: np.ndarray | None) -> float | None:
        if hom is None or not np.isfinite(hom).all():
            return None
        denom = np.c_[image_corners, np.ones(4)] @ hom[2]
        if not (np.all(denom > 0) or np.all(denom < 0)):
            return None  # the horizon of the map crosses the render: it would fold
        scale = _jacobian_scale(hom, centre)
        if not 0.33 <= scale <= 3.0:
            return None
        residual = float(np.sqrt(np.mean(np.sum((_apply(hom, src_ok) - dst_ok) ** 2, axis=1))))
        return residual if residual <= max(2.0, 0.15 * size) else None

    if n >= 5:
        hom, _ = cv2.findHomography(src_ok, dst_ok, 0)
        if hom is not None:
            hom = hom / hom[2, 2]
        residual = sane(hom)
        if residual is not None:
            return Placement(hom, "homography", residual, n)
    if n >= 3:
        design = np.c_[src_ok, np.ones(n)]
        solution, *_ = np.linalg.lstsq(design, dst_ok, rcond=None)
        hom = np.eye(3)
        hom[:2, :] = solution.T
        residual = sane(hom)
        if residual is not None:
            return Placement(hom, "affine", residual, n)
    if projection.center_pixel is not None:
        hom = np.eye(3)
        hom[:2, 2] = np.asarray(projection.center_pixel) - centre
        residual = float(np.sqrt(np.mean(np.sum((_apply(hom, src_ok) - dst_ok) ** 2, axis=1)))) if n else 0.0
        if projection.bbox is not None and n >= 3:
            # The corners did not fit (a box on a seam, whose parts come from cameras that disagree by
            # parallax): accept the centre only where the render's box lands on the projected 2D box.
            moved = _apply(hom, src[np.isfinite(src).all(axis=1) & (z > 1e-3)])
            if _overlap(moved.min(axis=0), moved.max(axis=0), projection.bbox) < MIN_BOX_OVERLAP:
                return None
        return Placement(hom, "translation", residual, n)
    return None


def _overlap(lo: np.ndarray, hi: np.ndarray, bbox: Sequence[float]) -> float:
    """Intersection over union of the box ``lo``..``hi`` and ``bbox`` (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = bbox
    ix = max(0.0, min(hi[0], x1) - max(lo[0], x0))
    iy = max(0.0, min(hi[1], y1) - max(lo[1], y0))
    union = (hi[0] - lo[0]) * (hi[1] - lo[1]) + (x1 - x0) * (y1 - y0) - ix * iy
    return ix * iy / max(union, 1e-9)


@dataclass
class PlacedRender:
    """A render resampled into a region of the (unwrapped) panorama starting at (x0, y0)."""

    x0: int
    y0: int
    alpha: np.ndarray  # (rh, rw) float32 0..1
    bgr: np.ndarray  # (rh, rw, 3) float32 straight colour
    range_m: np.ndarray  # (rh, rw) float32, 0 where the car is not drawn
    edges: np.ndarray  # (rh, rw) float32 0..1 inner edges of the render
    placement: Placement


def _inner_edges(render: Render) -> np.ndarray:
    alpha = render.alpha
    premult = (render.rgba[..., :3].astype(np.float32) * alpha[..., None]).astype(np.uint8)
    grey = cv2.cvtColor(premult, cv2.COLOR_RGB2GRAY)
    edges = cv2.Canny(grey, 30, 90).astype(np.float32) / 255.0
    inside = cv2.erode((alpha > 0.5).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    edges = cv2.GaussianBlur(edges * inside, (3, 3), 0.6)
    return np.clip(edges * 1.6, 0.0, 1.0)


def _premultiplied_bgra(render: Render) -> np.ndarray:
    alpha = render.alpha
    premult = np.empty(render.rgba.shape, np.float32)
    premult[..., 3] = alpha
    premult[..., :3] = render.rgba[..., 2::-1].astype(np.float32) * alpha[..., None]  # RGB -> BGR
    return premult


def _layers(render: Render, x0: int, y0: int, sample) -> PlacedRender | None:
    """Resample colour, alpha, range and edges with ``sample(array, interpolation)``."""
    warped = sample(_premultiplied_bgra(render), cv2.INTER_LINEAR)
    a = np.clip(warped[..., 3], 0.0, 1.0)
    a[a < 1.0 / 512.0] = 0.0
    if not (a > 0).any():
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        bgr = np.where(a[..., None] > 0, warped[..., :3] / np.maximum(a[..., None], 1e-6), 0.0)
    ranges = sample(render.range_m(), cv2.INTER_NEAREST)
    edges = sample(_inner_edges(render), cv2.INTER_LINEAR)
    return PlacedRender(
        x0=x0,
        y0=y0,
        alpha=a.astype(np.float32),
        bgr=np.clip(bgr, 0.0, 255.0).astype(np.float32),
        range_m=ranges.astype(np.float32),
        edges=np.clip(edges, 0.0, 1.0).astype(np.float32),
        placement=None,  # type: ignore[arg-type]  # set by the caller
    )


def _region(
    lo: np.ndarray, hi: np.ndarray, shape: tuple[int, int], wraps: bool, margin: int
) -> tuple[int, int, int, int] | None:
    """Integer region x0, y0, x1, y1 (unwrapped columns) around lo..hi, clipped to the panorama."""
    height, width = shape
    x0 = math.floor(lo[0]) - margin
    x1 = math.ceil(hi[0]) + margin + 1
    y0 = max(0, math.floor(lo[1]) - margin)
    y1 = min(height, math.ceil(hi[1]) + margin + 1)
    if wraps:
        if x1 - x0 > width:  # wider than the panorama: keep the turn around the middle
            mid = (x0 + x1) // 2
            x0, x1 = mid - width // 2, mid - width // 2 + width
    else:
        x0, x1 = max(0, x0), min(width, x1)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def warp_render(
    render: Render, placement: Placement, shape: tuple[int, int], wraps: bool, margin: int = 0
) -> PlacedRender | None:
    """Resample ``render`` through a 3x3 ``placement`` into the region it covers (None: off-image)."""
    ys, xs = np.nonzero(render.alpha > 0)
    if xs.size == 0 or placement.homography is None:
        return None
    support = np.array(
        [
            [xs.min() - 1.0, ys.min() - 1.0],
            [xs.max() + 1.0, ys.min() - 1.0],
            [xs.max() + 1.0, ys.max() + 1.0],
            [xs.min() - 1.0, ys.max() + 1.0],
        ]
    )
    corners = _apply(placement.homography, support)
    if not np.isfinite(corners).all():
        return None
    region = _region(corners.min(axis=0), corners.max(axis=0), shape, wraps, margin)
    if region is None:
        return None
    x0, y0, x1, y1 = region
    shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
    matrix = shift @ placement.homography
    size = (x1 - x0, y1 - y0)

    def sample(array: np.ndarray, interpolation: int) -> np.ndarray:
        return cv2.warpPerspective(array, matrix, size, flags=interpolation, borderMode=cv2.BORDER_CONSTANT)

    placed = _layers(render, x0, y0, sample)
    if placed is not None:
        placed.placement = placement
    return placed


def dense_warp(
    render: Render,
    panorama: Panorama,
    box: PartnerBox,
    projection: BoxProjection,
    margin: int = 0,
) -> list[PlacedRender]:
    """Resample ``render`` into the panorama through the panorama's own maps, pixel by pixel.

    For each panorama pixel near the box: a camera that sees it, its source pixel (the maps),
    that camera's ray (K, distortion, cam2ego), the point on the ray as far from that camera as
    the box centre is, and where the render's camera sees that point. The camera the render was
    made from (the one that shows the box centre) serves every pixel its warp covers, past its
    composition seam into the overlap: there the mapping is exact (same centre) and the car comes
    out whole, not squeezed or doubled by the seam's parallax the way the stitched real car may
    be; pixels beyond its field of view come from the camera that owns them. Needs a rig with
    extrinsics. Returns one region, two for a box split across the ends of an open panorama, none
    when it is off-image.
    """
    rig = panorama.rig
    if rig is None or not rig.has_extrinsics or projection.bbox is None:
        return []
    out = []
    for lo, hi in _dense_regions(projection, panorama.size[1], panorama.wraps):
        grow = 2.0 + 0.06 * float(np.max(hi - lo))
        region = _region(lo - grow, hi + grow, panorama.size, panorama.wraps, margin)
        if region is not None:
            placed = _dense_region(render, panorama, box, region, projection.camera)
            if placed is not None:
                out.append(placed)
    return out


def _dense_regions(projection: BoxProjection, width: int, wraps: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    """Bounding boxes of the projected box: one, or two when it is split across an open panorama's ends."""
    points = np.concatenate(
        [np.asarray(projection.corners, dtype=np.float64).reshape(-1, 2)]
        + [np.asarray(edge, dtype=np.float64).reshape(-1, 2) for edge in projection.edges]
    )
    points = points[np.isfinite(points).all(axis=1)]
    bbox = np.asarray(projection.bbox, dtype=np.float64)
    if wraps or points.size == 0 or bbox[2] - bbox[0] <= 0.5 * width:
        return [(bbox[:2], bbox[2:])]
    groups = [points[points[:, 0] < width / 2], points[points[:, 0] >= width / 2]]
    return [(g.min(axis=0), g.max(axis=0)) for g in groups if len(g)]


def _render_coords(
    panorama: Panorama,
    box: PartnerBox,
    K: np.ndarray,
    cam_to_asset: np.ndarray,
    frame: AssetFrame,
    rows: np.ndarray,
    cols_unwrapped: np.ndarray,
    primary: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """Render pixel (x, y) that each panorama pixel rows x cols shows (-10 where none): see dense_warp.

    Camera ``primary`` (the one the render was made from) serves every pixel its warp covers, the
    owning camera the rest.
    """
    rig = panorama.rig
    assert rig is not None
    width = panorama.size[1]
    cols = np.asarray(cols_unwrapped)
    valid_cols = np.ones(cols.size, bool)
    if panorama.wraps:
        cols = cols % width
    else:
        valid_cols = (cols >= 0) & (cols < width)
        cols = np.clip(cols, 0, width - 1)
    asset_to_ego = asset_pose_in_ego(box.center, box.yaw_deg, frame)
    ego_to_cam = np.linalg.inv(asset_to_ego @ cam_to_asset)
    centre = np.asarray(box.center, dtype=np.float64)
    n_rows = rows.size
    map_rx = np.full(n_rows * cols.size, -10.0, np.float32)
    map_ry = np.full(n_rows * cols.size, -10.0, np.float32)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    index = np.ix_(rows, cols)
    cameras = list(zip(rig.ordered, panorama.maps, panorama.masks))
    order = list(range(len(cameras)))
    if 0 <= primary < len(cameras):
        order.remove(primary)
        order.insert(0, primary)
    done = np.zeros((rows.size, cols.size), bool)
    for i in order:
        camera, (mx, my), owned = cameras[i]
        roi_x, roi_y = mx[index], my[index]
        mine = np.isfinite(roi_x) if i == primary else (owned[index] > 0) & ~done
        take = mine & valid_cols[None, :]
        flat = np.flatnonzero(take)
        if flat.size == 0:
            continue
        done |= take
        sx = roi_x.ravel()[flat]
        sy = roi_y.ravel()[flat]
        ok = np.isfinite(sx) & np.isfinite(sy)
        flat, sx, sy = flat[ok], sx[ok], sy[ok]
        if flat.size == 0:
            continue
        k = np.asarray(camera.K, dtype=np.float64)
        dist = camera.distortion
        if dist is not None:
            pts = np.stack([sx, sy], axis=1).astype(np.float64).reshape(-1, 1, 2)
            normal = cv2.undistortPoints(pts, k, dist).reshape(-1, 2).astype(np.float32)
            nx, ny = normal[:, 0], normal[:, 1]
        else:
            nx = ((sx - k[0, 2]) / k[0, 0]).astype(np.float32)
            ny = ((sy - k[1, 2]) / k[1, 1]).astype(np.float32)
        pose = camera.extrinsics
        # The point on camera j's ray as far from it as the box centre, in the render camera's frame:
        # cam = a + (reach / |n|) * M n with n = (nx, ny, 1), M = R_render<-ego R_ego<-j.
        m = (ego_to_cam[:3, :3] @ pose[:3, :3]).astype(np.float32)
        a = (ego_to_cam[:3, :3] @ pose[:3, 3] + ego_to_cam[:3, 3]).astype(np.float32)
        reach = np.float32(np.linalg.norm(centre - pose[:3, 3]))
        scale = reach / np.sqrt(nx * nx + ny * ny + np.float32(1.0))
        cam_x = a[0] + scale * (m[0, 0] * nx + m[0, 1] * ny + m[0, 2])
        cam_y = a[1] + scale * (m[1, 0] * nx + m[1, 1] * ny + m[1, 2])
        cam_z = a[2] + scale * (m[2, 0] * nx + m[2, 1] * ny + m[2, 2])
        front = cam_z > 1e-3
        with np.errstate(divide="ignore", invalid="ignore"):
            map_rx[flat] = np.where(front, fx * cam_x / cam_z + cx, -10.0)
            map_ry[flat] = np.where(front, fy * cam_y / cam_z + cy, -10.0)
    return map_rx.reshape(n_rows, cols.size), map_ry.reshape(n_rows, cols.size)


def render_window(
    panorama: Panorama,
    box: PartnerBox,
    projection: BoxProjection,
    K: np.ndarray,
    cam_to_asset: np.ndarray,
    frame: AssetFrame,
    size: tuple[int, int],
    step: int = 4,
) -> tuple[int, int, int, int] | None:
    """The part x0, y0, x1, y1 of a (w, h) render that the panorama will sample (None: all of it).

    The panorama pixels around the box are mapped into the render on a grid every ``step`` px
    (:func:`_render_coords`); their bounding box, grown by twice the grid step times the local
    stretch and cut to the box's own corners in the render, is all :func:`dense_warp` will read.
    A close truck is drawn at several hundred px in the pinhole render but cut by the panorama's
    vertical field of view and squeezed by its cylinder: rendering only this window saves much.
    """
    rig = panorama.rig
    if rig is None or not rig.has_extrinsics or projection.approximate or projection.bbox is None:
        return None
    w, h = size
    xs, ys, stretch = [], [], [1.0]
    for lo, hi in _dense_regions(projection, panorama.size[1], panorama.wraps):
        grow = 2.0 + 0.06 * float(np.max(hi - lo))
        region = _region(lo - grow, hi + grow, panorama.size, panorama.wraps, 2)
        if region is None:
            continue
        x0, y0, x1, y1 = region
        rows = np.unique(np.r_[np.arange(y0, y1, step), y1 - 1])
        cols = np.unique(np.r_[np.arange(x0, x1, step), x1 - 1])
        rx, ry = _render_coords(panorama, box, K, cam_to_asset, frame, rows, cols, projection.camera)
        inside = (rx > -0.5) & (rx < w - 0.5) & (ry > -0.5) & (ry < h - 0.5)
        if not inside.any():
            continue
        xs.append(rx[inside])
        ys.append(ry[inside])
        across = inside[:, 1:] & inside[:, :-1]
        down = inside[1:, :] & inside[:-1, :]
        if across.any():
            stretch.append(float(np.percentile(np.abs(np.diff(rx, axis=1))[across], 90)) / step)
        if down.any():
            stretch.append(float(np.percentile(np.abs(np.diff(ry, axis=0))[down], 90)) / step)
    if not xs:
        return None
    x_all, y_all = np.concatenate(xs), np.concatenate(ys)
    margin = 2.0 + 2.0 * step * min(max(stretch), 8.0)
    # The car never leaves its own box: the box corners in the render bound what can be drawn.
    asset_to_cam = np.linalg.inv(cam_to_asset)
    corners = box_corners_in_asset((box.length_m, box.width_m, box.height_m), frame)
    cam = corners @ asset_to_cam[:3, :3].T + asset_to_cam[:3, 3]
    lo_box, hi_box = np.array([0.0, 0.0]), np.array([w - 1.0, h - 1.0])
    if (cam[:, 2] > 1e-3).all():
        uv = cam[:, :2] / cam[:, 2:3] * np.array([K[0, 0], K[1, 1]]) + K[:2, 2]
        lo_box, hi_box = uv.min(axis=0) - 3.0, uv.max(axis=0) + 3.0
    x0 = max(0, math.floor(max(x_all.min() - margin, lo_box[0])))
    y0 = max(0, math.floor(max(y_all.min() - margin, lo_box[1])))
    x1 = min(w, math.ceil(min(x_all.max() + margin, hi_box[0])) + 1)
    y1 = min(h, math.ceil(min(y_all.max() + margin, hi_box[1])) + 1)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    return x0, y0, x1, y1


def _dense_region(
    render: Render, panorama: Panorama, box: PartnerBox, region: tuple[int, int, int, int], primary: int
) -> PlacedRender | None:
    rig = panorama.rig
    assert rig is not None
    height, width = panorama.size
    x0, y0, x1, y1 = region
    map_rx, map_ry = _render_coords(
        panorama,
        box,
        render.K,
        render.cam_to_asset,
        render.frame,
        np.arange(y0, y1),
        np.arange(x0, x1),
        primary,
    )

    def sample(array: np.ndarray, interpolation: int) -> np.ndarray:
        return cv2.remap(array, map_rx, map_ry, interpolation, borderMode=cv2.BORDER_CONSTANT)

    placed = _layers(render, x0, y0, sample)
    if placed is not None:
        placed.placement = Placement(homography=None, method="dense", residual_px=0.0, corners_used=0)
    return placed


# --------------------------------------------------------------------------- one partner


@dataclass
class Region:
    """Where a composite changed the panorama: rows x cols (panorama indices) and the ROI maps there."""

    rows: np.ndarray
    cols: np.ndarray
    alpha: np.ndarray  # (len(rows), len(cols)) float32 render coverage
    opacity: np.ndarray  # effective opacity the car was drawn with
    hidden: np.ndarray  # 0 visible .. 1 hidden (all 1 without an occlusion map)


@dataclass
class PartnerComposite:
    """The composited image and where it changed (for reports and tests)."""

    image: np.ndarray
    drawn: bool
    regions: list[Region] = field(default_factory=list)
    label_box: tuple[int, int, int, int] | None = None
    placement: Placement | None = None
    hidden_fraction: float | None = None
    reason: str | None = None

    def to_panorama(self, name: Literal["alpha", "opacity", "hidden"]) -> np.ndarray:
        """One of the region maps (``alpha``, ``opacity``, ``hidden``) as an (H, W) float32 array."""
        out = np.zeros(self.image.shape[:2], np.float32)
        for region in self.regions:
            out[np.ix_(region.rows, region.cols)] = getattr(region, name)
        return out

    @property
    def footprint(self) -> np.ndarray:
        """(H, W) bool: where the render's alpha is above zero."""
        return self.to_panorama("alpha") > 0


def _check_image(image: Any) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        shape = getattr(image, "shape", None)
        raise InputError(f"panorama image must be an (H, W, 3) uint8 BGR array; got {shape}")
    return image


def _check_occlusion(occlusion: Any, shape: tuple[int, int]) -> np.ndarray | None:
    if occlusion is None:
        return None
    occ = np.asarray(occlusion)
    if occ.shape not in (shape, (*shape, 3)):
        raise InputError(
            f"occlusion: map is {occ.shape}, the panorama is {shape}; give an (H, W) range map or "
            "(H, W, 3) ego-frame points"
        )
    occ = occ.astype(np.float32, copy=False)
    if occ.ndim == 2:
        return np.nan_to_num(occ, nan=0.0, posinf=0.0, neginf=0.0)
    return occ


def _scene_range(occ: np.ndarray, rows: np.ndarray, cols: np.ndarray, viewer: Any) -> np.ndarray:
    """Metres from the viewer to what each ROI pixel shows (0 = nothing known)."""
    block = occ[np.ix_(rows, cols)]
    if block.ndim == 2:
        return block
    if viewer is None:
        raise InputError("occlusion: an (H, W, 3) point map needs the viewing camera's centre (viewer=)")
    centre = np.asarray(viewer, dtype=np.float32).reshape(1, 1, 3)
    dist = np.sqrt(np.sum((block - centre) ** 2, axis=2))
    return np.nan_to_num(dist, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)


Part = Literal["all", "visible", "hidden"]


def prepare_placement(
    image_shape: tuple[int, ...],
    projection: BoxProjection,
    render: Render,
    style: SeeThrough,
    wraps: bool,
    panorama: Panorama | None = None,
    box: PartnerBox | None = None,
) -> tuple[list[PlacedRender], str | None]:
    """The placed render regions (dense through the maps when possible, else one 3x3 map) or a reason."""
    height, width = image_shape[:2]
    margin = style.line_px(height) + 2 if style.outline else 1
    if panorama is not None and box is not None and not projection.approximate:
        if panorama.size != (height, width):
            raise InputError(f"panorama is {panorama.size}, the image is {(height, width)}")
        placed = dense_warp(render, panorama, box, projection, margin)
        if placed:
            return placed, None
    placement = place_render(projection, render)
    if placement is None:
        return [], (
            "its projected corners disagree (a seam or the ends of an open panorama) and its centre does "
            "not fit its 2D box"
        )
    single = warp_render(render, placement, (height, width), wraps, margin=margin)
    if single is None:
        return [], "the render falls off the panorama"
    return [single], None


def composite_partner_detailed(
    panorama_image: np.ndarray,
    projection: BoxProjection,
    render: Render | None,
    style: SeeThrough | Mapping[str, Any] | None = None,
    wraps: bool = False,
    occlusion: np.ndarray | None = None,
    viewer: Sequence[float] | None = None,
    *,
    panorama: Panorama | None = None,
    box: PartnerBox | None = None,
    part: Part = "all",
    placed: list[PlacedRender] | None = None,
) -> PartnerComposite:
    """:func:`composite_partner` plus where it drew, the opacity map and the hidden share.

    ``part``: ``"all"`` (default), or only the ``"visible"`` (opaque) or ``"hidden"``
    (see-through, outline, x-ray, label) share, for drawing several partners in two passes.
    ``placed``: regions from :func:`prepare_placement`, to reuse them between passes (then
    ``render`` may be None).
    """
    image = _check_image(panorama_image)
    style = SeeThrough.parse(style)
    if panorama is not None:
        wraps = panorama.wraps
    occ = _check_occlusion(occlusion, image.shape[:2])
    reason = None
    if placed is None:
        if render is None:
            raise InputError("composite: give the render (or its placed regions)")
        placed, reason = prepare_placement(image.shape, projection, render, style, wraps, panorama, box)
    if not placed:
        return PartnerComposite(image=image.copy(), drawn=False, reason=reason or "nothing to place")
    result = image.copy()
    line = style.line_px(image.shape[0])
    regions = [_blend(result, region, style, wraps, occ, viewer, line, part) for region in placed]
    regions = [r for r in regions if r is not None]
    if not regions:
        return PartnerComposite(image=image.copy(), drawn=False, reason="the render falls off the panorama")
    label = None
    if style.label and part != "visible":
        result, label = _draw_car_label(result, regions, style.label, style, wraps)
    total = sum(float(r.alpha.sum()) for r in regions)
    share = sum(float((r.alpha * r.hidden).sum()) for r in regions) / max(total, 1e-9)
    return PartnerComposite(
        image=result,
        drawn=True,
        regions=regions,
        label_box=label,
        placement=placed[0].placement,
        hidden_fraction=share,
    )


def _draw_car_label(
    result: np.ndarray, regions: list[Region], text: str, style: SeeThrough, wraps: bool
) -> tuple[np.ndarray, tuple[int, int, int, int] | None]:
    """The label above the car's largest region (its top, at its mean column)."""
    width = result.shape[1]
    biggest = max(regions, key=lambda r: float(r.alpha.sum()))
    ys, xs = np.nonzero(biggest.alpha > 0.5)
    if not ys.size:
        return result, None
    # Columns of a wrapping region may restart at 0: average them unwrapped next to the first.
    unwrapped = biggest.cols.astype(np.float64)
    if wraps:
        unwrapped = unwrapped[0] + (unwrapped - unwrapped[0]) % width
    mid = float(unwrapped[xs].mean())
    anchor = (mid % width if wraps else mid, float(biggest.rows[ys.min()]))
    ostyle = style.overlay_style()
    box = label_box(result.shape, anchor, [text], ostyle)
    return draw_label(result, anchor, [text], ostyle), box


def _blend(
    result: np.ndarray,
    placed: PlacedRender,
    style: SeeThrough,
    wraps: bool,
    occ: np.ndarray | None,
    viewer: Any,
    line: int,
    part: Part = "all",
) -> Region | None:
    """Blend one placed region into ``result`` in place; returns what changed there."""
    height, width = result.shape[:2]
    rh, rw = placed.alpha.shape
    rows = np.arange(placed.y0, placed.y0 + rh)
    cols = placed.x0 + np.arange(rw)
    if wraps:
        cols = cols % width
        keep = np.ones(rw, bool)
    else:
        keep = (cols >= 0) & (cols < width)
    if not keep.any():
        return None
    cols = cols[keep]
    alpha = placed.alpha[:, keep]
    colour = placed.bgr[:, keep]
    index = np.ix_(rows, cols)
    base_u8 = result[index]
    base = base_u8.astype(np.float32)
    if occ is None:
        hidden = np.ones_like(alpha)
    else:
        scene = _scene_range(occ, rows, cols, viewer)
        partner = placed.range_m[:, keep].copy()
        drawn = partner > 0
        if drawn.any():
            partner[(alpha > 0) & ~drawn] = float(np.median(partner[drawn]))
        tol = np.maximum(style.tolerance_m, style.tolerance_frac * partner)
        hard = ((scene > 0) & (partner > 0) & (scene < partner - tol)).astype(np.float32)
        hidden = cv2.GaussianBlur(hard, (3, 3), 0.7) if min(hard.shape) >= 3 else hard
    if part == "visible":
        opacity = alpha * (1.0 - hidden)
    elif part == "hidden":
        opacity = alpha * hidden * style.opacity
    else:
        opacity = alpha * (hidden * style.opacity + (1.0 - hidden))
    out = base * (1.0 - opacity[..., None]) + colour * opacity[..., None]
    changed = opacity > 0
    if part != "visible" and style.xray_edges and style.xray_strength > 0:
        e = placed.edges[:, keep] * alpha * hidden * style.xray_strength
        out = out * (1.0 - e[..., None]) + np.asarray(style.xray_colour, np.float32) * e[..., None]
        changed |= e > 0
    if part != "visible" and style.outline:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * line + 1, 2 * line + 1))
        ring = np.clip(cv2.dilate(alpha, kernel) - alpha, 0.0, 1.0)
        ring *= cv2.dilate(hidden * (alpha > 0), kernel)
        out = out * (1.0 - ring[..., None]) + np.asarray(style.outline_colour, np.float32) * ring[..., None]
        changed |= ring > 0
    result[index] = np.where(changed[..., None], np.clip(out + 0.5, 0, 255).astype(np.uint8), base_u8)
    return Region(rows=rows, cols=cols, alpha=alpha, opacity=opacity, hidden=hidden)


def composite_partner(
    panorama_image: np.ndarray,
    projection: BoxProjection,
    render: Render,
    style: SeeThrough | Mapping[str, Any] | None = None,
    wraps: bool = False,
    occlusion: np.ndarray | None = None,
    viewer: Sequence[float] | None = None,
    *,
    panorama: Panorama | None = None,
    box: PartnerBox | None = None,
) -> np.ndarray:
    """Draw ``render`` at the partner's projected place on a copy of the (H, W, 3) uint8 BGR image.

    See the module docstring: placement by the box corners, see-through ``style``, occlusion-aware
    with ``occlusion`` (an (H, W) range map, or (H, W, 3) ego-frame points with ``viewer`` the
    (3,) ego centre of the camera the render was made from), both sides of the seam with
    ``wraps``. With ``panorama`` and the partner's ``box`` (and a rig with extrinsics) the render is
    resampled through the panorama's own maps (:func:`dense_warp`) instead of one 3x3 map. The
    input image is never written.
    """
    return composite_partner_detailed(
        panorama_image, projection, render, style, wraps, occlusion, viewer, panorama=panorama, box=box
    ).image


# --------------------------------------------------------------------------- rendering a partner


def viewer_position(panorama: Panorama, camera: int) -> np.ndarray:
    """(3,) ego-frame centre of panorama camera ``camera`` (the default camera height without extrinsics)."""
    rig = panorama.rig
    if rig is not None and rig.has_extrinsics and 0 <= camera < len(rig.cameras):
        return rig.ordered[camera].extrinsics[:3, 3]
    return np.asarray(DEFAULT_CAMERA_POSITION, dtype=np.float64)


def _normalised_extent(view: View, frame: AssetFrame, dims: Sequence[float]) -> tuple[float, float, float]:
    """Largest |x/z|, |y/z| of the box corners in the view's camera, and their smallest z."""
    pose = view_camera_pose_cv(view, frame)
    inv = np.linalg.inv(pose)
    corners = box_corners_in_asset(dims, frame)
    cam = corners @ inv[:3, :3].T + inv[:3, 3]
    z = cam[:, 2]
    zmin = float(z.min())
    if zmin <= 1e-3:
        return math.inf, math.inf, zmin
    return float(np.abs(cam[:, 0] / z).max()), float(np.abs(cam[:, 1] / z).max()), zmin


def render_size_for(
    projection: BoxProjection,
    view: View,
    frame: AssetFrame,
    dims: Sequence[float],
    camera_focal: float | None = None,
    panorama_width: int | None = None,
    snap: Callable[[float], float] | None = None,
) -> tuple[tuple[int, int], float]:
    """The render (width, height) and focal (px) that show the box at the panorama's scale.

    Focal ``pixels_per_metre * distance`` (or, without that scale, the focal at which the box's
    projected extent matches the projected 2D box); size: the projected box times
    :data:`RENDER_MARGIN` plus 3 px each side, odd so the principal point is a pixel centre. A
    render that would exceed :data:`MAX_RENDER_SIDE` is made at a smaller focal (the placement
    scales it back up). ``snap`` rounds the focal (to a grid) before the size is taken from it.
    """
    ex, ey, zmin = _normalised_extent(view, frame, dims)
    if not math.isfinite(ex):
        raise UnrenderableError(
            f"partner box is {zmin:.2f} m from the camera plane: the camera is inside or beside the box; "
            "it cannot be rendered"
        )
    focal = None
    if projection.pixels_per_metre is not None and projection.pixels_per_metre > 0:
        focal = projection.pixels_per_metre * view.distance_m
        if camera_focal is not None and not (
            FOCAL_SANITY[0] * camera_focal <= focal <= FOCAL_SANITY[1] * camera_focal
        ):
            focal = None  # the 1 m probe jumped (a seam, or the ends of an open panorama)
    if focal is None and projection.bbox is not None:
        x0, y0, x1, y1 = projection.bbox
        split = panorama_width is not None and not projection.wraps and x1 - x0 > 0.5 * panorama_width
        if not split:
            focal = max((x1 - x0) / (2 * ex), (y1 - y0) / (2 * ey), 1.0)
            if camera_focal is not None and not (
                FOCAL_SANITY[0] * camera_focal <= focal <= FOCAL_SANITY[1] * camera_focal
            ):
                focal = None
    if focal is None and camera_focal is not None:
        focal = camera_focal
    if focal is None:
        raise UnrenderableError("partner box has no usable scale in the panorama: nothing to render")
    if snap is not None:
        focal = snap(focal)
    half_w, half_h = focal * ex * RENDER_MARGIN + 3.0, focal * ey * RENDER_MARGIN + 3.0
    largest = 2 * max(half_w, half_h) + 1
    if largest > MAX_RENDER_SIDE:
        shrink = (MAX_RENDER_SIDE - 1) / largest
        focal *= shrink
        half_w, half_h = half_w * shrink, half_h * shrink
    width = 2 * math.ceil(half_w) + 1
    height = 2 * math.ceil(half_h) + 1
    return (min(width, MAX_RENDER_SIDE), min(height, MAX_RENDER_SIDE)), focal


def partner_view(panorama: Panorama, projection: BoxProjection, box: PartnerBox, frame: AssetFrame) -> View:
    """The orbit view of the asset from the camera that sees the partner's centre."""
    viewer = viewer_position(panorama, projection.camera)
    return asset_view(viewer, box.center, box.yaw_deg, frame)


@dataclass(frozen=True)
class RenderPlan:
    """What a partner's render is made of, before cropping: equal plans give equal renders.

    ``size``/``focal`` frame the whole box (principal point at the centre); a render is a window
    of that image (:func:`render_window`). :meth:`key` is hashable: a video re-uses renders by it.
    """

    asset_id: str
    colour: Any
    view: View
    size: tuple[int, int]
    focal: float
    lighting: Lighting
    dims: tuple[float, float, float]
    frame: AssetFrame
    renderer: RendererName = "mesh"

    @property
    def K(self) -> np.ndarray:
        w, h = self.size
        return np.array([[self.focal, 0.0, (w - 1) / 2.0], [0.0, self.focal, (h - 1) / 2.0], [0.0, 0.0, 1.0]])

    def key(self) -> tuple:
        v = self.view
        colour = self.colour if self.colour is None or isinstance(self.colour, str) else tuple(self.colour)
        view = (v.azimuth_deg, v.elevation_deg, v.distance_m, v.roll_deg)
        return (self.renderer, self.asset_id, colour, view, self.size, self.focal, self.lighting, self.dims)

    def window(
        self, panorama: Panorama, box: PartnerBox, projection: BoxProjection
    ) -> tuple[int, int, int, int]:
        """The part x0, y0, x1, y1 of the plan's image that the panorama will sample."""
        pose = view_camera_pose_cv(self.view, self.frame)
        window = render_window(panorama, box, projection, self.K, pose, self.frame, self.size)
        return window if window is not None else (0, 0, *self.size)

    def draw(
        self, bank: AssetBank, window: tuple[int, int, int, int], supersample: int = SUPERSAMPLE
    ) -> Render:
        """Render the ``window`` of the plan's image (renders bigger than
        :data:`AUTO_SUPERSAMPLE_MAX_SIDE` are not supersampled: 4x MSAA alone leaves no visible
        stair steps there, and it is 4x cheaper)."""
        x0, y0, x1, y1 = window
        size = (x1 - x0, y1 - y0)
        principal = ((self.size[0] - 1) / 2.0 - x0, (self.size[1] - 1) / 2.0 - y0)
        if self.renderer == "field":
            return render_field_asset(
                bank,
                self.asset_id,
                self.view,
                size,
                self.colour,
                focal_px=self.focal,
                dims=self.dims,
                principal_point=principal,
            )
        return render_asset(
            bank,
            self.asset_id,
            self.view,
            size,
            colour=self.colour,
            focal_px=self.focal,
            lighting=self.lighting,
            dims=self.dims,
            supersample=1 if max(size) > AUTO_SUPERSAMPLE_MAX_SIDE else supersample,
            principal_point=principal,
        )


def plan_render(
    bank: AssetBank,
    asset_id: str,
    box: PartnerBox,
    projection: BoxProjection,
    panorama: Panorama,
    colour: Colour = None,
    lighting: Lighting | Literal["auto"] | None = "auto",
    image: np.ndarray | None = None,
    sun_azimuth_ego_deg: float = SUN_AZIMUTH_EGO_DEG,
    *,
    renderer: RendererName = "mesh",
    quantise: bool = False,
) -> RenderPlan:
    """The :class:`RenderPlan` of ``asset_id`` for ``box`` as the panorama shows it (module docstring).

    ``quantise`` snaps the view, focal and lighting to a grid (:mod:`chatstitch.rendering.frame_cache`)
    so that nearby frames of a video share renders; the dense warp places such a render through
    its own camera, so only the car's depth relief sees the (sub-degree) change of viewpoint.
    """
    renderer = check_renderer(renderer)
    if renderer == "field":
        require_field(bank, asset_id)  # before any work: the error names the command that trains one
    entry = bank.get(asset_id)
    view = partner_view(panorama, projection, box, entry.frame)
    if quantise:
        view = quantise_view(view)
    dims = (box.length_m, box.width_m, box.height_m)
    camera_focal = None
    if panorama.rig is not None and 0 <= projection.camera < len(panorama.rig.cameras):
        camera_focal = float(np.asarray(panorama.rig.ordered[projection.camera].K)[0, 0])
    size, focal = render_size_for(
        projection,
        view,
        entry.frame,
        dims,
        camera_focal,
        panorama.size[1],
        snap=quantise_focal if quantise else None,
    )
    sun_azimuth = sun_azimuth_ego_deg - box.yaw_deg
    if isinstance(lighting, str):
        if lighting != "auto":
            raise InputError(f"lighting must be 'auto', a Lighting or None; got {lighting!r}")
        source = panorama.image if image is None else image
        light = Lighting.from_panorama(
            source, projection.bbox, wraps=panorama.wraps, sun_azimuth_deg=sun_azimuth
        )
    elif lighting is None:
        light = Lighting(sun_azimuth_deg=sun_azimuth)
    else:
        light = Lighting.parse(lighting)
    if quantise:
        light = quantise_lighting(light)
    return RenderPlan(asset_id, colour, view, size, focal, light, dims, entry.frame, renderer)


def render_partner(
    bank: AssetBank,
    asset_id: str,
    box: PartnerBox,
    projection: BoxProjection,
    panorama: Panorama,
    colour: Colour = None,
    lighting: Lighting | Literal["auto"] | None = "auto",
    image: np.ndarray | None = None,
    supersample: int = SUPERSAMPLE,
    sun_azimuth_ego_deg: float = SUN_AZIMUTH_EGO_DEG,
    crop: bool = True,
    renderer: RendererName = "mesh",
) -> Render:
    """Render ``asset_id`` for ``box`` as the panorama shows it (module docstring, step 2).

    The mesh is scaled to the partner's own length. With ``crop`` (and a rig with extrinsics)
    only the window the panorama will sample is rendered (:func:`render_window`; the principal
    point moves with it). Renders wider or taller than :data:`AUTO_SUPERSAMPLE_MAX_SIDE` are not
    supersampled. ``lighting="auto"`` estimates ambient light
    from the panorama around the box (:meth:`Lighting.from_panorama`) with the sun fixed in the
    ego frame at ``sun_azimuth_ego_deg``. ``renderer``: ``"mesh"`` (default, fast) or ``"field"``
    (the asset's trained radiance field; an asset without one is an ``InputError`` naming
    ``chatstitch assets build-field``).
    """
    plan = plan_render(
        bank,
        asset_id,
        box,
        projection,
        panorama,
        colour,
        lighting,
        image,
        sun_azimuth_ego_deg,
        renderer=renderer,
    )
    window = plan.window(panorama, box, projection) if crop else (0, 0, *plan.size)
    return plan.draw(bank, window, supersample)


# --------------------------------------------------------------------------- depth -> range


def load_depths(panorama: Panorama, depth_dir: str | None = None) -> list[np.ndarray]:
    """Per camera (rig order) the (h, w) float32 depth map ``depth/<image stem>.npy`` of a synthetic rig.

    ``depth_dir`` defaults to the ``depth`` folder beside the rig's images folder (the layout
    :mod:`chatstitch.rendering.synthetic_world` writes). Missing maps are an ``InputError``.
    """
    from pathlib import Path

    rig = panorama.rig
    if rig is None:
        raise InputError("occlusion: the panorama has no rig.json, so its depth maps cannot be found")
    out = []
    for camera, (h, w) in zip(rig.ordered, panorama.source_sizes):
        image_path = rig.image_path(camera)
        folder = Path(depth_dir) if depth_dir is not None else image_path.parent.parent / "depth"
        path = folder / f"{image_path.stem}.npy"
        if not path.is_file():
            raise InputError(
                f"occlusion: no depth map {path} for camera {camera.name}; occlusion-aware compositing needs "
                "per-camera depth (synthetic rigs write depth/), or leave occlusion off"
            )
        depth = np.load(path, allow_pickle=False)
        if depth.shape != (h, w):
            raise InputError(f"occlusion: {path} is {depth.shape}, camera {camera.name} images are {(h, w)}")
        out.append(depth.astype(np.float32))
    return out


def panorama_range(panorama: Panorama, depths: Sequence[np.ndarray]) -> np.ndarray:
    """(H, W) float32 metres from the owning camera's centre to the surface each pixel shows; 0 = none.

    Per camera, z-depth becomes range with its K (``z * |K^-1 (u, v, 1)|``), then the maps carry
    it to the panorama with nearest sampling and no blending (``Panorama.compose_labels``).
    """
    rig = panorama.rig
    if rig is None:
        raise InputError("occlusion: the panorama has no rig (K is needed to turn depth into range)")
    if len(depths) != len(panorama.maps):
        raise InputError(f"occlusion: {len(depths)} depth maps for {len(panorama.maps)} cameras")
    ranges = []
    for camera, depth in zip(rig.ordered, depths):
        k = np.asarray(camera.K, dtype=np.float64)
        h, w = depth.shape
        u = (np.arange(w) - k[0, 2]) / k[0, 0]
        v = (np.arange(h) - k[1, 2]) / k[1, 1]
        factor = np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2).astype(np.float32)
        ranges.append(np.where(depth > 0, depth * factor, 0.0).astype(np.float32))
    return panorama.compose_labels(ranges)


def panorama_points(panorama: Panorama, depths: Sequence[np.ndarray]) -> np.ndarray:
    """(H, W, 3) float32 ego-frame point each panorama pixel shows (NaN where none is known).

    Per camera, ``p_ego = cam2ego @ (z * K^-1 (u, v, 1))``; the maps carry the points to the
    panorama with nearest sampling, each pixel from the camera that owns it. Distances from any
    camera centre then compare fairly with a render's range (the occlusion test of
    :func:`composite_partner`), which a per-camera range map cannot do for pixels of another camera.
    """
    rig = panorama.rig
    if rig is None or not rig.has_extrinsics:
        raise InputError("occlusion: the rig has no extrinsics (cam2ego), so depth cannot be placed in 3D")
    if len(depths) != len(panorama.maps):
        raise InputError(f"occlusion: {len(depths)} depth maps for {len(panorama.maps)} cameras")
    out = np.full((*panorama.size, 3), np.nan, np.float32)
    for camera, depth, (map_x, map_y), owned in zip(rig.ordered, depths, panorama.maps, panorama.masks):
        k = np.asarray(camera.K, dtype=np.float64)
        h, w = depth.shape
        u = ((np.arange(w) - k[0, 2]) / k[0, 0]).astype(np.float32)
        v = ((np.arange(h) - k[1, 2]) / k[1, 1]).astype(np.float32)
        z = np.where(depth > 0, depth, np.nan).astype(np.float32)
        cam = np.stack([z * u[None, :], z * v[:, None], z], axis=2)
        pose = camera.extrinsics
        ego = (
            cam.reshape(-1, 3) @ pose[:3, :3].T.astype(np.float32) + pose[:3, 3].astype(np.float32)
        ).reshape(h, w, 3)
        warped = cv2.remap(
            ego,
            np.nan_to_num(map_x, nan=-10.0),
            np.nan_to_num(map_y, nan=-10.0),
            cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(np.nan, np.nan, np.nan),
        )
        take = owned > 0
        out[take] = warped[take]
    return out


# --------------------------------------------------------------------------- every partner


@dataclass
class PartnerAsset:
    """A partner to draw: its box in the ego frame and the asset (and colour) that stands for it."""

    id: int | str
    box: PartnerBox
    asset_id: str
    colour: Colour = None
    category: str = "car"
    label: str | None = None

    @classmethod
    def from_partner(
        cls,
        partner: Partner,
        ego: GeoPose | None,
        asset_id: str,
        colour: Colour = None,
        label: str | None = None,
    ) -> PartnerAsset:
        return cls(
            id=partner.id,
            box=partner.box(ego),
            asset_id=asset_id,
            colour=colour,
            category=partner.category,
            label=label,
        )

    def as_partner(self) -> Partner:
        """A :class:`Partner` with this box (for ``tools.marks``)."""
        cx, cy, cz = self.box.center
        return Partner(
            id=self.id,
            category=self.category,
            position={"ego": [cx, cy, cz - self.box.height_m / 2]},
            yaw_deg=self.box.yaw_deg,
            length_m=self.box.length_m,
            width_m=self.box.width_m,
            height_m=self.box.height_m,
        )


@dataclass
class PartnerOutcome:
    """What happened to one partner: drawn, or why not (never silently dropped)."""

    id: int | str
    asset_id: str
    drawn: bool
    reason: str | None
    distance_m: float | None = None
    center_pixel: tuple[float, float] | None = None
    bbox: tuple[float, float, float, float] | None = None
    hidden_fraction: float | None = None
    placement: str | None = None
    render_size: tuple[int, int] | None = None
    seconds_render: float = 0.0
    seconds_composite: float = 0.0


@dataclass
class SceneComposite:
    image: np.ndarray
    partners: list[PartnerOutcome]
    seconds_project: float = 0.0
    seconds_render: float = 0.0
    seconds_composite: float = 0.0
    seconds_marks: float = 0.0

    @property
    def drawn(self) -> list[PartnerOutcome]:
        return [p for p in self.partners if p.drawn]


def _as_partner_asset(item: Any, ego: GeoPose | None) -> PartnerAsset:
    if isinstance(item, PartnerAsset):
        return item
    if isinstance(item, tuple | list) and len(item) in (2, 3) and isinstance(item[0], Partner):
        colour = item[2] if len(item) == 3 else None
        return PartnerAsset.from_partner(item[0], ego, item[1], colour)
    raise InputError(
        "partners must be PartnerAsset items or (Partner, asset_id[, colour]) tuples; "
        f"got {type(item).__name__}"
    )


def default_label(item: PartnerAsset, projection: BoxProjection) -> str:
    prefix = "~" if projection.approximate else ""
    return f"#{item.id} {item.category} {prefix}{projection.distance_m:.0f} m"


def _render_and_place(
    bank: AssetBank,
    plan: RenderPlan,
    box: PartnerBox,
    projection: BoxProjection,
    panorama: Panorama,
    shape: tuple[int, ...],
    style: SeeThrough,
    supersample: int,
    cache: FrameCache | None,
) -> tuple[Render, list[PlacedRender], str | None, float]:
    """The plan's render placed on the panorama (through ``cache`` when given), and when rendering ended."""

    def render_and_place() -> tuple[Render, list[PlacedRender], str | None, float]:
        window = plan.window(panorama, box, projection)
        if cache is None:
            render = plan.draw(bank, window, supersample)
        else:
            key = (*plan.key(), supersample)
            render = cache.render(key, window, plan.size, lambda grown: plan.draw(bank, grown, supersample))
        rendered = time.perf_counter()
        placed, reason = prepare_placement(shape, projection, render, style, panorama.wraps, panorama, box)
        return render, placed, reason, rendered

    if cache is None:
        return render_and_place()
    margin = style.line_px(shape[0]) + 2 if style.outline else 1
    render, placed, reason, _ = cache.placement(
        (box_key(box), plan.key(), supersample, margin, shape), render_and_place
    )
    return render, placed, reason, time.perf_counter()


def composite_scene(
    panorama: Panorama,
    partners_with_assets: Sequence[PartnerAsset | tuple],
    *,
    bank: AssetBank | None = None,
    image: np.ndarray | None = None,
    ego: GeoPose | None = None,
    style: SeeThrough | Mapping[str, Any] | None = None,
    occlusion: np.ndarray | None = None,
    marks: bool = False,
    labels: bool = True,
    lighting: Lighting | Literal["auto"] | None = "auto",
    supersample: int = SUPERSAMPLE,
    renderer: RendererName = "mesh",
    cache: FrameCache | None = None,
) -> SceneComposite:
    """Every partner rendered and composited (far to near), then marks drawn if asked.

    ``image``: the picture to draw on (default ``panorama.image``; a video passes each restitched
    frame); projection always goes through ``panorama``'s maps. ``ego`` defaults to the rig's.
    With ``marks`` the boxes, wireframes and labels of ``tools.marks`` are drawn on top (and the
    see-through labels are left out, the marks carry them); else with ``labels`` each car gets
    ``#id category distance`` (or its own ``label``). Partners that are not visible, cannot be
    placed or cannot be rendered are reported in ``partners`` with the reason; a bad asset id or
    colour is an ``InputError`` (the user's to fix). ``renderer``: ``"mesh"`` (default, fast) or
    ``"field"`` (each asset's trained radiance field; one without a field is an ``InputError``
    naming ``chatstitch assets build-field``, never a silent mesh). ``cache``: a
    :class:`~chatstitch.rendering.frame_cache.FrameCache` shared by the frames of a video (views
    are then quantised so that nearby frames share renders and placements).
    """
    bank = bank if bank is not None else AssetBank.default()
    style = SeeThrough.parse(style)
    if ego is None and panorama.rig is not None:
        ego = panorama.rig.ego
    canvas = _check_image(panorama.image if image is None else image)
    if canvas.shape[:2] != panorama.size:
        raise InputError(f"image is {canvas.shape[:2]}, the panorama is {panorama.size}")
    occ = _check_occlusion(occlusion, panorama.size)
    items = [_as_partner_asset(item, ego) for item in partners_with_assets]
    if cache is not None:
        items = [replace(item, box=quantise_box(item.box)) for item in items]
    renderer = check_renderer(renderer)
    for item in items:
        entry = bank.get(item.asset_id)  # unknown ids, colours and missing fields fail before any work
        if item.colour is not None and not entry.recolourable:
            raise InputError(
                f"partner {item.id}: asset {item.asset_id!r} cannot be recoloured (textured); drop the colour"
            )
        if renderer == "field":
            require_field(bank, item.asset_id)
            if item.colour is not None:
                raise InputError(
                    f"partner {item.id}: the radiance field renders asset {item.asset_id!r} in its own "
                    "colours; drop the colour or use the mesh renderer"
                )
    if cache is not None:
        cache.check_panorama(panorama)
    project = cache.project if cache is not None else project_box
    start = time.perf_counter()
    projected = [(item, project(panorama, item.box)) for item in items]
    seconds_project = time.perf_counter() - start
    order = sorted(projected, key=lambda pair: -pair[1].distance_m)
    outcomes: dict[int, PartnerOutcome] = {}
    ready = []  # (item, projection, placed regions, viewer, outcome, style), far to near
    seconds_render = seconds_composite = 0.0
    for item, projection in order:
        outcome = PartnerOutcome(
            id=item.id,
            asset_id=item.asset_id,
            drawn=False,
            reason=None,
            distance_m=projection.distance_m,
            center_pixel=projection.center_pixel,
            bbox=projection.bbox,
        )
        outcomes[id(item)] = outcome
        if not projection.visible:
            outcome.reason = "not visible from any camera"
            continue
        label = None
        if labels and not marks:
            label = item.label if item.label is not None else default_label(item, projection)
        local = style.model_copy(update={"label": label}) if label != style.label else style
        t0 = time.perf_counter()
        try:
            plan = plan_render(
                bank,
                item.asset_id,
                item.box,
                projection,
                panorama,
                item.colour,
                lighting,
                canvas,
                renderer=renderer,
                quantise=cache is not None,
            )
        except UnrenderableError as error:
            outcome.reason = str(error)
            continue
        render, placed, reason, t1 = _render_and_place(
            bank, plan, item.box, projection, panorama, canvas.shape, local, supersample, cache
        )
        t2 = time.perf_counter()
        seconds_render += t1 - t0
        seconds_composite += t2 - t1
        outcome.seconds_render, outcome.seconds_composite = t1 - t0, t2 - t1
        outcome.render_size = render.size
        if not placed:
            outcome.reason = reason
            continue
        outcome.placement = placed[0].placement.method
        ready.append((item, projection, placed, viewer_position(panorama, projection.camera), outcome, local))
    # With an occlusion map: every car's visible share first (opaque, far to near), then every
    # hidden share on top (see-through), so a car hidden behind a nearer partner still shows.
    passes: tuple[Part, ...] = ("visible", "hidden") if occ is not None else ("all",)
    out = canvas
    for part in passes:
        for item, projection, placed, viewer, outcome, local in ready:
            t0 = time.perf_counter()
            result = composite_partner_detailed(
                out,
                projection,
                None,
                local,
                panorama.wraps,
                occ,
                viewer,
                panorama=panorama,
                box=item.box,
                part=part,
                placed=placed,
            )
            elapsed = time.perf_counter() - t0
            seconds_composite += elapsed
            outcome.seconds_composite += elapsed
            if result.drawn:
                out = result.image
                outcome.drawn = True
                if part != "visible":
                    outcome.hidden_fraction = result.hidden_fraction
            elif outcome.reason is None:
                outcome.reason = result.reason
    seconds_marks = 0.0
    if marks:
        t0 = time.perf_counter()
        mark_list = [Mark(item.as_partner(), projection) for item, projection in projected]
        out = draw_marks(out, mark_list, wraps=panorama.wraps)
        seconds_marks = time.perf_counter() - t0
    if out is canvas:
        out = canvas.copy()
    return SceneComposite(
        image=out,
        partners=[outcomes[id(item)] for item in items],
        seconds_project=seconds_project,
        seconds_render=seconds_render,
        seconds_composite=seconds_composite,
        seconds_marks=seconds_marks,
    )

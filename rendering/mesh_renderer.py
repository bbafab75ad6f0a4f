"""Rendering an asset bank mesh from a :class:`~chatstitch.tools.view.View`: RGBA + depth, offscreen.

``render_asset(bank, "suv", view, (256, 256), colour="red")`` returns a :class:`Render`:
``rgba`` (h, w, 4) uint8 in **RGBA** order with straight (not premultiplied) alpha, and ``depth``
(h, w) float32 metres along the render camera's optical axis (0 where the asset is not drawn).

How the mesh is placed (the contract with :mod:`chatstitch.tools.view` and ``PartnerBox``):

- The mesh is **recentred on its bounding-box centre**, so the asset origin is the centre of its
  3D box (the point ``PartnerBox.center`` stands for). Procedural meshes are already centred; the
  two real models have their origin on the floor: the bounds decide, not the file's origin.
- It is **scaled uniformly** so that its extent along the asset's forward axis equals the target
  length: the manifest's ``length_m``, or ``dims[0]`` when the caller passes the partner's own box
  (``dims=(l, w, h)``). Uniform scaling keeps the model's proportions, so its width and height
  may differ a little from the box's; :attr:`Render.box_dims` records the box the render stands
  for (what :mod:`chatstitch.rendering.composite` uses as control points).
- The camera is ``view_camera_pose(view, entry.frame)``: an orbit camera around the origin that
  keeps the asset's up axis up. Intrinsics: square pixels, principal point at the image centre
  (OpenCV ``((w - 1) / 2, (h - 1) / 2)``; ``principal_point`` renders a crop of such an image),
  focal ``focal_px``; else ``pixels_per_metre * view.distance_m`` (the panorama's scale at the
  partner's range, so one metre at the asset origin spans ``pixels_per_metre`` pixels); else the
  focal that fits the asset's bounding sphere into the frame with a 10 % margin.

Rendering: one process-wide offscreen renderer (:func:`chatstitch.rendering.offscreen.get_renderer`,
EGL), never a new GL context per call; one persistent pyrender scene in which each (mesh file,
colour) pair is added once as pyrender meshes (cached, least recently used beyond
:data:`MESH_CACHE_SIZE`) and shown or hidden per call, so GL buffers and textures are uploaded
once. Anti-aliasing: pyrender's offscreen framebuffer is already 4x multisampled; on top of that
the image is rendered at ``supersample`` (default 2) times the size and area-averaged down, so
edge alpha takes 17 levels instead of 5. Colours are un-premultiplied after the average; depth
takes the nearest surface of each block.

Lighting (:class:`Lighting`): pyrender's ambient term plus one directional sun. The sun's
direction uses the View's angles (azimuth about the asset's up axis from its forward axis,
elevation above its horizontal plane); unset, it comes from over the camera's left shoulder.
:meth:`Lighting.from_panorama` takes ambient colour and brightness from the panorama around the
partner (median of a ring around its 2D box).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.asset_bank.manifest import COLOURS, AssetEntry, NamedColour
from chatstitch.errors import InputError, validation_message
from chatstitch.rendering.offscreen import CV_TO_GL, get_renderer, pyrender_module
from chatstitch.tools.view import AssetFrame, View, view_camera_pose

pyrender = pyrender_module()

SUPERSAMPLE = 2
"""Default supersampling factor (per axis) on top of pyrender's 4x MSAA."""
MAX_RENDER_SIDE = 2048
"""Largest output side in pixels (the GL viewport is ``supersample`` times that at most 4096)."""
MAX_GL_SIDE = 4096
MESH_CACHE_SIZE = 32
"""(mesh file, colour) pairs kept as pyrender meshes in the persistent scene."""
SPHERE_MARGIN = 0.9

Colour = str | Sequence[int] | NamedColour | None

_lock = threading.RLock()


# --------------------------------------------------------------------------- lighting


class Lighting(BaseModel):
    """Ambient light plus one directional sun (colours linear RGB 0..1; see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    ambient_rgb: tuple[float, float, float] = Field(
        default=(0.45, 0.45, 0.47), description="ambient light colour x intensity, each 0..2"
    )
    sun_rgb: tuple[float, float, float] = Field(default=(1.0, 1.0, 1.0), description="sun colour, each 0..1")
    sun_intensity: float = Field(default=3.0, ge=0.0, le=20.0)
    sun_azimuth_deg: float | None = Field(
        default=None, description="about the asset's up axis from its forward axis; None: view azimuth + 35"
    )
    sun_elevation_deg: float = Field(default=50.0, ge=-90.0, le=90.0)

    @classmethod
    def parse(cls, data: Lighting | dict | None) -> Lighting:
        """``data`` as ``Lighting`` (``None`` -> default); failures are one-line ``InputError``."""
        if data is None:
            return cls()
        if isinstance(data, cls):
            return data
        if not isinstance(data, dict):
            raise InputError(f"lighting must be a Lighting or a mapping; got {type(data).__name__}")
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise InputError(validation_message(exc, "lighting")) from None

    @classmethod
    def from_panorama(
        cls,
        image: np.ndarray,
        bbox: Sequence[float] | None,
        *,
        wraps: bool = False,
        sun_azimuth_deg: float | None = None,
        sun_elevation_deg: float = 50.0,
    ) -> Lighting:
        """Ambient colour and brightness from the (H, W, 3) uint8 BGR panorama around ``bbox``.

        The ring between ``bbox`` (x0, y0, x1, y1; x may run past the edges on a wrapping
        panorama) and the box grown by a quarter of its size (at least 8 px) gives the median
        colour ``m`` (RGB 0..1) and luminance ``Y``: ``ambient = 0.25 + 0.75 * m`` scaled to
        ``0.3 + 0.5 * Y`` of brightness (so a dark street gives a dark car, a bluish dusk a bluish
        tint, and nothing goes black), ``sun_intensity = 3 * clip(Y / 0.45, 0.35, 1.6)``. With no
        usable pixels (no box, or a box off the image) the default lighting is returned.
        """
        if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3:
            raise InputError("lighting: image must be an (H, W, 3) uint8 BGR array")
        if bbox is None:
            return cls(sun_azimuth_deg=sun_azimuth_deg, sun_elevation_deg=sun_elevation_deg)
        box = np.asarray(bbox, dtype=np.float64)
        if box.shape != (4,) or not np.isfinite(box).all():
            raise InputError(f"lighting: bbox must be 4 finite numbers (x0, y0, x1, y1); got {bbox!r}")
        h, w = image.shape[:2]
        x0, y0, x1, y1 = box
        grow = max(8.0, 0.25 * max(x1 - x0, y1 - y0))
        ox0, oy0, ox1, oy1 = x0 - grow, y0 - grow, x1 + grow, y1 + grow
        cols = np.arange(math.floor(ox0), math.ceil(ox1) + 1)
        rows = np.arange(max(0, math.floor(oy0)), min(h, math.ceil(oy1) + 1))
        if wraps:
            keep = cols - cols.min() < w
            cols = cols[keep]
            image_cols = cols % w
        else:
            keep = (cols >= 0) & (cols < w)
            cols, image_cols = cols[keep], cols[keep]
        if cols.size == 0 or rows.size == 0:
            return cls(sun_azimuth_deg=sun_azimuth_deg, sun_elevation_deg=sun_elevation_deg)
        inner_c = (cols >= x0) & (cols <= x1)
        inner_r = (rows >= y0) & (rows <= y1)
        ring = ~(inner_r[:, None] & inner_c[None, :])
        patch = image[np.ix_(rows, image_cols)]
        pixels = patch[ring]
        if pixels.shape[0] < 8:
            return cls(sun_azimuth_deg=sun_azimuth_deg, sun_elevation_deg=sun_elevation_deg)
        median_rgb = np.median(pixels[:, ::-1].astype(np.float64), axis=0) / 255.0
        luminance = float(np.dot(median_rgb, (0.2126, 0.7152, 0.0722)))
        tint = 0.25 + 0.75 * median_rgb
        tint = tint / max(float(tint.max()), 1e-6)
        ambient = np.clip(tint * (0.3 + 0.5 * luminance), 0.0, 2.0)
        return cls(
            ambient_rgb=tuple(float(c) for c in ambient),
            sun_intensity=3.0 * float(np.clip(luminance / 0.45, 0.35, 1.6)),
            sun_azimuth_deg=sun_azimuth_deg,
            sun_elevation_deg=sun_elevation_deg,
        )


# --------------------------------------------------------------------------- result


@dataclass
class Render:
    """One render of an asset (see the module docstring for every convention)."""

    rgba: np.ndarray
    """(h, w, 4) uint8, RGBA order, straight alpha (0 where nothing is drawn)."""
    depth: np.ndarray
    """(h, w) float32 metres along the optical axis (OpenCV z); 0 where nothing is drawn."""
    K: np.ndarray
    """(3, 3) OpenCV intrinsics of the output image."""
    cam_to_asset: np.ndarray
    """(4, 4) OpenCV camera -> asset transform (asset frame: origin at the box centre, metres)."""
    frame: AssetFrame
    box_dims: tuple[float, float, float]
    """(length, width, height) metres of the box this render stands for, along forward/left/up."""
    asset_id: str
    colour: tuple[int, int, int] | str | None
    view: View
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return self.rgba.shape[1], self.rgba.shape[0]

    @property
    def alpha(self) -> np.ndarray:
        """(h, w) float32 coverage 0..1."""
        return self.rgba[..., 3].astype(np.float32) / 255.0

    def range_m(self) -> np.ndarray:
        """(h, w) float32 Euclidean distance from the camera centre (0 where nothing is drawn)."""
        h, w = self.depth.shape
        u = (np.arange(w, dtype=np.float32) - self.K[0, 2]) / self.K[0, 0]
        v = (np.arange(h, dtype=np.float32) - self.K[1, 2]) / self.K[1, 1]
        factor = np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2)
        return (self.depth * factor).astype(np.float32)

    def project(self, points_asset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) asset-frame points -> (N, 2) pixels (OpenCV convention) and (N,) camera z."""
        points = np.asarray(points_asset, dtype=np.float64).reshape(-1, 3)
        asset_to_cam = np.linalg.inv(self.cam_to_asset)
        cam = points @ asset_to_cam[:3, :3].T + asset_to_cam[:3, 3]
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = cam[:, :2] / z[:, None] * np.array([self.K[0, 0], self.K[1, 1]]) + self.K[:2, 2]
        return uv, z

    def box_corners_asset(self) -> np.ndarray:
        """(8, 3) the box's corners in asset coordinates, in ``PartnerBox.corners`` order."""
        return box_corners_in_asset(self.box_dims, self.frame)

    def box_corners_px(self) -> tuple[np.ndarray, np.ndarray]:
        """(8, 2) the box's corners in this render's pixels and (8,) their camera z."""
        return self.project(self.box_corners_asset())


_CORNER_SIGNS = ((1, 1), (1, -1), (-1, -1), (-1, 1))


def box_corners_in_asset(dims: Sequence[float], frame: AssetFrame) -> np.ndarray:
    """(8, 3) corners of an (l, w, h) box centred at the asset origin, in ``PartnerBox`` order.

    Bottom face then top face, each front-left, front-right, rear-right, rear-left.
    """
    half = np.asarray(dims, dtype=np.float64) / 2.0
    signs = np.array([(sx, sy, sz) for sz in (-1, 1) for sx, sy in _CORNER_SIGNS], dtype=np.float64)
    axes = np.stack([frame.forward, frame.left, frame.up])  # rows: forward, left, up
    return (signs * half) @ axes


# --------------------------------------------------------------------------- the persistent scene


@dataclass
class _CachedMesh:
    parent: Any  # pyrender.Node whose pose normalises (recentres, scales) the mesh
    children: list[Any]  # (node, material name)
    meshes: list[Any]
    centre: np.ndarray  # bounds centre in file units
    forward_extent: float  # extent along the asset's forward axis, file units
    extents: np.ndarray  # (3,) along forward, left, up in file units


class _Stage:
    """One pyrender scene for every asset render: cached meshes, a camera and a sun."""

    def __init__(self) -> None:
        self.scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 0.0), ambient_light=(0.45, 0.45, 0.47))
        self.camera = pyrender.IntrinsicsCamera(fx=100.0, fy=100.0, cx=50.0, cy=50.0, znear=0.05, zfar=100.0)
        self.camera_node = self.scene.add(self.camera, pose=np.eye(4))
        self.sun = pyrender.DirectionalLight(color=np.ones(3), intensity=3.0)
        self.sun_node = self.scene.add(self.sun, pose=np.eye(4))
        self.cache: OrderedDict[tuple, _CachedMesh] = OrderedDict()
        self.builds = 0

    def mesh_for(self, bank: AssetBank, entry: AssetEntry, colour_key: Any, colour: Colour) -> _CachedMesh:
        path = bank.mesh_path(entry.id)
        try:
            stamp = path.stat().st_mtime_ns
        except OSError:
            stamp = 0
        key = (str(path), stamp, entry.frame.forward_axis, entry.frame.up_axis, colour_key)
        cached = self.cache.get(key)
        if cached is not None:
            self.cache.move_to_end(key)
            return cached
        scene = bank.mesh(entry.id, colour)  # refuses a colour for a textured (non-recolourable) asset
        cached = self._add(scene, entry.frame)
        self.cache[key] = cached
        self.builds += 1
        while len(self.cache) > MESH_CACHE_SIZE:
            _, old = self.cache.popitem(last=False)
            self.scene.remove_node(old.parent)
        return cached

    def _add(self, scene, frame: AssetFrame) -> _CachedMesh:
        bounds = np.asarray(scene.bounds, dtype=np.float64)
        centre = bounds.mean(axis=0)
        extents = np.ptp(bounds, axis=0)
        pick = [int(np.argmax(np.abs(axis))) for axis in (frame.forward, frame.left, frame.up)]
        parent = pyrender.Node(matrix=np.eye(4))
        self.scene.add_node(parent)
        children, meshes = [], []
        for node_name in scene.graph.nodes_geometry:
            transform, geometry_name = scene.graph[node_name]
            geometry = scene.geometry[geometry_name]
            if not hasattr(geometry, "faces") or len(geometry.faces) == 0:
                continue
            mesh = pyrender.Mesh.from_trimesh(geometry, smooth=False)
            node = pyrender.Node(mesh=mesh, matrix=np.asarray(transform, dtype=np.float64))
            self.scene.add_node(node, parent_node=parent)
            material = getattr(getattr(geometry.visual, "material", None), "name", None) or geometry_name
            children.append((node, str(material)))
            meshes.append(mesh)
        if not meshes:
            self.scene.remove_node(parent)
            raise InputError("asset mesh has no triangles to render")
        return _CachedMesh(
            parent=parent,
            children=children,
            meshes=meshes,
            centre=centre,
            forward_extent=float(extents[pick[0]]),
            extents=np.array([extents[i] for i in pick]),
        )

    def show_only(self, target: _CachedMesh) -> None:
        for cached in self.cache.values():
            visible = cached is target
            for mesh in cached.meshes:
                mesh.is_visible = visible


_stage: _Stage | None = None


def _get_stage() -> _Stage:
    global _stage
    if _stage is None:
        _stage = _Stage()
    return _stage


def clear_mesh_cache() -> None:
    """Drop every cached pyrender mesh (the GL buffers are freed at the next render)."""
    stage = _get_stage()
    with _lock:
        for cached in stage.cache.values():
            stage.scene.remove_node(cached.parent)
        stage.cache.clear()


def mesh_cache_info() -> dict:
    """How many (mesh, colour) pairs are cached and how many were ever built (for tests and logs)."""
    stage = _get_stage()
    return {"cached": len(stage.cache), "builds": stage.builds}


# --------------------------------------------------------------------------- argument checks


def _check_size(size: Any) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
        if (w, h) != tuple(float(v) for v in size):
            raise ValueError
    except (TypeError, ValueError):
        raise InputError(f"render size must be two whole numbers (width, height); got {size!r}") from None
    if not (1 <= w <= MAX_RENDER_SIDE and 1 <= h <= MAX_RENDER_SIDE):
        raise InputError(f"render size {w}x{h}: each side must be in 1..{MAX_RENDER_SIDE} pixels")
    return w, h


def _colour_key(colour: Colour) -> Any:
    if colour is None:
        return None
    if isinstance(colour, NamedColour):
        return tuple(int(c) for c in colour.rgb)
    if isinstance(colour, str):
        name = colour.strip().lower()
        if name.startswith("#"):
            return parse_hex(name)
        return COLOURS.get(name, name)
    try:
        return tuple(int(c) for c in colour)
    except (TypeError, ValueError):
        raise InputError(f"colour must be a name, #rrggbb or three integers 0..255; got {colour!r}") from None


def parse_hex(text: str) -> tuple[int, int, int]:
    """``"#rrggbb"`` -> (r, g, b)."""
    value = text.strip().lstrip("#")
    if len(value) != 6 or any(c not in "0123456789abcdefABCDEF" for c in value):
        raise InputError(f"colour {text!r} is not #rrggbb (six hex digits)")
    return int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16)


def _bank_colour(colour: Colour) -> Any:
    """The colour in a form ``AssetBank.mesh`` accepts (a known name, RGB ints or a NamedColour)."""
    if colour is None or isinstance(colour, NamedColour):
        return colour
    if isinstance(colour, str):
        name = colour.strip().lower()
        return parse_hex(name) if name.startswith("#") else name
    return _colour_key(colour)


def _check_dims(dims: Any, entry: AssetEntry) -> tuple[float, float, float]:
    if dims is None:
        return float(entry.length_m), float(entry.width_m), float(entry.height_m)
    try:
        values = tuple(float(v) for v in dims)
    except (TypeError, ValueError):
        raise InputError(
            f"dims must be three numbers (length, width, height) in metres; got {dims!r}"
        ) from None
    if len(values) != 3 or not all(math.isfinite(v) and 0.1 <= v <= 40.0 for v in values):
        raise InputError(f"dims {dims!r}: give three lengths in metres, each in 0.1..40")
    return values  # type: ignore[return-value]


def _look_rotation(z_axis: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    z = z_axis / np.linalg.norm(z_axis)
    helper = up_hint if abs(float(np.dot(up_hint, z))) < 0.95 else np.roll(up_hint, 1)
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def default_focal(size: tuple[int, int], view: View, dims: Sequence[float]) -> float:
    """The focal (px) that fits the bounding sphere of an (l, w, h) box into ``size`` with a 10 % margin."""
    radius = 0.5 * float(np.linalg.norm(np.asarray(dims, dtype=np.float64)))
    half = 0.5 * min(size) * SPHERE_MARGIN
    if view.distance_m <= radius * 1.001:
        return half  # inside the sphere: 90 degrees across the shorter side
    return half / math.tan(math.asin(radius / view.distance_m))


# --------------------------------------------------------------------------- rendering


def _downsample(rgba: np.ndarray, depth: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """Area-average premultiplied colour and alpha; nearest surface for depth; straight alpha out.

    pyrender's multisample resolve averages the background's (0, 0, 0, 0) into edge pixels, so its
    colours are premultiplied by coverage; they are divided by alpha where 0 < alpha < 1.
    """
    rgba = np.ascontiguousarray(rgba)
    if factor > 1:
        h, w = rgba.shape[0] // factor, rgba.shape[1] // factor
        rgba = cv2.resize(rgba, (w, h), interpolation=cv2.INTER_AREA)
        hit = np.where(depth > 0, depth, np.float32(np.inf))
        nearest = hit[0::factor, 0::factor].copy()
        for dy in range(factor):
            for dx in range(factor):
                if dx or dy:
                    np.minimum(nearest, hit[dy::factor, dx::factor], out=nearest)
        depth = np.where(np.isfinite(nearest), nearest, np.float32(0.0))
    out = rgba.copy()
    alpha = rgba[..., 3]
    edge = (alpha > 0) & (alpha < 255)
    if edge.any():
        a = alpha[edge].astype(np.float32)[:, None] / 255.0
        out[..., :3][edge] = np.clip(rgba[..., :3][edge].astype(np.float32) / a + 0.5, 0, 255).astype(
            np.uint8
        )
    out[alpha == 0, :3] = 0
    return out, depth.astype(np.float32, copy=False)


def _prepare(
    bank: AssetBank,
    asset_id: str,
    view: View | dict,
    size: Any,
    colour: Colour,
    focal_px: float | None,
    pixels_per_metre: float | None,
    dims: Any,
    supersample: int,
    principal_point: Any = None,
) -> tuple:
    if not isinstance(bank, AssetBank):
        raise InputError(f"bank must be an AssetBank; got {type(bank).__name__}")
    entry = bank.get(asset_id)
    view = View.parse(view)
    w, h = _check_size(size)
    if not isinstance(supersample, int) or not 1 <= supersample <= 4:
        raise InputError(f"supersample must be 1, 2, 3 or 4; got {supersample!r}")
    supersample = max(1, min(supersample, MAX_GL_SIDE // max(w, h)))
    if colour is not None and not entry.recolourable:
        raise InputError(
            f"colour: asset {asset_id!r} cannot be recoloured (its colours come from a texture); "
            "render it without a colour or pick a recolourable asset"
        )
    box_dims = _check_dims(dims, entry)
    if focal_px is not None:
        try:
            focal = float(focal_px)
        except (TypeError, ValueError):
            raise InputError(f"focal_px must be a number of pixels; got {focal_px!r}") from None
        if not (math.isfinite(focal) and focal > 0):
            raise InputError(f"focal_px = {focal_px!r} must be a positive finite number of pixels")
    elif pixels_per_metre is not None:
        ppm = float(pixels_per_metre)
        if not (math.isfinite(ppm) and ppm > 0):
            raise InputError(f"pixels_per_metre = {pixels_per_metre!r} must be positive and finite")
        focal = ppm * view.distance_m
    else:
        focal = default_focal((w, h), view, box_dims)
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    if principal_point is not None:
        try:
            cx, cy = (float(v) for v in principal_point)
        except (TypeError, ValueError):
            raise InputError(
                f"principal_point must be two numbers (cx, cy); got {principal_point!r}"
            ) from None
        if not (math.isfinite(cx) and math.isfinite(cy)):
            raise InputError(f"principal_point {principal_point!r} must be finite")
    K = np.array([[focal, 0.0, cx], [0.0, focal, cy], [0.0, 0.0, 1.0]])
    return entry, view, (w, h), supersample, box_dims, K


def _draw(
    stage: _Stage,
    cached: _CachedMesh,
    entry: AssetEntry,
    view: View,
    size: tuple[int, int],
    supersample: int,
    box_dims: tuple[float, float, float],
    K: np.ndarray,
    lighting: Lighting,
    flags: int,
    seg_node_map: dict | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose everything and render at ``supersample`` x size; returns colour, depth, camera->asset (GL)."""
    scale = box_dims[0] / max(cached.forward_extent, 1e-9)
    normalise = np.eye(4)
    normalise[:3, :3] *= scale
    normalise[:3, 3] = -scale * cached.centre
    stage.show_only(cached)
    stage.scene.set_pose(cached.parent, normalise)

    pose_gl = view_camera_pose(view, entry.frame)
    radius = 0.5 * float(np.linalg.norm(cached.extents * scale))
    znear = max(0.02, view.distance_m - 1.5 * radius) if view.distance_m > 1.5 * radius else 0.02
    zfar = view.distance_m + 2.0 * radius + 1.0
    s = supersample
    cam = stage.camera
    cam.fx, cam.fy = K[0, 0] * s, K[1, 1] * s
    # Supersampled OpenCV pixel centres: x_s = s * x + (s - 1) / 2; then +0.5 for OpenGL's convention.
    cam.cx, cam.cy = K[0, 2] * s + (s - 1) / 2.0 + 0.5, K[1, 2] * s + (s - 1) / 2.0 + 0.5
    cam.znear, cam.zfar = znear, zfar
    stage.scene.set_pose(stage.camera_node, pose_gl)

    frame = entry.frame
    azimuth = lighting.sun_azimuth_deg if lighting.sun_azimuth_deg is not None else view.azimuth_deg + 35.0
    az, el = math.radians(azimuth), math.radians(lighting.sun_elevation_deg)
    to_sun = (
        math.cos(el) * math.cos(az) * frame.forward
        + math.cos(el) * math.sin(az) * frame.left
        + math.sin(el) * frame.up
    )
    sun_pose = np.eye(4)
    sun_pose[:3, :3] = _look_rotation(to_sun, frame.up)
    stage.scene.set_pose(stage.sun_node, sun_pose)
    stage.sun.color = np.asarray(lighting.sun_rgb, dtype=np.float64)
    stage.sun.intensity = lighting.sun_intensity
    stage.scene.ambient_light = np.asarray(lighting.ambient_rgb, dtype=np.float64)

    renderer = get_renderer(size[0] * s, size[1] * s)
    colour, depth = renderer.render(stage.scene, flags=flags, seg_node_map=seg_node_map)
    return np.asarray(colour), np.asarray(depth, dtype=np.float32), pose_gl


def render_asset(
    bank: AssetBank,
    asset_id: str,
    view: View | dict,
    size: tuple[int, int],
    colour: Colour = None,
    focal_px: float | None = None,
    lighting: Lighting | dict | None = None,
    *,
    pixels_per_metre: float | None = None,
    dims: Sequence[float] | None = None,
    supersample: int = SUPERSAMPLE,
    principal_point: Sequence[float] | None = None,
) -> Render:
    """Render ``asset_id`` seen from ``view`` at ``size`` = (width, height) pixels.

    ``colour``: a colour name, ``#rrggbb``, RGB 0..255 or a ``NamedColour``; it replaces the
    paint material through the bank (:meth:`AssetBank.mesh`), and an asset that is not
    recolourable (textured) refuses with an ``InputError``. ``focal_px`` / ``pixels_per_metre``
    / neither choose the focal (module docstring); ``dims`` (l, w, h) metres scale the mesh to a
    partner's own length instead of the manifest's. ``principal_point`` (cx, cy) moves the
    optical axis off the image centre: a crop of a larger centred render (what
    :func:`chatstitch.rendering.composite.render_partner` uses to draw only what the panorama
    shows). Errors are one-line ``InputError``.
    """
    start = time.perf_counter()
    entry, view, wh, s, box_dims, K = _prepare(
        bank, asset_id, view, size, colour, focal_px, pixels_per_metre, dims, supersample, principal_point
    )
    light = Lighting.parse(lighting)
    with _lock:
        stage = _get_stage()
        cached = stage.mesh_for(bank, entry, _colour_key(colour), _bank_colour(colour))
        rgba, depth, pose_gl = _draw(
            stage, cached, entry, view, wh, s, box_dims, K, light, pyrender.RenderFlags.RGBA
        )
    rgba, depth = _downsample(rgba, depth, s)
    return Render(
        rgba=rgba,
        depth=depth,
        K=K,
        cam_to_asset=pose_gl @ CV_TO_GL,
        frame=entry.frame,
        box_dims=box_dims,
        asset_id=entry.id,
        colour=_colour_key(colour),
        view=view,
        seconds=time.perf_counter() - start,
        extra={"supersample": s},
    )


def material_masks(
    bank: AssetBank,
    asset_id: str,
    view: View | dict,
    size: tuple[int, int],
    focal_px: float | None = None,
    *,
    pixels_per_metre: float | None = None,
    dims: Sequence[float] | None = None,
) -> dict[str, np.ndarray]:
    """Per material name, the (h, w) bool pixels it covers in the same framing as :func:`render_asset`.

    An exact (not anti-aliased) segmentation pass: lets tests and tools tell paint from glass.
    """
    entry, view, wh, _, box_dims, K = _prepare(
        bank, asset_id, view, size, None, focal_px, pixels_per_metre, dims, 1
    )
    with _lock:
        stage = _get_stage()
        cached = stage.mesh_for(bank, entry, None, None)
        names = sorted({name for _, name in cached.children})
        codes = {name: i + 1 for i, name in enumerate(names)}
        seg_map = {node: (0, 0, codes[name]) for node, name in cached.children}
        seg, _, _ = _draw(
            stage, cached, entry, view, wh, 1, box_dims, K, Lighting(), pyrender.RenderFlags.SEG, seg_map
        )
    # The segmentation pass is multisampled too: keep only pixels whose code is exact and whole.
    code = seg[..., 2].astype(np.int32)
    clean = (seg[..., 0] == 0) & (seg[..., 1] == 0)
    return {name: clean & (code == value) for name, value in codes.items()}


def save_rgba_png(path: str | os.PathLike, render: Render) -> None:
    """Write a render as a 4-channel PNG (cv2 wants BGRA)."""
    bgra = cv2.cvtColor(render.rgba, cv2.COLOR_RGBA2BGRA)
    if not cv2.imwrite(str(path), bgra):
        raise InputError(f"{path}: could not write the image (use a .png name)")

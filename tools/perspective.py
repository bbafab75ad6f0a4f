"""Perspective measurement: a partner's 3D box, seen in the panorama.

The 8 corners and 12 edges of the box go through ``Panorama.project`` (so they follow the very
warp that built the panorama); edges are sampled densely, so on a cylinder they come out curved,
and NaN where they leave every camera. The result also has the enclosing 2D box, the apparent
scale in pixels per metre at the partner's range, and which corners the box itself hides from
the camera that sees it (its back faces) or that no camera sees at all. The partner's mark is the
box centre, moved to the nearest pixel its camera shows when parallax hides the centre in a seam
(``Panorama.project(..., snap_to_shown=True)``); the box itself keeps the unmoved geometry.

On a panorama that wraps around (a closed 360-degree ring) every u is unwrapped next to the box
centre's, so a box across the seam comes out whole: its u values may be negative or exceed the
width, and drawing code wraps them back.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from chatstitch.errors import InputError
from chatstitch.stitching.panorama import Panorama

EDGE_SAMPLES = 24
# Face samples per side: when the box is cut by the field of view (a truck alongside the ego),
# its corners fall outside and only points on its faces still bound what the viewer sees.
FACE_SAMPLES = 9
# Corner order: bottom face then top face, each (front-left, front-right, rear-right, rear-left).
_SIGNS = np.array([(1, 1), (1, -1), (-1, -1), (-1, 1)], dtype=np.float64)
EDGES = (
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),  # bottom
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),  # top
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),  # verticals
)
# Faces as corner indices with their outward normal in the box frame (x forward, y left, z up).
FACES = (
    ((0, 1, 5, 4), (1.0, 0.0, 0.0)),  # front
    ((2, 3, 7, 6), (-1.0, 0.0, 0.0)),  # rear
    ((3, 0, 4, 7), (0.0, 1.0, 0.0)),  # left
    ((1, 2, 6, 5), (0.0, -1.0, 0.0)),  # right
    ((0, 1, 2, 3), (0.0, 0.0, -1.0)),  # bottom
    ((4, 5, 6, 7), (0.0, 0.0, 1.0)),  # top
)


class PartnerBox(BaseModel):
    """A partner's 3D box in the ego frame: centre of the box (metres), size, yaw CCW from ego x."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    center: tuple[float, float, float]
    length_m: float = Field(gt=0, le=30)
    width_m: float = Field(gt=0, le=10)
    height_m: float = Field(gt=0, le=10)
    yaw_deg: float = 0.0

    def rotation(self) -> np.ndarray:
        """(3, 3) box frame -> ego frame."""
        yaw = math.radians(self.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def corners(self) -> np.ndarray:
        """(8, 3) ego-frame corners in the module's corner order."""
        half = np.array([self.length_m, self.width_m, self.height_m]) / 2
        local = np.array([[sx * half[0], sy * half[1], sz * half[2]] for sz in (-1, 1) for sx, sy in _SIGNS])
        return local @ self.rotation().T + np.asarray(self.center)


class BoxProjection(BaseModel):
    """A box in panorama pixels. Arrays are lists for JSON; NaN marks what no camera sees."""

    model_config = ConfigDict(arbitrary_types_allowed=True)

    visible: bool
    approximate: bool
    camera: int = Field(description="index of the camera that shows the box centre, -1 if none")
    center_pixel: tuple[float, float] | None = Field(
        description="where the centre camera's warp puts the box centre (the box's own geometry)"
    )
    mark_pixel: tuple[float, float] | None = Field(
        description="where to mark the partner: the centre, or, when parallax hides it in a seam, "
        "the nearest pixel its camera shows"
    )
    mark_shift_px: float | None = Field(description="distance from center_pixel to mark_pixel")
    corners: list[tuple[float, float]]
    corner_hidden: list[bool] = Field(description="hidden by the box itself (on its far side)")
    corner_outside: list[bool] = Field(description="seen by no camera")
    edges: list[list[tuple[float, float]]] = Field(description=f"12 polylines of {EDGE_SAMPLES} points")
    edge_hidden: list[bool]
    bbox: tuple[float, float, float, float] | None = Field(
        description="x0, y0, x1, y1 of all visible samples"
    )
    distance_m: float
    pixels_per_metre: float | None
    wraps: bool = False


def _camera_centre(panorama: Panorama, index: int) -> np.ndarray:
    rig = panorama.rig
    if rig is not None and rig.has_extrinsics and index >= 0:
        return rig.ordered[index].extrinsics[:3, 3]
    return np.zeros(3)


def _front_facing(box: PartnerBox, viewer: np.ndarray) -> list[bool]:
    corners = box.corners()
    rotation = box.rotation()
    facing = []
    for indices, normal in FACES:
        centre = corners[list(indices)].mean(axis=0)
        facing.append(float(np.dot(viewer - centre, rotation @ np.asarray(normal))) > 0)
    return facing


def _face_points(corners: np.ndarray) -> np.ndarray:
    """(6 * FACE_SAMPLES**2, 3) points on a grid over each face of the box."""
    t = np.linspace(0.0, 1.0, FACE_SAMPLES)
    a, b = (g.ravel()[:, None] for g in np.meshgrid(t, t))
    faces = []
    for (first, second, _, last), _normal in FACES:
        origin = corners[first]
        side_1, side_2 = corners[second] - origin, corners[last] - origin
        faces.append(origin + a * side_1 + b * side_2)
    return np.concatenate(faces)


def _unwrap(u: np.ndarray, reference: float, width: int) -> np.ndarray:
    return u + width * np.round((reference - u) / width)


def project_box(panorama: Panorama, box: PartnerBox | dict) -> BoxProjection:
    """Project a partner's box onto the panorama (corners, edges, 2D box, scale, hidden corners)."""
    if isinstance(box, dict):
        try:
            box = PartnerBox.model_validate(box)
        except Exception as error:  # pydantic's message names the field
            raise InputError(f"partner box: {error}") from None
    corners = box.corners()
    t = np.linspace(0.0, 1.0, EDGE_SAMPLES)[:, None]
    edge_points = np.concatenate([corners[a] * (1 - t) + corners[b] * t for a, b in EDGES])
    centre = np.asarray(box.center, dtype=np.float64)
    first = panorama.project(centre[None], snap_to_shown=True)
    camera = int(first.camera[0])
    viewer = _camera_centre(panorama, camera if camera >= 0 else len(panorama.names) // 2)
    # The lateral probe: 1 m across the viewing ray, for the apparent scale at this range.
    ray = (centre - viewer)[:2]
    ray = ray / max(float(np.linalg.norm(ray)), 1e-9)
    lateral = centre + np.array([-ray[1], ray[0], 0.0])
    points = np.concatenate([centre[None], lateral[None], corners, edge_points, _face_points(corners)])
    result = panorama.project(points)
    pixels = result.pixels.copy()
    width = panorama.size[1]
    if panorama.wraps and result.visible[0]:
        pixels[:, 0] = _unwrap(pixels[:, 0], pixels[0, 0], width)
    facing = _front_facing(box, viewer)
    corner_hidden = [
        not any(facing[f] for f, (indices, _) in enumerate(FACES) if c in indices) for c in range(8)
    ]
    edge_hidden = [
        not any(facing[f] for f, (indices, _) in enumerate(FACES) if a in indices and b in indices)
        for a, b in EDGES
    ]
    corner_px = pixels[2:10]
    edges_px = pixels[10 : 10 + len(EDGES) * EDGE_SAMPLES].reshape(len(EDGES), EDGE_SAMPLES, 2)
    seen = np.isfinite(pixels[2:, 0])
    bbox = None
    if seen.any():
        visible_px = pixels[2:][seen]
        bbox = (*visible_px.min(axis=0).tolist(), *visible_px.max(axis=0).tolist())
        bbox = (bbox[0], bbox[1], bbox[2], bbox[3])
    mark = None
    if first.visible[0] and result.visible[0]:
        mark = first.pixels[0].copy()
        if panorama.wraps:
            mark[0] = _unwrap(mark[:1], pixels[0, 0], width)[0]
    scale = None
    if result.visible[0] and result.visible[1]:
        scale = float(np.linalg.norm(pixels[1] - pixels[0]))
    return BoxProjection(
        visible=bool(seen.any()),
        approximate=result.approximate,
        camera=camera,
        center_pixel=tuple(pixels[0].tolist()) if result.visible[0] else None,
        mark_pixel=None if mark is None else (float(mark[0]), float(mark[1])),
        mark_shift_px=None if mark is None else float(np.hypot(*(mark - pixels[0]))),
        corners=[tuple(p) for p in corner_px.tolist()],
        corner_hidden=corner_hidden,
        corner_outside=[not bool(v) for v in result.visible[2:10]],
        edges=[[tuple(p) for p in edge.tolist()] for edge in edges_px],
        edge_hidden=edge_hidden,
        bbox=bbox,
        distance_m=float(np.linalg.norm(centre - viewer)),
        pixels_per_metre=scale,
        wraps=panorama.wraps,
    )

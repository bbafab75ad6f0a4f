"""Procedurally built, deterministic low-poly vehicles for the bundled asset bank.

Each vehicle is a handful of explicit prisms (a side profile extruded across the width, with
bevelled side edges), boxes and wheel cylinders; no random numbers, no convex hulls, so a rebuild
gives the same vertices, faces and GLB bytes. Parts are grouped by material, one mesh per group,
and every group's colour is the base colour of a named glTF material:

- ``paint``: the body colour; the renderer recolours a vehicle by changing this material's
  ``baseColorFactor`` (see :func:`chatstitch.asset_bank.bank.recolour`);
- ``glass`` (dark, slightly transparent-looking), ``trim`` (bumpers, black plastic),
  ``tyre``, ``rim``, ``light`` (head lamps), ``taillight`` (red), ``cargo`` (a truck's box).

Mesh convention (the glTF one): +y is up and the vehicle's front faces +z, so its left is +x
(``AssetFrame(forward_axis="+z", up_axis="+y")``); metres; the origin is the centre of the
vehicle's bounding box. ``build_procedural_assets(out_dir)`` writes ``<id>.glb`` for every
vehicle in :data:`PROCEDURAL_VEHICLES`; the bundled ``meshes/*.glb`` are exactly its output
(``python -m chatstitch.asset_bank.procedural`` rebuilds them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from chatstitch.asset_bank.manifest import COLOURS

PAINT = "paint"
"""Name of the material group (and of its mesh) that carries the recolourable body colour."""

# RGBA 0..255 of every material; paint is each vehicle's default colour.
_MATERIAL_RGBA = {
    "glass": (28, 36, 46, 255),
    "trim": (32, 32, 34, 255),
    "tyre": (18, 18, 18, 255),
    "rim": (170, 172, 176, 255),
    "light": (240, 236, 210, 255),
    "taillight": (190, 20, 20, 255),
    "cargo": (232, 232, 228, 255),
}
_MATERIAL_PBR = {  # metallic, roughness
    PAINT: (0.3, 0.45),
    "glass": (0.0, 0.1),
    "trim": (0.0, 0.8),
    "tyre": (0.0, 0.9),
    "rim": (0.8, 0.35),
    "light": (0.0, 0.2),
    "taillight": (0.0, 0.3),
    "cargo": (0.0, 0.6),
}
_GROUP_ORDER = (PAINT, "cargo", "glass", "trim", "tyre", "rim", "light", "taillight")

# Vehicle coordinates while building: (f, l, u) = forward, left, up; ground at u = 0, the
# middle of the length at f = 0. Exported as (x, y, z) = (l, u, f): a cyclic permutation, so a
# proper rotation that keeps face winding.
_FLU_TO_XYZ = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def _signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _check_convex(points: np.ndarray) -> None:
    edges = np.roll(points, -1, axis=0) - points
    cross = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    if not (np.all(cross > 1e-12) or np.all(cross < -1e-12)):
        raise ValueError(f"profile is not strictly convex: {points.tolist()}")


def bevelled_prism(profile: Sequence[tuple[float, float]], width: float, bevel: float) -> trimesh.Trimesh:
    """A convex side profile ``[(f, u), ...]`` extruded along ``l`` over ``[-width/2, width/2]``.

    The two side faces are the profile moved ``bevel`` metres towards its centroid, joined to the
    full profile at ``l = +-(width/2 - bevel)``: bevelled side edges. Vertices are in (f, l, u);
    faces point outwards.
    """
    pts = np.asarray(profile, dtype=np.float64)
    _check_convex(pts)
    if _signed_area(pts) < 0:  # counter-clockwise in (f, u)
        pts = pts[::-1]
    centroid = pts.mean(axis=0)
    offset = pts - centroid
    inset = pts - bevel * offset / np.linalg.norm(offset, axis=1, keepdims=True)
    half = width / 2.0
    slices = [(-half, inset), (-half + bevel, pts), (half - bevel, pts), (half, inset)]
    n = len(pts)
    vertices = np.concatenate([np.column_stack([p[:, 0], np.full(n, y), p[:, 1]]) for y, p in slices])
    faces = []
    for s in range(3):
        a, b = s * n, (s + 1) * n
        for j in range(n):
            k = (j + 1) % n
            faces.append((a + j, a + k, b + k))
            faces.append((a + j, b + k, b + j))
    last = 3 * n
    for j in range(1, n - 1):  # caps, fan triangulation of a convex polygon
        faces.append((0, j + 1, j))
        faces.append((last, last + j, last + j + 1))
    mesh = trimesh.Trimesh(vertices, np.asarray(faces, dtype=np.int64), process=False)
    if mesh.volume < 0:  # the (f, l, u) axes are right-handed, but keep it robust
        mesh.invert()
    return mesh


def box(f: tuple[float, float], left: tuple[float, float], u: tuple[float, float]) -> trimesh.Trimesh:
    """An axis-aligned box spanning the given (min, max) ranges of f, l (``left``) and u."""
    lo = np.array([f[0], left[0], u[0]])
    hi = np.array([f[1], left[1], u[1]])
    mesh = trimesh.creation.box(extents=hi - lo)
    mesh.apply_translation((lo + hi) / 2.0)
    return mesh


def wheel_cylinder(f: float, l_in: float, l_out: float, u: float, radius: float) -> trimesh.Trimesh:
    """A cylinder with its axis along ``l`` from ``l_in`` to ``l_out``, centred at (f, ., u)."""
    mesh = trimesh.creation.cylinder(radius=radius, height=abs(l_out - l_in), sections=20)
    # trimesh's cylinder runs along its z (here: u); turn it about f so that it runs along l.
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2.0, [1.0, 0.0, 0.0]))
    mesh.apply_translation([f, (l_in + l_out) / 2.0, u])
    return mesh


@dataclass(frozen=True)
class VehicleSpec:
    """One procedural vehicle: its id, overall size (m), default colour name and how to build its parts."""

    asset_id: str
    length_m: float
    width_m: float
    height_m: float
    paint: str
    parts: Callable[[VehicleSpec], dict[str, list[trimesh.Trimesh]]]

    @property
    def paint_rgb(self) -> tuple[int, int, int]:
        """RGB 0..255 of the default paint colour (a name of ``COLOURS``)."""
        return COLOURS[self.paint]


def _wheels(
    parts: dict[str, list[trimesh.Trimesh]],
    width: float,
    axles_f: Sequence[float],
    radius: float,
    tyre_width: float,
) -> None:
    half = width / 2.0
    for f in axles_f:
        for side in (1.0, -1.0):
            outer = side * (half - 0.004)
            inner = side * (half - 0.004 - tyre_width)
            parts["tyre"].append(wheel_cylinder(f, inner, outer, radius, radius))
            rim_inner = side * (half - 0.004 - tyre_width + 0.02)
            parts["rim"].append(wheel_cylinder(f, rim_inner, side * half, radius, radius * 0.58))


def _lamps(parts, spec: VehicleSpec, front_u: tuple[float, float], rear_u: tuple[float, float], inset=0.1):
    """Head lamps on the front face, tail lamps on the rear face (near the corners)."""
    half_l, half_w = spec.length_m / 2.0, spec.width_m / 2.0
    for side in (1.0, -1.0):
        l_range = tuple(sorted((side * (half_w - inset), side * (half_w - inset - 0.3))))
        parts["light"].append(box((half_l - 0.06, half_l - 0.005), l_range, front_u))
        parts["taillight"].append(box((-half_l + 0.005, -half_l + 0.06), l_range, rear_u))


def _bumpers(parts, spec: VehicleSpec, u: tuple[float, float], depth: float = 0.1) -> None:
    half_l, half_w = spec.length_m / 2.0, spec.width_m / 2.0
    l_range = (-half_w + 0.06, half_w - 0.06)
    parts["trim"].append(box((half_l - depth, half_l), l_range, u))
    parts["trim"].append(box((-half_l, -half_l + depth), l_range, u))


def _new_parts() -> dict[str, list[trimesh.Trimesh]]:
    return {name: [] for name in _GROUP_ORDER}


def _car(spec: VehicleSpec, lower, glass, roof, axles_f, wheel_r, lamp_front, lamp_rear, bumper_u):
    parts = _new_parts()
    body_w = spec.width_m - 0.03
    parts[PAINT].append(bevelled_prism(lower, body_w, 0.08))
    parts["glass"].append(bevelled_prism(glass, body_w - 0.06, 0.16))
    parts[PAINT].append(bevelled_prism(roof, body_w - 0.38, 0.04))
    _wheels(parts, spec.width_m, axles_f, wheel_r, 0.22)
    _lamps(parts, spec, lamp_front, lamp_rear)
    _bumpers(parts, spec, bumper_u)
    return parts


def _sedan(spec: VehicleSpec):
    h = spec.length_m / 2.0  # 2.35
    lower = [(-h, 0.26), (h, 0.26), (h, 0.60), (h - 0.22, 0.80), (1.15, 0.93), (-1.6, 0.99), (-h + 0.1, 0.97),
             (-h, 0.80)]  # fmt: skip
    glass = [(1.20, 0.90), (0.22, 1.39), (-0.80, 1.39), (-1.62, 0.92), (-1.62, 0.90)]
    roof = [(0.30, 1.37), (0.20, 1.45), (-0.80, 1.45), (-0.92, 1.37)]
    return _car(spec, lower, glass, roof, (1.42, -1.40), 0.32, (0.58, 0.68), (0.78, 0.90), (0.26, 0.48))


def _hatchback(spec: VehicleSpec):
    h = spec.length_m / 2.0  # 2.0
    lower = [(-h, 0.27), (h, 0.27), (h, 0.60), (h - 0.25, 0.80), (0.9, 0.94), (-1.5, 1.0), (-h, 0.96)]
    glass = [(0.95, 0.90), (0.05, 1.40), (-1.45, 1.40), (-h + 0.06, 1.0), (-h + 0.06, 0.92)]
    roof = [(0.12, 1.40), (0.04, 1.48), (-1.52, 1.48), (-1.56, 1.40)]
    return _car(spec, lower, glass, roof, (1.25, -1.22), 0.31, (0.60, 0.70), (0.80, 0.94), (0.27, 0.48))


def _suv(spec: VehicleSpec):
    h = spec.length_m / 2.0  # 2.35
    lower = [(-h, 0.36), (h, 0.36), (h, 0.78), (h - 0.2, 1.0), (1.3, 1.08), (-h + 0.05, 1.10), (-h, 1.0)]
    glass = [(1.36, 1.04), (0.62, 1.66), (-h + 0.10, 1.66), (-h + 0.05, 1.08), (-h + 0.05, 1.05)]
    roof = [(0.70, 1.64), (0.62, 1.75), (-h + 0.12, 1.75), (-h + 0.08, 1.64)]
    return _car(spec, lower, glass, roof, (1.45, -1.42), 0.38, (0.78, 0.90), (0.96, 1.08), (0.36, 0.62))


def _van(spec: VehicleSpec):
    h = spec.length_m / 2.0  # 2.5
    lower = [(-h, 0.30), (h, 0.30), (h, 0.70), (h - 0.35, 1.0), (-h + 0.04, 1.06), (-h, 1.0)]
    glass = [(h - 0.40, 0.98), (1.55, 1.86), (-h + 0.08, 1.86), (-h + 0.04, 1.04), (-h + 0.04, 0.99)]
    roof = [(1.62, 1.84), (1.50, 1.95), (-h + 0.10, 1.95), (-h + 0.06, 1.84)]
    parts = _car(spec, lower, glass, roof, (1.75, -1.65), 0.34, (0.66, 0.78), (0.82, 0.98), (0.30, 0.52))
    # closed panel sides behind the front doors: paint over the side glass
    half_w = (spec.width_m - 0.03) / 2.0
    parts[PAINT].append(box((-h + 0.25, 0.9), (-half_w + 0.02, half_w - 0.02), (1.06, 1.70)))
    return parts


def _pickup(spec: VehicleSpec):
    h = spec.length_m / 2.0  # 2.65
    body_w = spec.width_m - 0.03
    parts = _new_parts()
    lower = [(-h, 0.42), (h, 0.42), (h, 0.82), (h - 0.2, 1.05), (1.4, 1.12), (-h + 0.04, 1.14), (-h, 1.08)]
    parts[PAINT].append(bevelled_prism(lower, body_w, 0.06))
    cab_rear = -0.25
    glass = [(1.42, 1.10), (0.78, 1.70), (cab_rear + 0.04, 1.70), (cab_rear, 1.10)]
    parts["glass"].append(bevelled_prism(glass, body_w - 0.08, 0.14))
    roof = [(0.86, 1.68), (0.78, 1.80), (cab_rear + 0.06, 1.80), (cab_rear + 0.02, 1.68)]
    parts[PAINT].append(bevelled_prism(roof, body_w - 0.38, 0.04))
    # the bed: side walls, front wall and tailgate on top of the lower body
    wall, top = 0.06, 1.42
    half = body_w / 2.0 - 0.03
    bed_f = (-h + 0.02, cab_rear - 0.05)
    parts[PAINT].append(box(bed_f, (half - wall, half), (1.1, top)))
    parts[PAINT].append(box(bed_f, (-half, -half + wall), (1.1, top)))
    parts[PAINT].append(box((bed_f[1] - wall, bed_f[1]), (-half, half), (1.1, top)))
    parts[PAINT].append(box((bed_f[0], bed_f[0] + wall), (-half, half), (1.1, top)))
    parts["trim"].append(box((bed_f[0] + wall, bed_f[1] - wall), (-half + wall, half - wall), (1.12, 1.16)))
    _wheels(parts, spec.width_m, (1.65, -1.55), 0.40, 0.26)
    _lamps(parts, spec, (0.86, 0.98), (1.10, 1.34), inset=0.06)
    _bumpers(parts, spec, (0.40, 0.62))
    return parts


def _truck(spec: VehicleSpec):
    """A box truck: a painted cab in front of a white cargo box."""
    h = spec.length_m / 2.0  # 3.75
    w = spec.width_m  # 2.45
    parts = _new_parts()
    cab_rear = h - 1.9
    chassis = [(-h + 0.1, 0.55), (h - 0.05, 0.55), (h - 0.05, 0.85), (-h + 0.1, 0.85)]
    parts["trim"].append(bevelled_prism(chassis, w - 0.5, 0.02))
    cab = [(cab_rear, 0.6), (h, 0.6), (h, 1.55), (h - 0.12, 1.75), (cab_rear, 1.78)]
    parts[PAINT].append(bevelled_prism(cab, w - 0.12, 0.08))
    glass = [(cab_rear + 0.2, 1.70), (h - 0.14, 1.70), (h - 0.34, 2.60), (cab_rear + 0.2, 2.60)]
    parts["glass"].append(bevelled_prism(glass, w - 0.16, 0.12))
    roof = [(cab_rear, 2.55), (h - 0.32, 2.55), (h - 0.36, 2.72), (cab_rear, 2.72)]
    parts[PAINT].append(bevelled_prism(roof, w - 0.2, 0.05))
    cargo = [(-h, 0.90), (cab_rear - 0.08, 0.90), (cab_rear - 0.08, spec.height_m), (-h, spec.height_m)]
    parts["cargo"].append(bevelled_prism(cargo, w, 0.04))
    _wheels(parts, w - 0.1, (h - 1.1, -h + 1.45, -h + 2.5), 0.50, 0.32)
    _lamps(parts, spec, (0.95, 1.12), (1.0, 1.2), inset=0.12)
    parts["trim"].append(box((h - 0.14, h), (-w / 2 + 0.1, w / 2 - 0.1), (0.5, 0.78)))
    return parts


def _bus(spec: VehicleSpec):
    h = spec.length_m / 2.0  # 6.0
    w = spec.width_m  # 2.55
    parts = _new_parts()
    lower = [(-h, 0.32), (h, 0.32), (h, 1.15), (h - 0.04, 1.25), (-h + 0.04, 1.25), (-h, 1.15)]
    parts[PAINT].append(bevelled_prism(lower, w, 0.08))
    glass = [(-h + 0.04, 1.20), (h - 0.04, 1.20), (h - 0.1, 2.72), (-h + 0.08, 2.72)]
    parts["glass"].append(bevelled_prism(glass, w - 0.06, 0.06))
    roof = [(-h + 0.06, 2.70), (h - 0.1, 2.70), (h - 0.3, spec.height_m), (-h + 0.2, spec.height_m)]
    parts[PAINT].append(bevelled_prism(roof, w - 0.06, 0.12))
    # window pillars along both sides
    for f in np.linspace(-h + 1.0, h - 2.0, 8):
        for side in (1.0, -1.0):
            l_range = tuple(sorted((side * (w / 2 - 0.02), side * (w / 2 - 0.1))))
            parts[PAINT].append(box((f - 0.08, f + 0.08), l_range, (1.24, 2.7)))
    _wheels(parts, w - 0.04, (h - 2.6, -h + 3.0), 0.50, 0.30)
    _lamps(parts, spec, (0.55, 0.72), (0.6, 1.0), inset=0.1)
    _bumpers(parts, spec, (0.30, 0.55), depth=0.12)
    return parts


PROCEDURAL_VEHICLES: tuple[VehicleSpec, ...] = (
    VehicleSpec("sedan", 4.7, 1.8, 1.45, "silver", _sedan),
    VehicleSpec("hatchback", 4.0, 1.75, 1.48, "red", _hatchback),
    VehicleSpec("suv", 4.7, 1.9, 1.75, "grey", _suv),
    VehicleSpec("van", 5.0, 1.95, 1.95, "white", _van),
    VehicleSpec("pickup", 5.3, 1.9, 1.8, "blue", _pickup),
    VehicleSpec("truck", 7.5, 2.45, 3.4, "orange", _truck),
    VehicleSpec("bus", 12.0, 2.55, 3.2, "yellow", _bus),
)
"""The procedural vehicles; ids are the bundled asset ids (and GLB file stems)."""


def _material(name: str, rgba: Sequence[int]) -> trimesh.visual.material.PBRMaterial:
    metallic, roughness = _MATERIAL_PBR[name]
    return trimesh.visual.material.PBRMaterial(
        name=name,
        baseColorFactor=np.asarray(rgba, dtype=np.uint8),
        metallicFactor=metallic,
        roughnessFactor=roughness,
        doubleSided=False,
    )


def build_vehicle(spec: VehicleSpec) -> trimesh.Scene:
    """The vehicle as a scene of one mesh per material group, origin at its bounding-box centre."""
    groups = spec.parts(spec)
    merged: dict[str, trimesh.Trimesh] = {}
    for name in _GROUP_ORDER:
        if groups.get(name):
            merged[name] = trimesh.util.concatenate(groups[name])
    lo = np.min([m.vertices.min(axis=0) for m in merged.values()], axis=0)
    hi = np.max([m.vertices.max(axis=0) for m in merged.values()], axis=0)
    centre = (lo + hi) / 2.0
    scene = trimesh.Scene()
    for name, mesh in merged.items():
        vertices = np.round((mesh.vertices - centre) @ _FLU_TO_XYZ.T, 6) + 0.0  # + 0.0: no -0.0
        rgba = (*spec.paint_rgb, 255) if name == PAINT else _MATERIAL_RGBA[name]
        visual = trimesh.visual.TextureVisuals(material=_material(name, rgba))
        geometry = trimesh.Trimesh(vertices, mesh.faces, visual=visual, process=False)
        scene.add_geometry(geometry, geom_name=name, node_name=name)
    return scene


def glb_bytes(spec: VehicleSpec) -> bytes:
    """The vehicle's GLB file content."""
    return build_vehicle(spec).export(file_type="glb")


def build_procedural_assets(out_dir: str | Path) -> dict[str, Path]:
    """Write ``<id>.glb`` for every procedural vehicle into ``out_dir`` (created); id -> path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for spec in PROCEDURAL_VEHICLES:
        path = out / f"{spec.asset_id}.glb"
        path.write_bytes(glb_bytes(spec))
        written[spec.asset_id] = path
    return written


if __name__ == "__main__":  # rebuild the bundled meshes
    for asset_id, path in build_procedural_assets(Path(__file__).parent / "meshes").items():
        print(f"{asset_id}: {path} ({path.stat().st_size} bytes)")

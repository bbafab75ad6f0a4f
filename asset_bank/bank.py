"""The asset bank: manifests, safe mesh loading, and adding a user's own models.

``AssetBank.load()`` is the bundled bank (read-only, it lives inside the installed package);
``AssetBank.load(user_dir=...)`` or ``AssetBank.default()`` add a user bank folder (default
``$CHATSTITCH_ASSETS``, else ``$XDG_CACHE_HOME/chatstitch/assets``, else
``~/.cache/chatstitch/assets``), which is where :meth:`AssetBank.add` copies new models. Nothing
is ever written into the bundled folder.

Every mesh file is checked before trimesh parses it: its size (``MAX_FILE_MB``), its type
(``.glb``, ``.obj``, ``.ply``), a cheap face count from its header (``MAX_FACES``; a GLB's
accessor counts, an OBJ's ``f`` lines, a PLY's ``element face``), and for a GLB that it is
self-contained (no external buffer or image URIs). Paths in a manifest are relative, stay inside
their bank folder once symlinks are resolved, and asset ids are slugs, never paths.
"""

from __future__ import annotations

import contextlib
import difflib
import json
import os
import re
import struct
import sys
import sysconfig
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from pydantic import ValidationError

from chatstitch.asset_bank.manifest import (
    CATEGORIES,
    COLOURS,
    MANIFEST_NAME,
    AssetEntry,
    Manifest,
    NamedColour,
    check_asset_id,
    load_manifest,
    looks_like_path,
    save_manifest,
    write_atomic,
)
from chatstitch.asset_bank.procedural import PROCEDURAL_VEHICLES
from chatstitch.errors import InputError, validation_message
from chatstitch.tools.view import AssetFrame, axis_vector

MAX_FACES = 2_000_000
"""Most triangles a mesh file may hold (all instances counted)."""
MAX_FILE_MB = 100.0
"""Largest mesh file accepted, in MiB."""
SUPPORTED_SUFFIXES = (".glb", ".obj", ".ply")

BUNDLED_DIR = Path(__file__).resolve().parent
"""The bundled bank folder (inside the package; read-only)."""

TYPICAL_DIMS: dict[str, tuple[float, float, float]] = {
    # The procedural vehicles are built at their category's typical size: one table serves both.
    **{spec.asset_id: (spec.length_m, spec.width_m, spec.height_m) for spec in PROCEDURAL_VEHICLES},
    "coupe": (4.5, 1.8, 1.35),
    "wagon": (4.8, 1.8, 1.5),
    "jeep": (4.0, 1.8, 1.8),
    "other": (4.5, 1.8, 1.5),
}
"""Length, width, height (m) per category: used for an added mesh whose own units are not metres."""


def default_user_dir() -> Path:
    """Where :meth:`AssetBank.add` puts models by default (see the module docstring)."""
    if os.environ.get("CHATSTITCH_ASSETS"):
        return Path(os.environ["CHATSTITCH_ASSETS"]).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "chatstitch" / "assets"


# --------------------------------------------------------------------------- paths


def resolve_inside(root: Path, relative: str, what: str = "mesh") -> Path:
    """``root / relative`` with symlinks resolved; ``InputError`` unless it stays inside ``root``."""
    if Path(relative).is_absolute() or ".." in Path(relative).parts:
        raise InputError(f"{what} path {relative!r} escapes the bank folder {root}")
    root_real = root.resolve()
    target = (root / relative).resolve()
    if not target.is_relative_to(root_real):
        raise InputError(
            f"{what} path {relative!r} resolves to {target}, outside the bank folder {root_real} "
            "(a symlink that leads out of the bank is refused)"
        )
    return target


def _protected_dirs() -> list[Path]:
    dirs = [BUNDLED_DIR]
    for key in ("purelib", "platlib"):
        with contextlib.suppress(KeyError):
            dirs.append(Path(sysconfig.get_paths()[key]).resolve())
    dirs.extend(Path(p).resolve() for p in sys.path if p.endswith(("site-packages", "dist-packages")))
    return dirs


def _check_writable_bank_dir(folder: Path) -> Path:
    real = folder.expanduser().resolve()
    for protected in _protected_dirs():
        if real == protected or real.is_relative_to(protected):
            raise InputError(
                f"bank folder {folder} is inside {protected}, which belongs to the installed package; "
                f"add models to a user bank folder instead (default {default_user_dir()})"
            )
    return real


# --------------------------------------------------------------------------- mesh files


def _fmt_faces(n: int) -> str:
    return f"{n:,}"


def _glb_face_claim(path: Path, data: bytes) -> int:
    """Triangles a GLB declares (accessor counts x node instances), from its JSON chunk only."""
    if len(data) < 20:
        raise InputError(f"{path}: not a valid GLB file (only {len(data)} bytes)")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF":
        raise InputError(f"{path}: not a valid GLB file (no 'glTF' magic bytes at the start)")
    if version != 2:
        raise InputError(f"{path}: GLB version {version} is not supported (glTF 2.0 only)")
    if length != len(data):
        raise InputError(f"{path}: not a valid GLB file (header says {length} bytes, file has {len(data)})")
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    if json_type != b"JSON" or 20 + json_len > len(data):
        raise InputError(f"{path}: not a valid GLB file (bad JSON chunk)")
    try:
        gltf = json.loads(data[20 : 20 + json_len])
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise InputError(f"{path}: not a valid GLB file (its JSON chunk does not parse)") from None
    if not isinstance(gltf, dict):
        raise InputError(f"{path}: not a valid GLB file (its JSON chunk is not an object)")
    for kind in ("buffers", "images"):
        for item in gltf.get(kind, []) or []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                raise InputError(
                    f"{path}: the GLB refers to an external file {uri!r}; only self-contained GLB files "
                    "are accepted (embed buffers and textures)"
                )
    try:
        accessors = gltf.get("accessors", []) or []
        meshes = gltf.get("meshes", []) or []
        instances = [0] * len(meshes)
        for node in gltf.get("nodes", []) or []:
            if (
                isinstance(node, dict)
                and isinstance(node.get("mesh"), int)
                and 0 <= node["mesh"] < len(meshes)
            ):
                instances[node["mesh"]] += 1
        total = 0
        for index, mesh in enumerate(meshes):
            per_mesh = 0
            for prim in mesh.get("primitives", []) or []:
                mode = prim.get("mode", 4)
                if "indices" in prim:
                    count = int(accessors[prim["indices"]]["count"])
                else:
                    count = int(accessors[prim["attributes"]["POSITION"]]["count"])
                if mode == 4:
                    per_mesh += count // 3
                elif mode in (5, 6):
                    per_mesh += max(count - 2, 0)
            total += per_mesh * max(instances[index], 1)
    except (KeyError, IndexError, TypeError, ValueError, AttributeError):
        raise InputError(f"{path}: not a valid GLB file (its meshes refer to missing accessors)") from None
    return total


def _obj_face_claim(path: Path) -> int:
    total = 0
    with path.open("rb") as handle:
        for line in handle:
            if line.startswith(b"f ") or line.startswith(b"f\t"):
                total += max(len(line.split()) - 3, 0)
    return total


def _ply_face_claim(path: Path) -> int:
    with path.open("rb") as handle:
        head = handle.read(65536)
    if not head.startswith(b"ply"):
        raise InputError(f"{path}: not a valid PLY file (no 'ply' magic line)")
    end = head.find(b"end_header")
    if end < 0:
        raise InputError(f"{path}: not a valid PLY file (no end_header in its first 64 KiB)")
    faces = 0
    for line in head[:end].decode("ascii", "replace").splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "element" and parts[1] == "face":
            try:
                faces = int(parts[2])
            except ValueError:
                raise InputError(f"{path}: not a valid PLY file (bad face count {parts[2]!r})") from None
    return faces


def check_mesh_file(path: str | Path) -> int:
    """Cheap checks before parsing: exists, supported type, size, declared face count.

    Returns the declared number of triangles; raises a one-line ``InputError`` otherwise. Reads
    module-level ``MAX_FACES``/``MAX_FILE_MB`` at call time.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"mesh file {path} does not exist (or is not a file)")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise InputError(
            f"mesh file {path}: type {suffix or '(none)'!r} is not supported; give a .glb, .obj or .ply file"
        )
    size_mb = path.stat().st_size / 2**20
    if size_mb > MAX_FILE_MB:
        raise InputError(f"mesh file {path} is {size_mb:.1f} MiB, more than the {MAX_FILE_MB:g} MiB allowed")
    if suffix == ".glb":
        faces = _glb_face_claim(path, path.read_bytes())
    elif suffix == ".obj":
        faces = _obj_face_claim(path)
    else:
        faces = _ply_face_claim(path)
    if faces > MAX_FACES:
        raise InputError(
            f"mesh file {path} declares {_fmt_faces(faces)} triangles, more than the "
            f"{_fmt_faces(MAX_FACES)} allowed; decimate it first"
        )
    return faces


class _SameFolderResolver(trimesh.resolvers.Resolver):
    """Lets an OBJ read its .mtl and textures from its own folder only (no ``..``, no subpaths)."""

    def __init__(self, folder: Path):  # noqa: D107
        self.folder = folder.resolve()

    def get(self, key: str) -> bytes:
        name = str(key).strip().strip('"')
        target = (self.folder / name).resolve()
        if target.parent != self.folder or not target.is_file():
            raise OSError(f"{name!r} is not a file beside the mesh")
        return target.read_bytes()

    def write(self, name: str, data) -> None:
        raise OSError("read-only")

    def namespaced(self, namespace: str) -> _SameFolderResolver:
        return self

    def keys(self):
        return [p.name for p in self.folder.iterdir() if p.is_file()]


def scene_face_count(scene: trimesh.Scene) -> int:
    """Triangles the scene draws (every node instance counted)."""
    total = 0
    for node in scene.graph.nodes_geometry:
        _, name = scene.graph[node]
        geometry = scene.geometry.get(name)
        faces = getattr(geometry, "faces", None)
        if faces is not None:
            total += len(faces)
    return total


def load_mesh_file(path: str | Path) -> trimesh.Scene:
    """``path`` parsed as a ``trimesh.Scene`` after :func:`check_mesh_file`; failures are ``InputError``."""
    path = Path(path)
    check_mesh_file(path)
    suffix = path.suffix.lower()
    try:
        with path.open("rb") as handle:
            kwargs: dict[str, Any] = {"file_type": suffix[1:], "force": "scene"}
            if suffix == ".obj":
                kwargs["resolver"] = _SameFolderResolver(path.parent)
            scene = trimesh.load(handle, **kwargs)
    except InputError:
        raise
    except Exception as error:  # trimesh raises many kinds on bad bytes
        text = str(error).strip()
        detail = text.splitlines()[0][:160] if text else f"{type(error).__name__} (corrupt or truncated data)"
        raise InputError(f"mesh file {path} is not a valid {suffix[1:].upper()} mesh: {detail}") from None
    if not isinstance(scene, trimesh.Scene):
        scene = trimesh.Scene(scene)
    faces = scene_face_count(scene)
    if faces == 0:
        raise InputError(f"mesh file {path} has no triangles (points or lines only, or empty)")
    if faces > MAX_FACES:
        raise InputError(
            f"mesh file {path} has {_fmt_faces(faces)} triangles, "
            f"more than the {_fmt_faces(MAX_FACES)} allowed"
        )
    bounds = scene.bounds
    if bounds is None or not np.isfinite(bounds).all() or not (np.ptp(bounds, axis=0) > 0).all():
        raise InputError(f"mesh file {path} has no finite 3D extent (flat, empty or NaN vertices)")
    return scene


def frame_extents(scene: trimesh.Scene | trimesh.Trimesh, frame: AssetFrame) -> tuple[float, float, float]:
    """The mesh's bounding-box size along its (forward, left, up) axes."""
    extents = np.ptp(np.asarray(scene.bounds), axis=0)
    pick = [int(np.argmax(np.abs(axis))) for axis in (frame.forward, frame.left, frame.up)]
    return tuple(float(extents[i]) for i in pick)  # type: ignore[return-value]


def recolour(scene: trimesh.Scene, rgb: Sequence[int], material: str = "paint") -> trimesh.Scene:
    """A copy of ``scene`` whose meshes using material ``material`` get base colour ``rgb``."""
    out = scene.copy()
    colour = np.array([*[int(c) for c in rgb], 255], dtype=np.uint8)
    changed = 0
    for name, geometry in out.geometry.items():
        visual_material = getattr(getattr(geometry, "visual", None), "material", None)
        if visual_material is None:
            continue
        if getattr(visual_material, "name", None) == material or name == material:
            if hasattr(visual_material, "baseColorFactor"):
                visual_material.baseColorFactor = colour
            else:
                visual_material.diffuse = colour
            changed += 1
    if not changed:
        raise InputError(f"this mesh has no material named {material!r}, so it cannot be recoloured")
    return out


# --------------------------------------------------------------------------- the bank


def _slug(text: str) -> str:
    slug = re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")
    return slug[:48] or "asset"


class AssetBank:
    """The assets of one or more bank folders (each with a ``manifest.json``), by id."""

    def __init__(self, folders: Sequence[tuple[Path, Manifest]], user_dir: Path | None = None):
        self._entries: dict[str, AssetEntry] = {}
        self._roots: dict[str, Path] = {}
        self._meshes: dict[str, trimesh.Scene] = {}
        self.user_dir = user_dir
        self.folders = [root for root, _ in folders]
        for root, manifest in folders:
            for entry in manifest.assets:
                self._register(root, entry)

    def _register(self, root: Path, entry: AssetEntry) -> None:
        if entry.id in self._entries:
            raise InputError(
                f"asset id {entry.id!r} of {root / MANIFEST_NAME} is already used by "
                f"{self._roots[entry.id] / MANIFEST_NAME}; ids must be unique across banks"
            )
        resolve_inside(root, entry.mesh, f"asset {entry.id!r}: mesh")
        if entry.field is not None:
            resolve_inside(root, entry.field, f"asset {entry.id!r}: field")
        self._entries[entry.id] = entry
        self._roots[entry.id] = root

    # ---- construction

    @classmethod
    def load(cls, root: str | Path | None = None, *, user_dir: str | Path | None = None) -> AssetBank:
        """The bank of ``root`` (default: the bundled bank), plus ``user_dir``'s assets if given.

        A ``user_dir`` without a manifest yet is fine (an empty user bank); :meth:`add` writes there.
        """
        base = Path(root) if root is not None else BUNDLED_DIR
        folders = [(base, load_manifest(base / MANIFEST_NAME))]
        user = Path(user_dir).expanduser() if user_dir is not None else None
        if user is not None and user.resolve() != base.resolve() and (user / MANIFEST_NAME).exists():
            folders.append((user, load_manifest(user / MANIFEST_NAME)))
        return cls(folders, user_dir=user)

    @classmethod
    def default(cls, user_dir: str | Path | None = None) -> AssetBank:
        """The bundled bank plus the user bank (``user_dir``, default :func:`default_user_dir`)."""
        return cls.load(None, user_dir=user_dir if user_dir is not None else default_user_dir())

    # ---- lookup

    @property
    def ids(self) -> list[str]:
        return list(self._entries)

    def entries(self) -> list[AssetEntry]:
        return list(self._entries.values())

    def __iter__(self) -> Iterator[AssetEntry]:
        return iter(self.entries())

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, asset_id: object) -> bool:
        return isinstance(asset_id, str) and asset_id in self._entries

    def get(self, asset_id: str) -> AssetEntry:
        """The entry of ``asset_id``; unknown ids are an ``InputError`` naming the closest ids."""
        if not isinstance(asset_id, str) or looks_like_path(asset_id):
            check_asset_id(asset_id)  # the one-line "not a string" / "looks like a file path" error
        if asset_id in self._entries:
            return self._entries[asset_id]
        close = difflib.get_close_matches(asset_id.lower(), self.ids, n=3, cutoff=0.5)
        hint = f"did you mean {', '.join(repr(c) for c in close)}? " if close else ""
        raise InputError(f"unknown asset id {asset_id!r}; {hint}known ids: {', '.join(self.ids)}")

    def root_of(self, asset_id: str) -> Path:
        """The bank folder that holds ``asset_id``."""
        self.get(asset_id)
        return self._roots[asset_id]

    def mesh_path(self, asset_id: str) -> Path:
        """The resolved mesh file of ``asset_id`` (checked to lie inside its bank folder)."""
        entry = self.get(asset_id)
        return resolve_inside(self._roots[asset_id], entry.mesh, f"asset {asset_id!r}: mesh")

    def field_path(self, asset_id: str) -> Path | None:
        """The radiance-field checkpoint of ``asset_id``, or None when it has none.

        A field the user built (``chatstitch assets build-field`` writes it into this bank's user
        folder, :meth:`built_field_path`) comes first: rebuilding replaces a shipped one. Else the
        manifest's ``field``, resolved inside its bank folder.
        """
        entry = self.get(asset_id)
        if self.user_dir is not None:  # a bank loaded without a user folder sees only its manifests
            built = self.built_field_path(asset_id)
            if built.is_file():
                return built
        if entry.field is not None:
            return resolve_inside(self._roots[asset_id], entry.field, f"asset {asset_id!r}: field")
        return None

    def built_field_path(self, asset_id: str) -> Path:
        """Where ``chatstitch assets build-field`` puts a field: ``fields/<id>.pt`` of the user bank."""
        self.get(asset_id)  # an id, never a path
        user = self.user_dir if self.user_dir is not None else default_user_dir()
        return user / "fields" / f"{asset_id}.pt"

    def mesh(self, asset_id: str, colour: Sequence[int] | NamedColour | str | None = None) -> trimesh.Scene:
        """The asset's mesh as a ``trimesh.Scene`` (parsed once, then cached).

        Without ``colour`` the cached scene itself is returned: treat it as read-only. With
        ``colour`` (RGB 0..255, a :class:`NamedColour` or a colour name of ``COLOURS``) a
        recoloured copy comes back; assets that are not ``recolourable`` refuse.
        """
        entry = self.get(asset_id)
        if asset_id not in self._meshes:
            self._meshes[asset_id] = load_mesh_file(self.mesh_path(asset_id))
        scene = self._meshes[asset_id]
        if colour is None:
            return scene
        if not entry.recolourable or entry.paint_material is None:
            raise InputError(f"asset {asset_id!r} is not recolourable (its colours come from a texture)")
        if isinstance(colour, NamedColour):
            rgb: Sequence[int] = colour.rgb
        elif isinstance(colour, str):
            if colour.lower() not in COLOURS:
                raise InputError(f"unknown colour {colour!r}; known: {', '.join(COLOURS)}")
            rgb = COLOURS[colour.lower()]
        else:
            rgb = colour
        if len(rgb) != 3 or not all(isinstance(c, int | np.integer) and 0 <= c <= 255 for c in rgb):
            raise InputError(f"colour {list(rgb)} must be three integers in 0..255 (RGB)")
        return recolour(scene, rgb, entry.paint_material)

    # ---- adding a user's model

    def add(
        self,
        file: str | Path,
        category: str,
        name: str | None = None,
        *,
        asset_id: str | None = None,
        bank_dir: str | Path | None = None,
        aliases: Sequence[str] = (),
        keywords: Sequence[str] = (),
        length_m: float | None = None,
        width_m: float | None = None,
        height_m: float | None = None,
        forward_axis: str | None = None,
        up_axis: str = "+y",
        colour: str | None = None,
        credit: str = "added by the user",
        licence: str = "unknown (added by the user; check before sharing)",
    ) -> AssetEntry:
        """Copy a user's ``.glb``/``.obj``/``.ply`` into a user bank and append it to its manifest.

        The file is checked and parsed first (:func:`load_mesh_file`). A GLB is copied byte for
        byte; an OBJ or PLY is stored as a self-contained GLB. ``bank_dir`` defaults to this bank's
        ``user_dir``, else :func:`default_user_dir`; it may not be the bundled folder or anywhere
        in site-packages. Axes default to up ``+y`` (glTF) and forward along the longer horizontal
        axis (``+``); dimensions default to the mesh's extents when they read as metres, else to
        the category's typical length at the mesh's proportions. Returns the new entry.
        """
        source = Path(file).expanduser()
        if colour is not None and colour not in COLOURS:
            raise InputError(f"colour {colour!r} is not one of: {', '.join(COLOURS)}")
        if category not in CATEGORIES:
            raise InputError(f"category {category!r} is not one of: {', '.join(CATEGORIES)}")
        if asset_id is not None:
            check_asset_id(asset_id)
            if asset_id in self._entries:
                raise InputError(f"asset id {asset_id!r} already exists; pick another --id")
        target_dir = (
            Path(bank_dir).expanduser() if bank_dir is not None else (self.user_dir or default_user_dir())
        )
        _check_writable_bank_dir(target_dir)
        scene = load_mesh_file(source)

        axis_vector(up_axis)  # one-line InputError for a bad axis
        up = up_axis
        if forward_axis is None:
            extents = np.ptp(np.asarray(scene.bounds), axis=0)
            horizontal = [i for i in range(3) if "xyz"[i] != up[1]]
            forward_axis = "+" + "xyz"[max(horizontal, key=lambda i: (extents[i], -i))]
        frame = AssetFrame.parse({"forward_axis": forward_axis, "up_axis": up})
        dims = self._dims_for(scene, frame, category, (length_m, width_m, height_m))

        display_name = name or source.stem
        target_dir.mkdir(parents=True, exist_ok=True)
        with _locked(target_dir):
            manifest_path = target_dir / MANIFEST_NAME
            manifest = load_manifest(manifest_path) if manifest_path.exists() else Manifest()
            taken = set(self._entries) | set(manifest.ids())
            if asset_id is None:
                base = _slug(display_name)
                asset_id, n = base, 2
                while asset_id in taken:
                    asset_id, n = f"{base}_{n}", n + 1
            elif asset_id in taken:
                raise InputError(
                    f"asset id {asset_id!r} already exists in {manifest_path}; pick another --id"
                )
            default_colour = NamedColour(name=colour, rgb=COLOURS[colour]) if colour else None
            paint = _paint_material(scene)
            mesh_rel = f"meshes/{asset_id}.glb"
            try:
                entry = AssetEntry(
                    id=asset_id,
                    name=display_name,
                    category=category,  # type: ignore[arg-type]
                    aliases=[display_name, *aliases],
                    keywords=list(keywords),
                    default_colour=default_colour or NamedColour(name="as modelled", rgb=(128, 128, 128)),
                    recolourable=paint is not None,
                    paint_material=paint,
                    length_m=dims[0],
                    width_m=dims[1],
                    height_m=dims[2],
                    mesh=mesh_rel,
                    frame=frame,
                    credit=credit,
                    licence=licence,
                    source=f"added from {source.name}",
                )
                updated = Manifest(version=manifest.version, assets=[*manifest.assets, entry])
            except ValidationError as exc:
                raise InputError(validation_message(exc, f"asset {display_name!r}")) from None
            mesh_file = target_dir / mesh_rel
            if source.suffix.lower() == ".glb":
                data = source.read_bytes()
            else:
                data = scene.export(file_type="glb")
            write_atomic(mesh_file, data)
            save_manifest(updated, manifest_path)
        if self.user_dir is None:
            self.user_dir = target_dir
        if target_dir not in self.folders:
            self.folders.append(target_dir)
        self._register(target_dir, entry)
        self._meshes[entry.id] = scene
        return entry

    @staticmethod
    def _dims_for(scene, frame: AssetFrame, category: str, given) -> tuple[float, float, float]:
        if all(v is not None for v in given):
            return tuple(float(v) for v in given)  # type: ignore[return-value]
        extents = np.asarray(frame_extents(scene, frame))
        if not 1.0 <= extents[0] <= 25.0:  # not metres: scale to the category's typical length
            extents = extents * (TYPICAL_DIMS[category][0] / extents[0])
        dims = [float(v) if v is not None else round(float(e), 2) for v, e in zip(given, extents)]
        limits = ((1.0, 25.0), (1.0, 5.0), (1.0, 6.0))
        names = ("length", "width", "height")
        for value, (lo, hi), label in zip(dims, limits, names):
            if not lo <= value <= hi:
                raise InputError(
                    f"the mesh's {label} comes out at {value:.2f} m (forward {frame.forward_axis}, up "
                    f"{frame.up_axis}); give the real size (length/width/height) or the right axes"
                )
        return tuple(dims)  # type: ignore[return-value]


def _paint_material(scene: trimesh.Scene) -> str | None:
    for geometry in scene.geometry.values():
        material = getattr(getattr(geometry, "visual", None), "material", None)
        if getattr(material, "name", None) == "paint":
            return "paint"
    return None


@contextlib.contextmanager
def _locked(folder: Path):
    """An exclusive lock on ``folder/.manifest.lock`` while a manifest is read and rewritten."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: atomic replace only
        yield
        return
    with (folder / ".manifest.lock").open("a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)

"""The radiance-field renderer behind ``renderer="field"``: the same :class:`Render` a mesh render gives.

A field is trained by ``chatstitch assets build-field ID`` on mesh renders of the asset at its
manifest size (asset frame, metres; :func:`chatstitch.rendering.radiance_field.mesh_render_fn`).
A partner of another length is the same field scaled uniformly, as the mesh renderer scales the
mesh: the object scaled by ``s`` seen from the camera pose ``(R, t)`` is the field seen from
``(R, t / s)``, with depths times ``s``.

Colour and lighting are baked into a field (its training renders used the asset's own colours and
a sun fixed in the asset frame): a colour is refused, and per-scene lighting is not applied. An
asset without a trained field is an ``InputError`` that names the command that trains one; the
mesh is never used in its place.

Fields are read once per file (kept while the file's modification time is unchanged).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Literal, get_args

import numpy as np

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.errors import InputError
from chatstitch.rendering.mesh_renderer import Colour, Render, _check_dims, _check_size
from chatstitch.rendering.radiance_field import RadianceField
from chatstitch.tools.view import View, view_camera_pose_cv

RendererName = Literal["mesh", "field"]
RENDERERS: tuple[str, ...] = get_args(RendererName)

_fields: dict[Path, tuple[float, RadianceField]] = {}
_lock = threading.Lock()


def check_renderer(name: object) -> RendererName:
    """``name`` if it is a renderer (``mesh``, ``field``); else a one-line ``InputError``."""
    if name not in RENDERERS:
        raise InputError(f"renderer {name!r}: choose one of {', '.join(RENDERERS)}")
    return name  # type: ignore[return-value]


def require_field(bank: AssetBank, asset_id: str) -> Path:
    """The asset's field file; an ``InputError`` naming ``chatstitch assets build-field`` if it has none."""
    path = bank.field_path(asset_id)
    if path is None or not path.is_file():
        missing = "" if path is None else f" ({path} is missing)"
        raise InputError(
            f"asset {asset_id!r} has no trained radiance field{missing}; train one with "
            f"`chatstitch assets build-field {asset_id}` (about 2 minutes) or use the mesh renderer"
        )
    return path


def field_for(bank: AssetBank, asset_id: str) -> RadianceField:
    """The asset's trained field, read once per file (see :func:`require_field` for the error)."""
    path = require_field(bank, asset_id).resolve()
    stamp = path.stat().st_mtime
    with _lock:
        cached = _fields.get(path)
        if cached is None or cached[0] != stamp:
            cached = (stamp, RadianceField.load(path))
            _fields[path] = cached
        return cached[1]


def render_field_asset(
    bank: AssetBank,
    asset_id: str,
    view: View | dict,
    size: tuple[int, int],
    colour: Colour = None,
    *,
    focal_px: float,
    dims: Sequence[float] | None = None,
    principal_point: Sequence[float] | None = None,
) -> Render:
    """Render ``asset_id``'s field from ``view`` at ``size`` (w, h): the framing of ``render_asset``.

    ``dims`` (l, w, h) scale it to a partner's own length; ``principal_point`` renders a crop.
    """
    start = time.perf_counter()
    entry = bank.get(asset_id)
    if colour is not None:
        raise InputError(
            f"colour: the radiance field of {asset_id!r} renders the asset's own colours; drop the colour "
            "or use the mesh renderer"
        )
    field_ = field_for(bank, asset_id)
    view = View.parse(view)
    w, h = _check_size(size)
    box_dims = _check_dims(dims, entry)
    cx, cy = principal_point if principal_point is not None else ((w - 1) / 2.0, (h - 1) / 2.0)
    K = np.array([[float(focal_px), 0.0, float(cx)], [0.0, float(focal_px), float(cy)], [0.0, 0.0, 1.0]])
    pose = view_camera_pose_cv(view, entry.frame)
    scale = box_dims[0] / float(entry.length_m)
    unscaled = pose.copy()
    unscaled[:3, 3] /= scale
    rgba, depth = field_.render(K, unscaled, (w, h))
    return Render(
        rgba=rgba,
        depth=(depth * scale).astype(np.float32),
        K=K,
        cam_to_asset=pose,
        frame=entry.frame,
        box_dims=box_dims,
        asset_id=entry.id,
        colour=None,
        view=view,
        seconds=time.perf_counter() - start,
        extra={"renderer": "field"},
    )

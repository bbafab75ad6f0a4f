"""An instant-NGP-style radiance field of one 3D asset, in plain torch (CPU-friendly).

The field lives in the asset's axis-aligned bounding box (AABB, asset frame, metres). A point is
normalised to the unit cube of the box (grown by :data:`AABB_PADDING` per side so that surfaces on the
box faces are interior), encoded by a multiresolution hash encoding
(:class:`~chatstitch.rendering.hash_encoding.HashEncoding`), and decoded by two tiny MLPs:

- density MLP: encoding -> ``1 + geo_feat_dim``; density ``sigma = exp(raw) / diagonal`` (a
  truncated-gradient exponential, as instant-NGP; dividing by the box diagonal makes the optimisation
  the same for a 10 cm toy and a 5 m car);
- colour MLP: ``geo_feat_dim`` geometry features [+ real spherical harmonics of the view direction,
  degree ``view_sh_degree``; omitted by default, assets are rendered diffuse] -> RGB (sigmoid).

An occupancy grid (``occupancy_resolution^3`` booleans over the box) marks the cells whose density can
matter; it is refreshed from the density during training (exponential moving maximum, instant-NGP's
rule), after ``occupancy_warmup_steps`` steps: a grid taken from the untrained, uniform density would
drop random cells, and a few hundred steps cannot always win them back (measured: one seed in three).
Training and rendering skip every sample in an empty cell and every ray that misses the box; rendering
also stops a ray once its transmittance falls below :data:`EARLY_STOP_TRANSMITTANCE` (the ray is then
taken as opaque: alpha 1, colour and depth their weighted means so far).

Volume rendering: ray/AABB intersection (slab method), samples every ``diagonal / samples_per_ray``
metres between the entry and exit points (stratified: one uniform sample per interval while training,
interval centres when rendering), alpha compositing ``alpha_i = 1 - exp(-sigma_i * dt)``,
``T_i = prod_{j<i} (1 - alpha_j)``, weights ``w_i = T_i * alpha_i``; a ray returns
``rgb = sum w_i c_i`` (premultiplied: composited over black), ``alpha = sum w_i`` and the expected
depth ``sum w_i t_i / alpha``. Training adds mip-NeRF 360's distortion loss (weight
``distortion_loss_weight``), which keeps surfaces thin in a short CPU training.

Cost (measured on this project's 2-core shared runner, one thread): the hash encoding is memory-bound
and dominates; about 1.5 us per sample forward, 3 us forward + backward with 8 levels.

Conventions: cameras are OpenCV (x right, y down, z forward); ``K`` puts integer pixel coordinates at
pixel centres; ``cam2asset`` is the (4, 4) camera -> asset pose (``p_asset = R p_cam + t``), e.g.
:func:`chatstitch.tools.view.view_camera_pose_cv`. Images are ``(H, W, 4)`` uint8 with straight
(not premultiplied) colour; the field learns the colour channels in whatever order the views use.
Depth maps are metres along the camera's optical axis (OpenCV z), 0 where the field is transparent,
like the mesh renderer's.

Typical use::

    views = views_around(render_fn, 48, seed=0, aabb=aabb)   # render_fn(View) -> (rgba, K, cam2asset)
    field = train_field(views, aabb, FieldConfig(steps=2000, max_seconds=120))
    rgba, depth = field.render(K, cam2asset, (256, 256))
    field.save("car.field.pt"); field = RadianceField.load("car.field.pt")
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from torch import nn

from chatstitch.errors import InputError, validation_message
from chatstitch.rendering.hash_encoding import HashEncoding
from chatstitch.tools.view import AssetFrame, View, view_camera_pose_cv

# ---------------------------------------------------------------------------------------------------------
# Constants
# ---------------------------------------------------------------------------------------------------------
FORMAT_NAME = "chatstitch-radiance-field"
FORMAT_VERSION = 1
"""Bumped whenever the saved layout or the meaning of a saved number changes; older files are refused."""

AABB_PADDING = 0.02
"""The field's box is the asset's AABB grown by this fraction of its extent on every side."""
EARLY_STOP_TRANSMITTANCE = 3e-2
"""A ray stops once less than this fraction of light can still pass; it is then taken as opaque."""
DEPTH_MIN_ALPHA = 0.01
"""Depth maps are 0 (background) where the accumulated opacity is below this."""
MAX_RENDER_SIDE = 8192
RENDER_CHUNK_RAYS = 8192
"""Rays per chunk when rendering: bounds the memory of the (rays, samples) tables to a few tens of MB."""
RENDER_GROUP = 4
"""Occupied samples evaluated per ray per marching round; small groups waste little past a surface."""
QUERY_CHUNK = 16384
"""Points per network call when refreshing the grid: bounds the hash encoding's (L, N, 8) temporaries."""
POSE_TOLERANCE = 1e-4
DENSITY_EXP_CLAMP = 15.0
"""Raw density is clamped here before ``exp``: beyond it every sample is opaque anyway."""
DEFAULT_FOV_DEG = 40.0
DEFAULT_FRAMING_MARGIN = 1.15
DEFAULT_ELEVATION_RANGE_DEG = (0.0, 40.0)
EVAL_BACKGROUND = (1.0, 1.0, 1.0)
"""Fixed background (white) that predictions and targets are composited over for PSNR."""
IOU_ALPHA = 0.5

_SH_C0 = 0.28209479177387814
_SH_C1 = 0.4886025119029199
_SH_C2 = (
    1.0925484305920792,
    -1.0925484305920792,
    0.31539156525252005,
    -1.0925484305920792,
    0.5462742152960396,
)
_SH_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


# ---------------------------------------------------------------------------------------------------------
# Configuration and inputs
# ---------------------------------------------------------------------------------------------------------
class FieldConfig(BaseModel):
    """Everything that defines a field's architecture and its training. Saved with the field."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    seed: int = Field(default=0, ge=0, description="seeds the initial weights and every random draw")
    steps: int = Field(default=2000, ge=0, le=10_000_000, description="Adam steps")
    lr: float = Field(default=2e-2, gt=0.0, le=1.0, description="initial learning rate")
    lr_final_factor: float = Field(
        default=0.1, gt=0.0, le=1.0, description="the learning rate decays exponentially to lr * this"
    )
    batch_rays: int = Field(default=512, ge=16, le=1 << 20, description="rays per step")
    max_seconds: float | None = Field(default=None, gt=0.0, description="stop training after this time")
    target_psnr_db: float | None = Field(
        default=None, gt=0.0, le=100.0, description="stop once the check views' PSNR reaches this (dB)"
    )
    check_every: int = Field(default=200, ge=1, description="steps between PSNR checks (with target_psnr_db)")
    num_threads: int | None = Field(
        default=2, ge=1, le=1024, description="torch CPU threads while training (None: leave as is)"
    )
    # Architecture
    n_levels: int = Field(default=8, ge=1, le=32)
    log2_table_size: int = Field(default=16, ge=4, le=24)
    features_per_level: int = Field(default=2, ge=1, le=8)
    base_resolution: int = Field(default=16, ge=2, le=8192)
    finest_resolution: int = Field(default=256, ge=2, le=8192)
    hidden_dim: int = Field(default=64, ge=4, le=1024)
    geo_feat_dim: int = Field(default=15, ge=1, le=256)
    view_sh_degree: int | None = Field(
        default=None, ge=0, le=3, description="SH degree of the view direction; None: diffuse (no direction)"
    )
    # Sampling and occupancy
    samples_per_ray: int = Field(
        default=128, ge=8, le=4096, description="sample intervals along the box diagonal (sets the step)"
    )
    occupancy_resolution: int = Field(default=64, ge=4, le=256)
    occupancy_update_every: int = Field(default=16, ge=1)
    occupancy_warmup_steps: int = Field(
        default=32, ge=0, description="steps before the first grid update (every sample is evaluated)"
    )
    occupancy_update_fraction: float = Field(
        default=0.125, gt=0.0, le=1.0, description="share of the cells re-evaluated at each update"
    )
    occupancy_decay: float = Field(default=0.95, gt=0.0, le=1.0)
    occupancy_dilation: int = Field(
        default=0, ge=0, le=4, description="grow occupied regions by this many cells"
    )
    occupancy_threshold: float = Field(
        default=0.01, gt=0.0, lt=1.0, description="a cell is occupied when one step in it is this opaque"
    )
    # Loss
    train_background: Literal["random", "white", "black"] = Field(
        default="random", description="background the targets are composited over; random teaches alpha"
    )
    alpha_loss_weight: float = Field(default=0.0, ge=0.0, description="extra MSE on alpha")
    distortion_loss_weight: float = Field(
        default=1e-3, ge=0.0, description="mip-NeRF 360 distortion loss (sharpens surfaces)"
    )

    @model_validator(mode="after")
    def _resolutions(self) -> FieldConfig:
        if self.base_resolution > self.finest_resolution:
            raise ValueError(
                f"base_resolution {self.base_resolution} must not exceed finest_resolution "
                f"{self.finest_resolution}"
            )
        return self

    @classmethod
    def parse(cls, data: FieldConfig | dict[str, Any] | None) -> FieldConfig:
        """``data`` as a ``FieldConfig`` (``None`` -> defaults); failures are one-line ``InputError``."""
        if data is None:
            return cls()
        if isinstance(data, cls):
            return data
        if not isinstance(data, dict):
            raise InputError(f"field config must be a FieldConfig or a mapping; got {type(data).__name__}")
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise InputError(validation_message(exc, "field config")) from None


def check_aabb(aabb: Any) -> np.ndarray:
    """``aabb`` as a (2, 3) float64 array ``[min_xyz, max_xyz]`` with ``min < max`` on every axis."""
    try:
        box = np.asarray(aabb, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"aabb must be [[xmin, ymin, zmin], [xmax, ymax, zmax]]; got {aabb!r}") from None
    if box.shape != (2, 3):
        raise InputError(f"aabb must have shape (2, 3) ([min_xyz, max_xyz]); got shape {box.shape}")
    if not np.isfinite(box).all():
        raise InputError(f"aabb {box.tolist()} has a value that is not a finite number")
    if not (box[1] > box[0]).all():
        raise InputError(f"aabb {box.tolist()}: every max must be greater than its min")
    return box


def check_intrinsics(K: Any) -> np.ndarray:
    """``K`` as a (3, 3) float64 pinhole matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``, fx, fy > 0."""
    try:
        k = np.asarray(K, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"K must be a 3x3 matrix of numbers; got {K!r}") from None
    if k.shape != (3, 3):
        raise InputError(f"K must have shape (3, 3); got shape {k.shape}")
    if not np.isfinite(k).all():
        raise InputError("K has a value that is not a finite number")
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        raise InputError(f"K focal lengths fx = {k[0, 0]:g}, fy = {k[1, 1]:g} must be positive")
    if not np.allclose(k[2], [0.0, 0.0, 1.0]) or abs(k[1, 0]) > 1e-9:
        raise InputError(f"K must be upper triangular with last row [0, 0, 1]; got {k.tolist()}")
    return k


def check_pose(pose: Any, name: str = "cam2asset") -> np.ndarray:
    """``pose`` as a (4, 4) float64 rigid transform (orthonormal rotation, det +1, last row 0 0 0 1)."""
    try:
        p = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a 4x4 matrix of numbers; got {pose!r}") from None
    if p.shape != (4, 4):
        raise InputError(f"{name} must have shape (4, 4); got shape {p.shape}")
    if not np.isfinite(p).all():
        raise InputError(f"{name} has a value that is not a finite number")
    if not np.allclose(p[3], [0.0, 0.0, 0.0, 1.0], atol=POSE_TOLERANCE):
        raise InputError(f"{name} last row must be [0, 0, 0, 1]; got {p[3].tolist()}")
    rot = p[:3, :3]
    if not np.allclose(rot.T @ rot, np.eye(3), atol=POSE_TOLERANCE) or np.linalg.det(rot) < 0:
        raise InputError(f"{name} rotation must be orthonormal with determinant +1 (a rigid camera pose)")
    return p


def check_size(size: Any) -> tuple[int, int]:
    """``size`` ``(width, height)`` as two positive ints up to :data:`MAX_RENDER_SIDE`."""
    try:
        w, h = (int(v) for v in size)
        ok = all(float(v) == int(v) for v in size)
    except (TypeError, ValueError):
        raise InputError(f"render size must be (width, height) in pixels; got {size!r}") from None
    if not ok or not (1 <= w <= MAX_RENDER_SIDE and 1 <= h <= MAX_RENDER_SIDE):
        raise InputError(f"render size {tuple(size)} must be two whole numbers in 1..{MAX_RENDER_SIDE}")
    return w, h


@dataclass(frozen=True)
class PosedImage:
    """One training or test image of an asset with its camera.

    Attributes:
        rgba: ``(H, W, 4)`` uint8, straight (not premultiplied) colour; alpha 0 is background.
        K: ``(3, 3)`` OpenCV intrinsics (integer pixel coordinates at pixel centres).
        cam2asset: ``(4, 4)`` OpenCV camera -> asset pose.
        view: the orbit view it was rendered from, when known.
    """

    rgba: np.ndarray
    K: np.ndarray
    cam2asset: np.ndarray
    view: View | None = None

    def __post_init__(self) -> None:
        rgba = np.asarray(self.rgba)
        if rgba.ndim != 3 or rgba.shape[2] != 4 or rgba.dtype != np.uint8:
            raise InputError(
                f"posed image rgba must be an (H, W, 4) uint8 array; "
                f"got shape {rgba.shape} dtype {rgba.dtype}"
            )
        if rgba.shape[0] < 1 or rgba.shape[1] < 1:
            raise InputError(f"posed image rgba is empty: shape {rgba.shape}")
        object.__setattr__(self, "rgba", rgba)
        object.__setattr__(self, "K", check_intrinsics(self.K))
        object.__setattr__(self, "cam2asset", check_pose(self.cam2asset))

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return int(self.rgba.shape[1]), int(self.rgba.shape[0])


# ---------------------------------------------------------------------------------------------------------
# Rays
# ---------------------------------------------------------------------------------------------------------
def camera_rays(K: np.ndarray, cam2asset: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """The ray through every pixel centre, in asset coordinates, row-major.

    Args:
        K: ``(3, 3)`` OpenCV intrinsics.
        cam2asset: ``(4, 4)`` OpenCV camera -> asset pose.
        size: ``(W, H)``.

    Returns:
        ``(origins, dirs, z_per_t)``: ``(H * W, 3)`` origins, ``(H * W, 3)`` unit directions and
        ``(H * W,)`` the camera-z depth per metre along the ray (to turn ray depth into z-depth).
    """
    w, h = size
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1)
    d_cam = pix @ np.linalg.inv(K).T
    norm = np.linalg.norm(d_cam, axis=1, keepdims=True)
    d_cam /= norm
    dirs = d_cam @ cam2asset[:3, :3].T
    origins = np.broadcast_to(cam2asset[:3, 3], dirs.shape).copy()
    return origins, dirs, d_cam[:, 2].copy()


def ray_aabb(
    origins: torch.Tensor, dirs: torch.Tensor, aabb: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Slab-method intersection of rays with an axis-aligned box.

    Args:
        origins: ``(R, 3)``.
        dirs: ``(R, 3)`` (need not be unit; ``t`` is in units of ``|dir|``).
        aabb: ``(2, 3)`` ``[min, max]``.

    Returns:
        ``(t_near, t_far, hit)``: ``(R,)`` entry and exit parameters (``t_near >= 0``: a camera inside
        the box starts at its centre) and ``(R,)`` bool, true where the ray meets the box ahead.
    """
    # A zero component would divide by zero; a tiny one gives +-inf slabs, which the min/max handle.
    safe = torch.where(dirs.abs() < 1e-12, torch.full_like(dirs, 1e-12), dirs)
    inv = 1.0 / safe
    t0 = (aabb[0] - origins) * inv
    t1 = (aabb[1] - origins) * inv
    t_near = torch.minimum(t0, t1).amax(dim=1).clamp_min(0.0)
    t_far = torch.maximum(t0, t1).amin(dim=1)
    return t_near, t_far, t_far > t_near


def sh_basis(dirs: torch.Tensor, degree: int) -> torch.Tensor:
    """Real spherical harmonics of unit directions up to ``degree`` (0..3).

    Args:
        dirs: ``(N, 3)`` unit vectors.
        degree: highest band.

    Returns:
        ``(N, (degree + 1) ** 2)``.
    """
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, _SH_C0)]
    if degree >= 1:
        out += [-_SH_C1 * y, _SH_C1 * z, -_SH_C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [
            _SH_C2[0] * x * y,
            _SH_C2[1] * y * z,
            _SH_C2[2] * (2.0 * zz - xx - yy),
            _SH_C2[3] * x * z,
            _SH_C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            _SH_C3[0] * y * (3.0 * xx - yy),
            _SH_C3[1] * x * y * z,
            _SH_C3[2] * y * (4.0 * zz - xx - yy),
            _SH_C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
            _SH_C3[4] * x * (4.0 * zz - xx - yy),
            _SH_C3[5] * z * (xx - yy),
            _SH_C3[6] * x * (xx - 3.0 * yy),
        ]
    return torch.stack(out, dim=-1)


class _TruncExp(torch.autograd.Function):
    """``exp`` with its input clamped, forward and backward: instant-NGP's density activation."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x)
        return torch.exp(x.clamp(max=DENSITY_EXP_CLAMP))

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> torch.Tensor:
        (x,) = ctx.saved_tensors
        return grad * torch.exp(x.clamp(-DENSITY_EXP_CLAMP, DENSITY_EXP_CLAMP))


def _exclusive_cumsum(x: torch.Tensor) -> torch.Tensor:
    """Cumulative sum along the last axis that starts at 0 (no ``inf - inf`` for opaque samples)."""
    return torch.cat([torch.zeros_like(x[..., :1]), x[..., :-1]], dim=-1).cumsum(dim=-1)


def distortion_loss(weights: torch.Tensor, t: torch.Tensor, interval: float) -> torch.Tensor:
    """mip-NeRF 360's distortion loss of each ray: small when its weight sits in one short interval.

    ``sum_ij w_i w_j |t_i - t_j| + 1/3 sum_i w_i^2 interval``, the double sum in O(S) with prefix
    sums over the sorted samples: ``2 sum_i w_i (t_i W_{<i} - (wt)_{<i})``. Without it a briefly
    trained field leaves a fog around surfaces, which blurs depth and makes every ray cost more samples.

    Args:
        weights: ``(R, S)`` compositing weights.
        t: ``(R, S)`` sample positions, increasing along each ray (here in box diagonals).
        interval: length of one sample interval, in the units of ``t``.

    Returns:
        ``(R,)``.
    """
    w_before = _exclusive_cumsum(weights)
    wt_before = _exclusive_cumsum(weights * t)
    pairs = 2.0 * (weights * (t * w_before - wt_before)).sum(dim=-1)
    return pairs + (weights * weights).sum(dim=-1) * (interval / 3.0)


@dataclass
class _UnitRays:
    """Rays of one batch: ``(R, 3)`` origins and directions in unit-cube coordinates (directions scaled
    so that ``t`` stays in metres) and the ``(R, 3)`` unit view directions in the asset frame."""

    origins: torch.Tensor
    dirs: torch.Tensor
    view_dirs: torch.Tensor


@dataclass
class RayRender:
    """What :meth:`RadianceField.render_rays` returns for ``R`` rays.

    Attributes:
        rgb: ``(R, 3)`` premultiplied colour (composited over black).
        alpha: ``(R,)`` accumulated opacity in [0, 1].
        depth: ``(R,)`` expected distance along the ray (metres), ``sum w t / alpha``; 0 where alpha is 0.
        n_evaluated: network evaluations (samples that were not skipped).
        n_candidates: samples inside the box before occupancy skipping and early stopping.
    """

    rgb: torch.Tensor
    alpha: torch.Tensor
    depth: torch.Tensor
    n_evaluated: int
    n_candidates: int
    distortion: torch.Tensor | None = None
    """``(R,)`` mip-NeRF 360 distortion of each ray's weights (training marches only)."""


@dataclass
class TrainReport:
    """How a :func:`train_field` run went (kept on the field as ``field.train_report``, not saved)."""

    steps: int
    seconds: float
    """Wall-clock time of the whole call."""
    cpu_seconds: float
    """CPU time of the process meanwhile (all threads): on a shared machine, the part that is ours."""
    losses: list[float]
    n_rays: int
    stopped_early: bool
    alpha_outside_aabb: float
    """Share of opaque training pixels whose ray misses the box (a box too small if well above 0)."""
    occupancy_fraction: float
    checks: list[tuple[int, float, float]] = field(default_factory=list)
    """``(step, seconds, PSNR dB)`` of each check against the check views (``target_psnr_db``)."""
    reached_target: bool = False


# ---------------------------------------------------------------------------------------------------------
# The field
# ---------------------------------------------------------------------------------------------------------
class RadianceField(nn.Module):
    """Hash-encoded radiance field of one asset over its AABB (see the module docstring).

    Args:
        aabb: ``(2, 3)`` the asset's axis-aligned box in asset coordinates (metres).
        config: architecture and training settings.
    """

    def __init__(self, aabb: Any, config: FieldConfig | dict[str, Any] | None = None) -> None:
        super().__init__()
        self.config = FieldConfig.parse(config)
        box = check_aabb(aabb)
        self.asset_aabb = box
        pad = AABB_PADDING * (box[1] - box[0])
        self.register_buffer(
            "aabb", torch.tensor(np.stack([box[0] - pad, box[1] + pad]), dtype=torch.float32)
        )
        cfg = self.config
        generator = torch.Generator().manual_seed(cfg.seed)
        self.encoding = HashEncoding(
            cfg.n_levels,
            cfg.log2_table_size,
            cfg.features_per_level,
            cfg.base_resolution,
            cfg.finest_resolution,
            generator=generator,
        )
        # nn.Linear draws from the global generator: fork it so that building a field neither depends
        # on nor disturbs the caller's random state.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.density_mlp = nn.Sequential(
                nn.Linear(self.encoding.output_dim, cfg.hidden_dim),
                nn.ReLU(),
                nn.Linear(cfg.hidden_dim, 1 + cfg.geo_feat_dim),
            )
            n_dir = 0 if cfg.view_sh_degree is None else (cfg.view_sh_degree + 1) ** 2
            self.color_mlp = nn.Sequential(
                nn.Linear(cfg.geo_feat_dim + n_dir, cfg.hidden_dim),
                nn.ReLU(),
                nn.Linear(cfg.hidden_dim, cfg.hidden_dim),
                nn.ReLU(),
                nn.Linear(cfg.hidden_dim, 3),
            )
        g = cfg.occupancy_resolution
        self.register_buffer("occupancy", torch.ones(g, g, g, dtype=torch.bool))
        # Training state only (not saved): the moving maximum of each cell's density.
        self.register_buffer("occupancy_density", torch.zeros(g, g, g), persistent=False)
        self.train_report: TrainReport | None = None

    # ----- geometry helpers
    @property
    def diagonal(self) -> float:
        """Length of the (padded) box diagonal, metres."""
        return float(torch.linalg.norm(self.aabb[1] - self.aabb[0]))

    @property
    def step_size(self) -> float:
        """Distance between samples along a ray, metres."""
        return self.diagonal / self.config.samples_per_ray

    @property
    def occupancy_fraction(self) -> float:
        """Share of occupancy cells marked occupied."""
        return float(self.occupancy.float().mean())

    def to_unit(self, points: torch.Tensor) -> torch.Tensor:
        """``(..., 3)`` asset coordinates -> ``(..., 3)`` coordinates in the unit cube of the box."""
        return (points - self.aabb[0]) / (self.aabb[1] - self.aabb[0])

    # ----- the network
    def _query_unit(
        self, unit: torch.Tensor, dirs: torch.Tensor | None, need_color: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Normalised density and colour at unit-cube points.

        Args:
            unit: ``(N, 3)`` in ``[0, 1]^3``.
            dirs: ``(N, 3)`` unit view directions (used only with ``view_sh_degree``).
            need_color: skip the colour MLP when false.

        Returns:
            ``(sigma_unit, rgb)``: ``(N,)`` density per box diagonal, ``(N, 3)`` colour in [0, 1] or None.
        """
        h = self.density_mlp(self.encoding(unit))
        sigma = _TruncExp.apply(h[:, 0])
        if not need_color:
            return sigma, None
        feats = h[:, 1:]
        if self.config.view_sh_degree is not None:
            if dirs is None:
                raise InputError("this radiance field is view-dependent: a view direction is needed")
            feats = torch.cat([feats, sh_basis(dirs, self.config.view_sh_degree)], dim=-1)
        return sigma, torch.sigmoid(self.color_mlp(feats))

    def query(
        self, points: torch.Tensor, dirs: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Density and colour at asset-frame points.

        Args:
            points: ``(N, 3)`` asset coordinates (metres).
            dirs: ``(N, 3)`` view directions (asset frame), needed only by view-dependent fields.

        Returns:
            ``(sigma, rgb)``: ``(N,)`` density per metre (0 outside the box), ``(N, 3)`` colour in [0, 1].
        """
        if points.ndim != 2 or points.shape[1] != 3:
            raise InputError(f"query points must have shape (N, 3); got {tuple(points.shape)}")
        unit = self.to_unit(points.to(self.aabb))
        inside = ((unit >= 0.0) & (unit <= 1.0)).all(dim=-1).to(unit.dtype)
        if dirs is not None:
            dirs = nn.functional.normalize(dirs.to(unit), dim=-1)
        sigma, rgb = self._query_unit(unit, dirs)
        return sigma * inside / self.diagonal, rgb

    # ----- occupancy
    @torch.no_grad()
    def update_occupancy(self, generator: torch.Generator | None = None, fraction: float = 1.0) -> float:
        """Refresh the occupancy grid from the current density.

        A random ``fraction`` of the cells is evaluated at a jittered point inside each; every cell's
        moving maximum decays by ``occupancy_decay`` and takes the max with its new value; a cell is
        occupied when its value exceeds ``min(mean, threshold)`` (the mean keeps the grid from emptying
        while the field is young); ``occupancy_dilation`` grows the occupied regions. Returns the
        occupied fraction.
        """
        cfg = self.config
        g = cfg.occupancy_resolution
        n_cells = g**3
        device = self.aabb.device
        if fraction >= 1.0:
            cells = torch.arange(n_cells, device=device)
        else:
            cells = torch.randint(n_cells, (max(1, int(n_cells * fraction)),), generator=generator)
            cells = cells.to(device)
        ijk = torch.stack([cells // (g * g), (cells // g) % g, cells % g], dim=1).float()
        jitter = torch.rand(ijk.shape, generator=generator).to(device)
        unit = (ijk + jitter) / g
        sigma = torch.cat(
            [self._query_unit(chunk, None, need_color=False)[0] for chunk in unit.split(QUERY_CHUNK)]
        )
        grid = self.occupancy_density.view(-1)
        grid.mul_(cfg.occupancy_decay)
        grid[cells] = torch.maximum(grid[cells], sigma)
        # Threshold on the opacity of one sampling step: sigma_unit * (step / diagonal) > -ln(1 - a).
        threshold = -math.log(1.0 - cfg.occupancy_threshold) * cfg.samples_per_ray
        occupied = self.occupancy_density > min(float(self.occupancy_density.mean()), threshold)
        if cfg.occupancy_dilation:
            size = 2 * cfg.occupancy_dilation + 1
            grown = nn.functional.max_pool3d(occupied[None, None].float(), size, stride=1, padding=size // 2)
            occupied = grown[0, 0] > 0
        self.occupancy.copy_(occupied)
        return self.occupancy_fraction

    # ----- volume rendering
    def _sample_ts(
        self, t_near: torch.Tensor, perturb: bool, generator: torch.Generator | None
    ) -> torch.Tensor:
        """``(R, S)`` sample distances: one per interval of length ``step_size`` from ``t_near``."""
        n = self.config.samples_per_ray
        idx = torch.arange(n, device=t_near.device, dtype=t_near.dtype)
        if perturb:
            offset = torch.rand((t_near.shape[0], n), generator=generator).to(t_near)
        else:
            offset = torch.full((1, n), 0.5, device=t_near.device, dtype=t_near.dtype)
        return t_near[:, None] + (idx + offset) * self.step_size

    def render_rays(
        self,
        origins: torch.Tensor,
        dirs: torch.Tensor,
        *,
        perturb: bool = False,
        generator: torch.Generator | None = None,
        use_occupancy: bool = True,
        early_stop: bool | None = None,
    ) -> RayRender:
        """Volume-render ``R`` rays.

        Args:
            origins: ``(R, 3)`` asset coordinates.
            dirs: ``(R, 3)`` directions (normalised here).
            perturb: stratified random sample positions (training) instead of interval centres.
            generator: random generator for ``perturb``.
            use_occupancy: skip samples in empty occupancy cells.
            early_stop: stop rays whose transmittance fell below :data:`EARLY_STOP_TRANSMITTANCE`;
                default: when autograd is off (it needs the rendering to be done in rounds).

        Returns:
            :class:`RayRender`.
        """
        if origins.ndim != 2 or origins.shape[1] != 3 or dirs.shape != origins.shape:
            raise InputError(
                "rays must be origins (R, 3) and dirs (R, 3); "
                f"got {tuple(origins.shape)}, {tuple(dirs.shape)}"
            )
        origins = origins.to(self.aabb)
        dirs = nn.functional.normalize(dirs.to(self.aabb), dim=-1)
        if early_stop is None:
            early_stop = not torch.is_grad_enabled()
        t_near, t_far, hit = ray_aabb(origins, dirs, self.aabb)
        t = self._sample_ts(t_near, perturb, generator)  # (R, S)
        valid = hit[:, None] & (t < t_far[:, None])
        n_candidates = int(valid.sum())
        # Rays in unit-cube coordinates: a sample is then one multiply-add away from its cell.
        extent = self.aabb[1] - self.aabb[0]
        rays = _UnitRays(self.to_unit(origins), dirs / extent, dirs)
        if use_occupancy:
            valid &= self._occupied_samples(rays, t)
        march = self._march_rounds if early_stop else self._march_all
        return march(rays, t, valid, n_candidates)

    def _occupied_samples(self, rays: _UnitRays, t: torch.Tensor) -> torch.Tensor:
        """``(R, S)`` bool: sample ``t`` of each ray lies in an occupied cell (samples outside the box are
        clamped to its border cells; the caller masks them anyway)."""
        g = self.config.occupancy_resolution
        cell = torch.addcmul(rays.origins[:, None] * g, t[..., None], rays.dirs[:, None] * g)
        cell = cell.to(torch.int32).clamp_(0, g - 1)
        flat = (cell[..., 0] * g + cell[..., 1]) * g + cell[..., 2]
        return self.occupancy.view(-1)[flat.long()]

    def _composite(
        self, tau: torch.Tensor, rgb: torch.Tensor, t: torch.Tensor, light: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Alpha compositing of ``(R, S)`` optical depths ``tau`` with ``(R, S, 3)`` colours.

        ``light`` ``(R,)`` is the transmittance before the first sample (rounds of a march). Returns the
        premultiplied colour ``(R, 3)``, the opacity ``(R,)``, ``sum w t`` ``(R,)``, the
        transmittance after the last sample ``(R,)`` and the weights ``(R, S)``.
        """
        alpha = 1.0 - torch.exp(-tau)
        trans = torch.exp(-_exclusive_cumsum(tau))
        if light is not None:
            trans = trans * light[:, None]
        weights = alpha * trans
        color = (weights[..., None] * rgb).sum(dim=1)
        light_after = trans[:, -1] * (1.0 - alpha[:, -1])
        return color, weights.sum(dim=1), (weights * t).sum(dim=1), light_after, weights

    def _query_samples(
        self, rays: _UnitRays, ray_index: torch.Tensor, t: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Optical depth per sample interval ``(N,)`` and colour ``(N, 3)`` at distance ``t`` ``(N,)``
        along rays ``ray_index`` ``(N,)``."""
        unit = torch.addcmul(rays.origins[ray_index], t[:, None], rays.dirs[ray_index])
        view_dirs = rays.view_dirs[ray_index] if self.config.view_sh_degree is not None else None
        sigma, rgb = self._query_unit(unit, view_dirs)
        assert rgb is not None
        return sigma / self.config.samples_per_ray, rgb

    def _march_all(
        self, rays: _UnitRays, t: torch.Tensor, valid: torch.Tensor, n_candidates: int
    ) -> RayRender:
        """Evaluate every valid sample at once (differentiable; used for training)."""
        ri, si = valid.nonzero(as_tuple=True)
        tau_s, rgb = self._query_samples(rays, ri, t[ri, si])
        tau = torch.zeros(t.shape, dtype=t.dtype, device=t.device).index_put((ri, si), tau_s)
        colors = torch.zeros((*t.shape, 3), dtype=t.dtype, device=t.device).index_put((ri, si), rgb)
        color, acc, wt, _, weights = self._composite(tau, colors, t)
        depth = torch.where(acc > 0, wt / acc.clamp_min(1e-10), torch.zeros_like(acc))
        distortion = distortion_loss(weights, t / self.diagonal, 1.0 / self.config.samples_per_ray)
        return RayRender(color, acc, depth, int(ri.numel()), n_candidates, distortion)

    def _march_rounds(
        self, rays: _UnitRays, t: torch.Tensor, valid: torch.Tensor, n_candidates: int
    ) -> RayRender:
        """Evaluate valid samples in rounds of :data:`RENDER_GROUP` per ray, nearest first, dropping rays
        that have become opaque (early stopping)."""
        n_rays, device, dtype = t.shape[0], t.device, t.dtype
        # Compact each ray's valid samples to the front of a table once, so that a round reads only
        # (active rays, group) entries instead of scanning all S samples of every active ray.
        n_valid = valid.sum(dim=1)
        ri, si = valid.nonzero(as_tuple=True)
        rank = valid.cumsum(dim=1)[ri, si] - 1
        width = int(n_valid.max()) if n_rays else 0
        width = -(-width // RENDER_GROUP) * RENDER_GROUP  # whole rounds
        compact_t = torch.zeros(n_rays, width, dtype=dtype, device=device)
        compact_t[ri, rank] = t[ri, si]
        light = torch.ones(n_rays, dtype=dtype, device=device)
        color = torch.zeros(n_rays, 3, dtype=dtype, device=device)
        acc = torch.zeros(n_rays, dtype=dtype, device=device)
        wt = torch.zeros(n_rays, dtype=dtype, device=device)
        stopped = torch.zeros(n_rays, dtype=torch.bool, device=device)
        slots = torch.arange(RENDER_GROUP, device=device)
        active = (n_valid > 0).nonzero(as_tuple=True)[0]
        n_evaluated = 0
        for start in range(0, width, RENDER_GROUP):
            if not active.numel():
                break
            ts = compact_t[active, start : start + RENDER_GROUP]  # (A, G)
            present = (start + slots) < n_valid[active, None]
            ai, gi = present.nonzero(as_tuple=True)
            tau_s, rgb = self._query_samples(rays, active[ai], ts[ai, gi])
            n_evaluated += int(ai.numel())
            tau = torch.zeros(ts.shape, dtype=dtype, device=device)
            tau[ai, gi] = tau_s
            cols = torch.zeros((*ts.shape, 3), dtype=dtype, device=device)
            cols[ai, gi] = rgb
            c, a, d, light_after, _ = self._composite(tau, cols, ts, light[active])
            color[active] += c
            acc[active] += a
            wt[active] += d
            light[active] = light_after
            opaque = light_after <= EARLY_STOP_TRANSMITTANCE
            stopped[active[opaque]] = True
            active = active[~opaque & (n_valid[active] > start + RENDER_GROUP)]
        # A stopped ray is taken as opaque: the light it had left would meet more of the same surface,
        # so its colour and depth keep their weighted means and its opacity becomes 1.
        scale = torch.where(stopped, 1.0 / acc.clamp_min(1e-10), torch.ones_like(acc))
        color, acc, wt = color * scale[:, None], acc * scale, wt * scale
        depth = torch.where(acc > 0, wt / acc.clamp_min(1e-10), torch.zeros_like(acc))
        return RayRender(color, acc.clamp(0.0, 1.0), depth, n_evaluated, n_candidates)

    @torch.no_grad()
    def render(
        self, K: Any, cam2asset: Any, size: Any, *, use_occupancy: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Render an image of the asset.

        Args:
            K: ``(3, 3)`` OpenCV intrinsics.
            cam2asset: ``(4, 4)`` OpenCV camera -> asset pose.
            size: ``(w, h)`` pixels.
            use_occupancy: skip empty space (off only to measure what it saves).

        Returns:
            ``(rgba, depth)``: ``(h, w, 4)`` uint8 with straight colour, and ``(h, w)`` float32 metres
            along the optical axis, 0 where alpha < :data:`DEPTH_MIN_ALPHA`.
        """
        k = check_intrinsics(K)
        pose = check_pose(cam2asset)
        w, h = check_size(size)
        rgb, alpha, depth, _ = self._render_image(k, pose, (w, h), use_occupancy)
        straight = np.where(alpha[:, None] > 0, rgb / np.maximum(alpha[:, None], 1e-8), 0.0)
        rgba = np.concatenate([straight, alpha[:, None]], axis=1)
        rgba = np.clip(np.rint(rgba * 255.0), 0, 255).astype(np.uint8).reshape(h, w, 4)
        return rgba, depth.reshape(h, w)

    @torch.no_grad()
    def _render_image(
        self, K: np.ndarray, pose: np.ndarray, size: tuple[int, int], use_occupancy: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """Premultiplied ``(H*W, 3)`` colour, ``(H*W,)`` alpha, ``(H*W,)`` z-depth and the number of
        network evaluations of one image (validated inputs)."""
        origins, dirs, z_per_t = camera_rays(K, pose, size)
        n = origins.shape[0]
        rgb = np.zeros((n, 3), np.float32)
        alpha = np.zeros(n, np.float32)
        depth = np.zeros(n, np.float32)
        o_t = torch.from_numpy(origins).to(self.aabb)
        d_t = torch.from_numpy(dirs).to(self.aabb)
        # Rays that miss the box cost nothing: only the hits are rendered.
        _, _, hit = ray_aabb(o_t, d_t, self.aabb)
        hit_idx = hit.nonzero(as_tuple=True)[0]
        n_eval = 0
        with _eval_mode(self):
            for chunk in hit_idx.split(RENDER_CHUNK_RAYS):
                out = self.render_rays(o_t[chunk], d_t[chunk], use_occupancy=use_occupancy, early_stop=True)
                idx = chunk.cpu().numpy()
                rgb[idx] = out.rgb.cpu().numpy()
                alpha[idx] = out.alpha.cpu().numpy()
                depth[idx] = out.depth.cpu().numpy()
                n_eval += out.n_evaluated
        depth = np.where(alpha >= DEPTH_MIN_ALPHA, depth * z_per_t, 0.0).astype(np.float32)
        return rgb, alpha, depth, n_eval

    def render_view(
        self,
        view: View | dict[str, Any],
        size: Any,
        fov_deg: float = DEFAULT_FOV_DEG,
        frame: AssetFrame | dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`render` from an orbit :class:`~chatstitch.tools.view.View` with a pinhole of
        ``fov_deg`` across the image's shorter side (:func:`intrinsics_for_fov`)."""
        w, h = check_size(size)
        return self.render(intrinsics_for_fov((w, h), fov_deg), view_camera_pose_cv(view, frame), (w, h))

    # ----- persistence
    def save(self, path: str | Path) -> Path:
        """Write the field (weights, occupancy bitfield, config, AABB, format version) to ``path``.

        The file is written to a temporary name and renamed, so a crash never leaves half a file.
        """
        path = Path(path)
        payload = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "config": self.config.model_dump(),
            "aabb": self.asset_aabb.tolist(),
            "state": {k: v.detach().cpu().clone() for k, v in self.state_dict().items()},
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        os.close(fd)
        try:
            torch.save(payload, tmp)
            os.chmod(tmp, 0o644)  # mkstemp makes it private; a field is shipped and shared like a mesh
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        return path

    @classmethod
    def load(cls, path: str | Path) -> RadianceField:
        """Read a field written by :meth:`save`.

        Raises:
            InputError: the file is missing, is not a radiance field, has another format version, or
                its weights do not match its config (never a silently random field).
        """
        path = Path(path)
        if not path.is_file():
            raise InputError(f"radiance field file {path} does not exist")
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # any unreadable file: pickle, zip and torch errors alike
            raise InputError(
                f"radiance field file {path} cannot be read ({type(exc).__name__}); it is corrupt or not a "
                "saved field: train and save it again"
            ) from None
        if not isinstance(payload, dict) or payload.get("format") != FORMAT_NAME:
            raise InputError(f"{path} is not a ChatStitch radiance field (no '{FORMAT_NAME}' header)")
        version = payload.get("version")
        if version != FORMAT_VERSION:
            raise InputError(
                f"radiance field {path} has format version {version!r}; this ChatStitch reads version "
                f"{FORMAT_VERSION}: train the field again"
            )
        config = payload.get("config")
        if not isinstance(config, dict):
            raise InputError(f"radiance field {path} has no config")
        try:
            field_ = cls(payload.get("aabb"), FieldConfig.parse(config))
        except InputError as exc:
            raise InputError(f"radiance field {path}: {exc}") from None
        state = payload.get("state")
        if not isinstance(state, dict):
            raise InputError(f"radiance field {path} has no weights")
        _check_state(path, field_.state_dict(), state)
        field_.load_state_dict(state, strict=True)
        field_.eval()
        return field_


@contextlib.contextmanager
def _eval_mode(module: nn.Module) -> Iterator[None]:
    was_training = module.training
    module.eval()
    try:
        yield
    finally:
        module.train(was_training)


def _check_state(path: Path, expected: dict[str, torch.Tensor], state: dict[str, Any]) -> None:
    """Refuse weights whose names, shapes, dtypes or values do not fit the field built from the config."""
    missing = sorted(set(expected) - set(state))
    extra = sorted(set(state) - set(expected))
    if missing or extra:
        raise InputError(
            f"radiance field {path}: weights do not match its config (missing {missing}, extra {extra})"
        )
    for name, ref in expected.items():
        value = state[name]
        if not isinstance(value, torch.Tensor):
            raise InputError(f"radiance field {path}: weight {name} is not a tensor")
        if value.shape != ref.shape or value.dtype != ref.dtype:
            raise InputError(
                f"radiance field {path}: weight {name} has shape {tuple(value.shape)} {value.dtype}, "
                f"its config needs {tuple(ref.shape)} {ref.dtype}"
            )
        if value.is_floating_point() and not torch.isfinite(value).all():
            raise InputError(f"radiance field {path}: weight {name} has values that are not finite numbers")


# ---------------------------------------------------------------------------------------------------------
# Training
# ---------------------------------------------------------------------------------------------------------
@contextlib.contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    """Use ``n`` torch CPU threads inside the block, then restore the caller's setting."""
    if n is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@dataclass
class _RaySet:
    """All training rays that meet the box: ``(M, 3)`` origins and unit dirs, ``(M, 3)`` straight
    colour and ``(M,)`` alpha in [0, 1]."""

    origins: torch.Tensor
    dirs: torch.Tensor
    rgb: torch.Tensor
    alpha: torch.Tensor
    alpha_outside: float = field(default=0.0)


def _training_rays(views: Sequence[PosedImage], aabb: torch.Tensor) -> _RaySet:
    """Rays of every pixel of every view, keeping those that meet the box (the others cannot teach
    anything: the field is transparent outside its box)."""
    parts: list[tuple[torch.Tensor, ...]] = []
    opaque_total = 0.0
    opaque_outside = 0.0
    for view in views:
        origins, dirs, _ = camera_rays(view.K, view.cam2asset, view.size)
        o = torch.from_numpy(origins).float()
        d = torch.from_numpy(dirs).float()
        rgba = torch.from_numpy(view.rgba.reshape(-1, 4)).float() / 255.0
        _, _, hit = ray_aabb(o, d, aabb)
        opaque = rgba[:, 3]
        opaque_total += float(opaque.sum())
        opaque_outside += float(opaque[~hit].sum())
        parts.append((o[hit], d[hit], rgba[hit, :3], rgba[hit, 3]))
    origins, dirs, rgb, alpha = (torch.cat(p) for p in zip(*parts))
    return _RaySet(origins, dirs, rgb, alpha, opaque_outside / max(opaque_total, 1e-9))


def _backgrounds(kind: str, n: int, generator: torch.Generator) -> torch.Tensor:
    """``(n, 3)`` background colours for one batch."""
    if kind == "random":
        return torch.rand(n, 3, generator=generator)
    value = 1.0 if kind == "white" else 0.0
    return torch.full((n, 3), value)


def _check_views(views: Any) -> list[PosedImage]:
    if not isinstance(views, Sequence) or isinstance(views, (str, bytes)) or not views:
        raise InputError("views must be a non-empty list of PosedImage")
    for i, view in enumerate(views):
        if not isinstance(view, PosedImage):
            raise InputError(f"views[{i}] is a {type(view).__name__}, not a PosedImage")
    return list(views)


def train_field(
    views: Sequence[PosedImage],
    aabb: Any,
    config: FieldConfig | dict[str, Any] | None = None,
    progress: bool = True,
    check_views: Sequence[PosedImage] | None = None,
) -> RadianceField:
    """Fit a :class:`RadianceField` to posed RGBA images of one asset.

    Each step draws ``batch_rays`` rays (uniformly among the training rays that meet the box) and a
    background per ray (``train_background``: random by default, so that opacity must be learned
    rather than painted in); the target is the image colour composited over that background
    (``rgb * alpha + bg * (1 - alpha)``), the prediction ``rgb_field + bg * (1 - alpha_field)``; the
    loss is their MSE + ``distortion_loss_weight`` * distortion [+ ``alpha_loss_weight`` * MSE of
    the alphas]. Adam (instant-NGP's betas and eps), learning rate decaying exponentially to
    ``lr * lr_final_factor``; after ``occupancy_warmup_steps`` the occupancy grid is refreshed every
    ``occupancy_update_every`` steps (all cells the first time, then ``occupancy_update_fraction``),
    and once more, fully, at the end. Deterministic for a seed on one machine and thread count
    (``num_threads``: floating-point sums depend on how work is split). Stops after ``steps``,
    once ``max_seconds`` have passed since the call (views included), or, with ``target_psnr_db``
    and ``check_views``, once the PSNR on those views (:func:`evaluate_field`, every
    ``check_every`` steps) reaches the target: most assets get there well before ``steps``, and a
    check costs one small render per view. Use check views that are not the final held-out ones.

    Args:
        views: the training images.
        aabb: ``(2, 3)`` the asset's axis-aligned box (asset frame, metres).
        config: :class:`FieldConfig` or a mapping of its fields.
        progress: show a progress bar.
        check_views: held-out images for the early stop (``target_psnr_db``).

    Returns:
        The trained field (in eval mode), with ``train_report`` set.
    """
    start_time = time.perf_counter()
    start_cpu = time.process_time()
    views = _check_views(views)
    cfg = FieldConfig.parse(config)
    box = check_aabb(aabb)
    checks_on = cfg.target_psnr_db is not None and bool(check_views)
    checking = _check_views(check_views) if checks_on else []
    checks: list[tuple[int, float, float]] = []
    reached = False
    with _torch_threads(cfg.num_threads):
        model = RadianceField(box, cfg)
        rays = _training_rays(views, model.aabb)
        n_rays = int(rays.origins.shape[0])
        if n_rays == 0:
            raise InputError(f"no pixel of the {len(views)} training views sees the aabb {box.tolist()}")
        generator = torch.Generator().manual_seed(cfg.seed)
        mlp_params = [*model.density_mlp.parameters(), *model.color_mlp.parameters()]
        optimizer = torch.optim.Adam(
            [
                {"params": model.encoding.parameters(), "weight_decay": 0.0},
                {"params": mlp_params, "weight_decay": 1e-6},
            ],
            lr=cfg.lr,
            betas=(0.9, 0.99),
            eps=1e-15,
            foreach=True,  # one kernel per op over all tensors instead of a Python loop over them
        )
        losses: list[float] = []
        stopped_early = False
        model.train()
        from tqdm import tqdm  # only a training run needs it

        bar = tqdm(total=cfg.steps, disable=not progress, desc="radiance field", unit="step")
        for step in range(cfg.steps):
            if cfg.max_seconds is not None and time.perf_counter() - start_time > cfg.max_seconds:
                stopped_early = True
                break
            for group in optimizer.param_groups:
                group["lr"] = cfg.lr * cfg.lr_final_factor ** (step / max(cfg.steps, 1))
            since = step - cfg.occupancy_warmup_steps
            if since >= 0 and since % cfg.occupancy_update_every == 0:
                model.update_occupancy(generator, 1.0 if since == 0 else cfg.occupancy_update_fraction)
            idx = torch.randint(n_rays, (cfg.batch_rays,), generator=generator)
            background = _backgrounds(cfg.train_background, cfg.batch_rays, generator)
            out = model.render_rays(rays.origins[idx], rays.dirs[idx], perturb=True, generator=generator)
            alpha = rays.alpha[idx, None]
            target = rays.rgb[idx] * alpha + background * (1.0 - alpha)
            pred = out.rgb + background * (1.0 - out.alpha[:, None])
            loss = nn.functional.mse_loss(pred, target)
            if cfg.alpha_loss_weight > 0:
                loss = loss + cfg.alpha_loss_weight * nn.functional.mse_loss(out.alpha, rays.alpha[idx])
            if cfg.distortion_loss_weight > 0 and out.distortion is not None:
                loss = loss + cfg.distortion_loss_weight * out.distortion.mean()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))
            bar.update(1)
            if checking and (step + 1) % cfg.check_every == 0:
                psnr = evaluate_field(model, checking).psnr_db
                checks.append((step + 1, time.perf_counter() - start_time, psnr))
                if psnr >= cfg.target_psnr_db:  # type: ignore[operator]
                    reached = True
                    break
            if step % 25 == 0:
                bar.set_postfix(loss=f"{losses[-1]:.4f}", occ=f"{model.occupancy_fraction:.2f}")
        bar.close()
        if losses and not reached:  # the grid must reflect the final density (rendering skips by it);
            model.update_occupancy(generator, 1.0)  # a field stopped at its target ships as it was checked
        model.eval()
    model.train_report = TrainReport(
        steps=len(losses),
        seconds=time.perf_counter() - start_time,
        cpu_seconds=time.process_time() - start_cpu,
        losses=losses,
        n_rays=n_rays,
        stopped_early=stopped_early,
        alpha_outside_aabb=rays.alpha_outside,
        occupancy_fraction=model.occupancy_fraction,
        checks=checks,
        reached_target=reached,
    )
    return model


# ---------------------------------------------------------------------------------------------------------
# Views and evaluation
# ---------------------------------------------------------------------------------------------------------
RenderFn = Callable[[View], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""``render_fn(view) -> (rgba (H, W, 4) uint8, K (3, 3), cam2asset (4, 4) OpenCV)``."""


def scale_intrinsics(K: Any, size: tuple[int, int], new_size: tuple[int, int]) -> np.ndarray:
    """``(3, 3)`` K of the same camera at another image size (pixel centres stay pixel centres:
    ``u' + 0.5 = (u + 0.5) * scale``)."""
    k = check_intrinsics(K).copy()
    (w, h), (nw, nh) = check_size(size), check_size(new_size)
    for row, scale in ((0, nw / w), (1, nh / h)):
        k[row, :2] *= scale
        k[row, 2] = (k[row, 2] + 0.5) * scale - 0.5
    return k


def intrinsics_for_fov(size: tuple[int, int], fov_deg: float = DEFAULT_FOV_DEG) -> np.ndarray:
    """``(3, 3)`` pinhole K with square pixels, ``fov_deg`` across the shorter image side, centred."""
    w, h = check_size(size)
    if not 1.0 <= fov_deg <= 170.0:
        raise InputError(f"fov_deg = {fov_deg} must be in 1..170 degrees")
    f = 0.5 * min(w, h) / math.tan(math.radians(fov_deg) / 2.0)
    return np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])


def framing_distance(
    aabb: Any, fov_deg: float = DEFAULT_FOV_DEG, margin: float = DEFAULT_FRAMING_MARGIN
) -> float:
    """Orbit distance (metres) at which the whole box fits in a ``fov_deg`` view of the asset origin.

    The orbit looks at the asset origin, so the box is bounded by the sphere about the origin through
    its farthest corner; that sphere fits when ``d = margin * r / sin(fov / 2)``.
    """
    box = check_aabb(aabb)
    corners = np.array([[box[i, 0], box[j, 1], box[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    radius = float(np.linalg.norm(corners, axis=1).max())
    return margin * radius / math.sin(math.radians(fov_deg) / 2.0)


def views_around(
    render_fn: RenderFn,
    n_views: int,
    seed: int,
    *,
    aabb: Any = None,
    fov_deg: float = DEFAULT_FOV_DEG,
    elevation_range_deg: tuple[float, float] = DEFAULT_ELEVATION_RANGE_DEG,
    distance_m: float | None = None,
) -> list[PosedImage]:
    """Render ``n_views`` posed images all around an asset.

    Azimuths are stratified over the full turn (one uniform draw in each of ``n_views`` equal
    sectors), elevations uniform in ``elevation_range_deg`` (default 0..40 degrees), at
    :func:`framing_distance` for ``fov_deg`` (``render_fn``'s camera should see at least that much
    across its shorter side) unless ``distance_m`` is given. Another ``seed`` gives other views: use one
    seed for training and another for held-out evaluation.

    Args:
        render_fn: ``View -> (rgba (H, W, 4) uint8, K (3, 3), cam2asset (4, 4) OpenCV)``.
        n_views: how many.
        seed: seeds the draws.
        aabb: ``(2, 3)`` the asset's box, for the framing distance (needed unless ``distance_m``).

    Returns:
        The posed images, their ``view`` set.
    """
    if not isinstance(n_views, int) or n_views < 1:
        raise InputError(f"n_views = {n_views!r} must be a positive whole number")
    lo, hi = (float(v) for v in elevation_range_deg)
    if not -90.0 <= lo <= hi <= 90.0:
        raise InputError(f"elevation_range_deg {elevation_range_deg} must be (low, high) within -90..90")
    if distance_m is None:
        if aabb is None:
            raise InputError("views_around needs the asset's aabb (to frame it) or a distance_m")
        distance = framing_distance(aabb, fov_deg)
    else:
        try:
            distance = float(distance_m)
        except (TypeError, ValueError):
            raise InputError(f"distance_m = {distance_m!r} must be a positive number") from None
        if not (math.isfinite(distance) and distance > 0):
            raise InputError(f"distance_m = {distance_m!r} must be a positive number")
    rng = np.random.default_rng(seed)
    azimuths = -180.0 + 360.0 * (np.arange(n_views) + rng.random(n_views)) / n_views
    elevations = rng.uniform(lo, hi, n_views)
    images = []
    for az, el in zip(azimuths, elevations):
        view = View(azimuth_deg=float(az), elevation_deg=float(el), distance_m=distance)
        rgba, K, pose = render_fn(view)
        images.append(PosedImage(rgba=rgba, K=K, cam2asset=pose, view=view))
    return images


def box_aabb(
    dims: Sequence[float], frame: AssetFrame | dict[str, Any] | None = None, margin: float = 0.1
) -> np.ndarray:
    """``(2, 3)`` asset-frame AABB of an ``(length, width, height)`` box centred at the asset origin
    (the mesh renderer's placement), each side grown by ``margin`` of its extent: the renderer scales a
    mesh by its length only, so its width and height may exceed the box a little."""
    try:
        length, width, height = (float(v) for v in dims)
    except (TypeError, ValueError):
        raise InputError(f"dims must be (length, width, height) in metres; got {dims!r}") from None
    if not all(math.isfinite(v) and v > 0 for v in (length, width, height)):
        raise InputError(f"dims {dims!r} must be three positive lengths in metres")
    f = AssetFrame.parse(frame)
    extent = np.abs(f.forward) * length + np.abs(f.left) * width + np.abs(f.up) * height
    half = 0.5 * (1.0 + 2.0 * margin) * extent
    return np.stack([-half, half])


def mesh_render_fn(
    bank: Any, asset_id: str, size: tuple[int, int] = (128, 128), **render_kwargs: Any
) -> RenderFn:
    """A :data:`RenderFn` that renders an asset-bank mesh with
    :func:`chatstitch.rendering.mesh_renderer.render_asset` (imported here: it needs EGL).

    Unless ``lighting`` is given, the sun is fixed in the asset frame (azimuth 35, elevation 50
    degrees): the renderer's default sun follows the camera, which a diffuse field cannot reproduce.
    """
    from chatstitch.rendering.mesh_renderer import Lighting, render_asset

    w, h = check_size(size)
    render_kwargs.setdefault("lighting", Lighting(sun_azimuth_deg=35.0))

    def render(view: View) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = render_asset(bank, asset_id, view, (w, h), **render_kwargs)
        return out.rgba, out.K, out.cam_to_asset

    return render


ASSET_FIELD_CONFIG: dict[str, Any] = dict(
    log2_table_size=15, target_psnr_db=29.0, check_every=200, num_threads=1
)
"""How ``chatstitch assets build-field`` trains a bank asset (measured on the jeep and the milk truck):
a 2^15 table (2 MB file instead of 4, and faster lookups) and an early stop once two check views
reach 29 dB, which leaves a margin over the 28 dB target on the held-out views. One thread: on a
shared 2-core machine OpenMP's barriers stall when the cores are oversubscribed."""


def build_asset_field(
    bank: Any, asset_id: str, steps: int = 2000, threads: int | None = None, progress: bool = True
) -> tuple[RadianceField, FieldMetrics, float]:
    """Train ``asset_id``'s field from 48 mesh renders (128 px) with :data:`ASSET_FIELD_CONFIG`;
    returns it, its quality on 8 held-out views and the seconds of the whole build (views included).

    The early stop checks 2 other views (another seed), never the held-out ones."""
    start = time.perf_counter()
    entry = bank.get(asset_id)
    aabb = box_aabb((entry.length_m, entry.width_m, entry.height_m), entry.frame)
    render = mesh_render_fn(bank, asset_id, (128, 128))
    train = views_around(render, 48, seed=0, aabb=aabb)
    held_out = views_around(render, 8, seed=1000, aabb=aabb)
    checks = views_around(render, 2, seed=2000, aabb=aabb)
    config = {**ASSET_FIELD_CONFIG, "steps": steps}
    if threads is not None:
        config["num_threads"] = threads
    field_ = train_field(train, aabb, config, progress=progress, check_views=checks)
    seconds = time.perf_counter() - start
    with _torch_threads(field_.config.num_threads):
        metrics = evaluate_field(field_, held_out)
    return field_, metrics, seconds


@dataclass(frozen=True)
class FieldMetrics:
    """Held-out quality of a field (see :func:`evaluate_field`)."""

    psnr_db: float
    """Mean over views of the PSNR of RGB composited over :data:`EVAL_BACKGROUND`."""
    baseline_psnr_db: float
    """The same for the best flat-colour image (each view's mean composited colour)."""
    object_psnr_db: float
    """PSNR over only the pixels where the target or the prediction is opaque (the background, which
    is easy, left out)."""
    alpha_iou: float
    """IoU of ``alpha >= 0.5`` masks, pooled over the views."""
    n_views: int


def _psnr(mse: float) -> float:
    return float("inf") if mse <= 0 else -10.0 * math.log10(mse)


def evaluate_field(
    field_: RadianceField,
    views: Sequence[PosedImage],
    background: tuple[float, float, float] = EVAL_BACKGROUND,
) -> FieldMetrics:
    """Render each view's camera and compare with its image (see :class:`FieldMetrics`)."""
    views = _check_views(views)
    bg = np.asarray(background, dtype=np.float64).reshape(1, 1, 3)
    psnrs, baselines = [], []
    obj_se, obj_n = 0.0, 0
    inter, union = 0, 0
    for view in views:
        rgba, _ = field_.render(view.K, view.cam2asset, view.size)
        pred = _composite(rgba, bg)
        target = _composite(view.rgba, bg)
        psnrs.append(_psnr(float(np.mean((pred - target) ** 2))))
        flat = target.reshape(-1, 3).mean(axis=0)
        baselines.append(_psnr(float(np.mean((target - flat) ** 2))))
        pred_mask = rgba[..., 3] >= IOU_ALPHA * 255
        true_mask = view.rgba[..., 3] >= IOU_ALPHA * 255
        inter += int((pred_mask & true_mask).sum())
        union += int((pred_mask | true_mask).sum())
        region = pred_mask | true_mask
        obj_se += float(((pred - target) ** 2)[region].sum())
        obj_n += int(region.sum()) * 3
    return FieldMetrics(
        psnr_db=float(np.mean(psnrs)),
        baseline_psnr_db=float(np.mean(baselines)),
        object_psnr_db=_psnr(obj_se / max(obj_n, 1)),
        alpha_iou=inter / union if union else 1.0,
        n_views=len(views),
    )


def _composite(rgba: np.ndarray, bg: np.ndarray) -> np.ndarray:
    """``(H, W, 4)`` uint8 straight RGBA over ``(1, 1, 3)`` background -> ``(H, W, 3)`` float in [0, 1]."""
    x = rgba.astype(np.float64) / 255.0
    return x[..., :3] * x[..., 3:] + bg * (1.0 - x[..., 3:])


# ---------------------------------------------------------------------------------------------------------
# An analytic test object and the benchmark
# ---------------------------------------------------------------------------------------------------------
ANALYTIC_AABB = np.array([[-0.8, -0.4, -0.35], [0.8, 0.4, 0.65]])
"""Box of :func:`analytic_render_fn`'s object (asset frame, +x forward, +z up)."""
_ANALYTIC_SPHERES = (  # centre, radius, RGB
    ((0.35, 0.0, 0.35), 0.3, (0.85, 0.15, 0.1)),
    ((-0.45, 0.05, 0.3), 0.25, (0.15, 0.3, 0.9)),
)
_ANALYTIC_BOX = ((-0.8, -0.4, -0.35), (0.8, 0.4, 0.05))
_ANALYTIC_LIGHT = np.array([0.3, 0.5, 1.0]) / np.linalg.norm([0.3, 0.5, 1.0])


def _shade(normal: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Lambert + ambient, fixed light in the asset frame (so colour does not depend on the view)."""
    lambert = np.clip(normal @ _ANALYTIC_LIGHT, 0.0, 1.0)[:, None]
    return base * (0.35 + 0.65 * lambert)


def ray_cast_analytic(origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ray cast of the analytic object: a striped box (the "body") and two shaded spheres.

    Args:
        origins: ``(N, 3)``; dirs: ``(N, 3)`` unit, asset frame.

    Returns:
        ``(rgb, t)``: ``(N, 3)`` colour in [0, 1] and ``(N,)`` hit distance (inf on a miss).
    """
    n = origins.shape[0]
    best_t = np.full(n, np.inf)
    rgb = np.zeros((n, 3))
    for centre, radius, colour in _ANALYTIC_SPHERES:
        oc = origins - np.asarray(centre)
        b = np.einsum("ij,ij->i", oc, dirs)
        c = np.einsum("ij,ij->i", oc, oc) - radius**2
        disc = b * b - c
        t = np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
        t = np.where(t > 0, t, np.inf)
        closer = t < best_t
        normal = (oc + t[:, None] * dirs) / radius
        rgb[closer] = _shade(normal[closer], np.asarray(colour))
        best_t[closer] = t[closer]
    lo, hi = (np.asarray(v) for v in _ANALYTIC_BOX)
    safe = np.where(np.abs(dirs) < 1e-12, 1e-12, dirs)
    t0, t1 = (lo - origins) / safe, (hi - origins) / safe
    t_in = np.minimum(t0, t1).max(axis=1)
    t_out = np.maximum(t0, t1).min(axis=1)
    t = np.where((t_out >= t_in) & (t_in > 0), t_in, np.inf)
    closer = t < best_t
    if closer.any():
        hit = origins[closer] + t[closer, None] * dirs[closer]
        face = np.argmax(np.minimum(t0, t1)[closer], axis=1)  # the slab entered last is the face hit
        normal = np.zeros_like(hit)
        normal[np.arange(hit.shape[0]), face] = -np.sign(dirs[closer][np.arange(hit.shape[0]), face])
        stripes = (np.floor(hit[:, 0] / 0.2) % 2)[:, None]  # 20 cm stripes along the body
        base = np.where(stripes > 0, [0.2, 0.7, 0.25], [0.9, 0.8, 0.2])
        rgb[closer] = _shade(normal, base)
        best_t[closer] = t[closer]
    return rgb, best_t


def analytic_render_fn(size: tuple[int, int] = (128, 128), fov_deg: float = DEFAULT_FOV_DEG) -> RenderFn:
    """A ``render_fn`` for :func:`views_around` that ray-casts the analytic object exactly.

    Pixels are binary (alpha 0 or 255, no anti-aliasing), cameras are :func:`intrinsics_for_fov`.
    """
    w, h = check_size(size)
    K = intrinsics_for_fov((w, h), fov_deg)

    def render(view: View) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pose = view_camera_pose_cv(view)
        origins, dirs, _ = camera_rays(K, pose, (w, h))
        rgb, t = ray_cast_analytic(origins, dirs)
        alpha = np.isfinite(t)[:, None].astype(np.float64)
        rgba = np.concatenate([rgb * alpha, alpha], axis=1)
        return np.clip(np.rint(rgba * 255), 0, 255).astype(np.uint8).reshape(h, w, 4), K, pose

    return render


def bench_field(
    config: FieldConfig | dict[str, Any] | None = None,
    *,
    make_render_fn: Callable[[tuple[int, int]], RenderFn] | None = None,
    aabb: Any = None,
    n_train: int = 48,
    n_test: int = 8,
    train_size: tuple[int, int] = (128, 128),
    eval_size: tuple[int, int] = (128, 128),
    render_size: tuple[int, int] = (256, 256),
    fov_deg: float = DEFAULT_FOV_DEG,
    seed: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """Train on one object and measure: training time, held-out quality at ``eval_size`` and render time
    at ``render_size``.

    ``make_render_fn(size)`` makes a :data:`RenderFn` at a given size (default:
    :func:`analytic_render_fn` with ``aabb`` = :data:`ANALYTIC_AABB`; for a bank asset, e.g.
    ``lambda s: mesh_render_fn(bank, "suv", s)`` with ``aabb=box_aabb(dims, frame)``). Held-out
    views use another seed than training views. Render time is the median of 3 renders of the first
    held-out camera scaled to ``render_size`` (after one warm-up), with ``num_threads`` threads.
    """
    make = (lambda s: analytic_render_fn(s, fov_deg)) if make_render_fn is None else make_render_fn
    box = ANALYTIC_AABB if aabb is None else check_aabb(aabb)
    cfg = FieldConfig.parse(config)
    t0 = time.perf_counter()
    train_views = views_around(make(train_size), n_train, seed, aabb=box, fov_deg=fov_deg)
    test_views = views_around(make(eval_size), n_test, seed + 1000, aabb=box, fov_deg=fov_deg)
    views_seconds = time.perf_counter() - t0
    model = train_field(train_views, box, cfg, progress=progress)
    report = model.train_report
    assert report is not None
    with _torch_threads(cfg.num_threads):
        metrics = evaluate_field(model, test_views)
        K = scale_intrinsics(test_views[0].K, test_views[0].size, check_size(render_size))
        pose = test_views[0].cam2asset
        model.render(K, pose, render_size)  # warm-up (allocator, first-call costs)
        times = []
        for _ in range(3):
            t = time.perf_counter()
            model.render(K, pose, render_size)
            times.append(time.perf_counter() - t)
        _, _, _, n_eval = model._render_image(K, pose, render_size)
        _, _, _, n_eval_dense = model._render_image(K, pose, render_size, use_occupancy=False)
    with tempfile.TemporaryDirectory() as tmp:
        size_mb = model.save(Path(tmp) / "field.pt").stat().st_size / 1e6
    return {
        "views_seconds": round(views_seconds, 2),
        "train_seconds": round(report.seconds, 2),
        "train_cpu_seconds": round(report.cpu_seconds, 2),
        "train_steps": report.steps,
        "stopped_early": report.stopped_early,
        "final_loss": round(report.losses[-1], 5) if report.losses else None,
        "eval_size": list(eval_size),
        "psnr_db": round(metrics.psnr_db, 2),
        "baseline_psnr_db": round(metrics.baseline_psnr_db, 2),
        "object_psnr_db": round(metrics.object_psnr_db, 2),
        "alpha_iou": round(metrics.alpha_iou, 4),
        "render_size": list(render_size),
        "render_seconds": round(float(np.median(times)), 3),
        "render_evaluated_samples": n_eval,
        "render_evaluated_samples_without_occupancy": n_eval_dense,
        "occupancy_fraction": round(model.occupancy_fraction, 4),
        "file_mb": round(size_mb, 2),
        "threads": cfg.num_threads,
        "config": cfg.model_dump(),
    }


def _main(argv: Sequence[str] | None = None) -> None:
    """``python -m chatstitch.rendering.radiance_field [--steps N] [--max-seconds S] [--threads T]
    [--asset ID]``: :func:`bench_field` on the analytic object, or on an asset-bank mesh; prints JSON."""
    import argparse

    parser = argparse.ArgumentParser(description="benchmark the radiance field (train, PSNR, render time)")
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--max-seconds", type=float, default=None)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: the config's)")
    parser.add_argument("--asset", default=None, help="asset-bank id (needs the mesh renderer and EGL)")
    args = parser.parse_args(argv)
    overrides: dict[str, Any] = {}
    if args.steps is not None:
        overrides["steps"] = args.steps
    if args.max_seconds is not None:
        overrides["max_seconds"] = args.max_seconds
    if args.threads is not None:
        overrides["num_threads"] = args.threads
    kwargs: dict[str, Any] = {}
    if args.asset is not None:
        from chatstitch.asset_bank.bank import AssetBank

        bank = AssetBank.default()
        entry = next((e for e in bank.entries() if e.id == args.asset), None)
        if entry is None:
            raise SystemExit(f"no asset {args.asset!r} in the bank; known: {', '.join(bank.ids())}")
        kwargs["aabb"] = box_aabb((entry.length_m, entry.width_m, entry.height_m), entry.frame)
        kwargs["make_render_fn"] = lambda size: mesh_render_fn(bank, entry.id, size)
    result = bench_field(overrides, progress=True, **kwargs)
    result["object"] = args.asset or "analytic"
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    _main()

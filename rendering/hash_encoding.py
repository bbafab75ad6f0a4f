"""Multiresolution hash encoding (Mueller et al., "Instant Neural Graphics Primitives", 2022) in plain torch.

A point ``x`` in the unit cube ``[0, 1]^3`` is encoded at ``L`` grid resolutions ``N_0 < ... < N_{L-1}``
growing geometrically from ``base_resolution`` to ``finest_resolution``. At level ``l`` the point
falls in one cell of the ``N_l^3`` grid; the 8 corners of that cell index a table of ``T`` feature
vectors (``F`` floats each) and the level's feature is the trilinear interpolation of the 8 corner
vectors. Coarse levels whose ``(N_l + 1)^3`` vertices fit in the table are indexed densely (one
entry per vertex, no collisions); finer levels use instant-NGP's spatial hash

    ``h(x, y, z) = (x * 1) xor (y * 2654435761) xor (z * 805459861)  mod T``

and let the downstream MLP resolve collisions. The output concatenates the ``L`` levels:
``(N, L * F)``.

Shapes: points ``(N, 3)`` float in ``[0, 1]`` (clamped), output ``(N, L * F)`` in the table's dtype.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

from chatstitch.errors import InputError

HASH_PRIMES = (1, 2654435761, 805459861)
"""instant-NGP's primes for the spatial hash; the first is 1 so that x-neighbours stay cache-local."""

DEFAULT_N_LEVELS = 8
DEFAULT_LOG2_TABLE_SIZE = 16
DEFAULT_FEATURES_PER_LEVEL = 2
DEFAULT_BASE_RESOLUTION = 16
DEFAULT_FINEST_RESOLUTION = 256
INIT_SCALE = 1e-4
"""Table entries start in ``U(-1e-4, 1e-4)`` as in instant-NGP: near zero so that the MLP starts
from an almost constant field and every level is free to grow."""


def level_resolutions(n_levels: int, base_resolution: int, finest_resolution: int) -> list[int]:
    """The grid resolution ``N_l`` of each level: ``floor(base * b^l)`` with ``b`` such that the
    last level is ``finest_resolution`` (instant-NGP eq. 2-3)."""
    if n_levels == 1:
        return [int(base_resolution)]
    growth = math.exp((math.log(finest_resolution) - math.log(base_resolution)) / (n_levels - 1))
    # The epsilon guards against floor(255.99999) at the last level (float error in the power).
    return [int(math.floor(base_resolution * growth**level + 1e-6)) for level in range(n_levels)]


class HashEncoding(nn.Module):
    """Multiresolution hash encoding of points in the unit cube.

    Args:
        n_levels: number of levels ``L``.
        log2_table_size: ``log2(T)``; each level holds ``T`` feature vectors.
        features_per_level: ``F``.
        base_resolution: coarsest grid resolution ``N_0``.
        finest_resolution: finest grid resolution ``N_{L-1}``.
        generator: random generator for the table's initial values (deterministic builds).

    Shape:
        - Input: ``(N, 3)`` points in ``[0, 1]^3`` (values outside are clamped to the cube).
        - Output: ``(N, L * F)``, level-major (level 0's ``F`` features first).
    """

    def __init__(
        self,
        n_levels: int = DEFAULT_N_LEVELS,
        log2_table_size: int = DEFAULT_LOG2_TABLE_SIZE,
        features_per_level: int = DEFAULT_FEATURES_PER_LEVEL,
        base_resolution: int = DEFAULT_BASE_RESOLUTION,
        finest_resolution: int = DEFAULT_FINEST_RESOLUTION,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if not 1 <= n_levels <= 32:
            raise InputError(f"hash encoding n_levels = {n_levels} must be in 1..32")
        if not 4 <= log2_table_size <= 24:
            raise InputError(f"hash encoding log2_table_size = {log2_table_size} must be in 4..24")
        if not 1 <= features_per_level <= 8:
            raise InputError(f"hash encoding features_per_level = {features_per_level} must be in 1..8")
        if not 2 <= base_resolution <= finest_resolution <= 8192:
            raise InputError(
                f"hash encoding resolutions base {base_resolution}, finest {finest_resolution} must satisfy "
                "2 <= base <= finest <= 8192"
            )
        self.n_levels = n_levels
        self.table_size = 1 << log2_table_size
        self.features_per_level = features_per_level
        self.resolutions = level_resolutions(n_levels, base_resolution, finest_resolution)
        # A level is dense when every vertex of its grid has its own entry: no hash, no collisions.
        self.n_dense = sum((res + 1) ** 3 <= self.table_size for res in self.resolutions)
        table = torch.empty(n_levels, self.table_size, features_per_level)
        table.uniform_(-INIT_SCALE, INIT_SCALE, generator=generator)
        self.table = nn.Parameter(table)
        # int32 index arithmetic halves the memory traffic (the encoding is memory-bound on a CPU); it
        # is exact while every intermediate stays below 2^31.
        biggest = max((max(self.resolutions) + 2) * self.table_size, n_levels * self.table_size)
        self._index_dtype = torch.int32 if biggest < 2**31 else torch.int64
        dense_sides = [res + 1 for res in self.resolutions[: self.n_dense]]
        stride = torch.tensor([[1, side, side * side] for side in dense_sides], dtype=self._index_dtype)
        primes = torch.tensor([p % self.table_size for p in HASH_PRIMES], dtype=self._index_dtype)
        offsets = torch.arange(n_levels, dtype=self._index_dtype) * self.table_size
        self.register_buffer("_res", torch.tensor(self.resolutions, dtype=torch.float32), persistent=False)
        self.register_buffer("_dense_stride", stride.view(-1, 1, 3), persistent=False)
        self.register_buffer("_primes_mod", primes, persistent=False)
        self.register_buffer("_level_offset", offsets, persistent=False)

    @property
    def output_dim(self) -> int:
        """``L * F``: the width of the encoding."""
        return self.n_levels * self.features_per_level

    def corner_indices(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Table rows and trilinear weights of the 8 cell corners of every point at every level.

        Args:
            points: ``(N, 3)`` in ``[0, 1]^3``.

        Returns:
            ``(index, weight)``: ``index`` ``(L, N, 8)`` rows of the flattened ``(L * T, F)`` table
            (int32 when every row number fits, else int64); ``weight`` ``(L, N, 8)`` trilinear weights
            (they sum to 1 over the corners). Corner ``k`` has offset bit ``i`` = ``(k >> (2 - i)) & 1``.
        """
        res = self._res.view(-1, 1, 1)  # (L, 1, 1)
        scaled = points.clamp(0.0, 1.0).unsqueeze(0) * res  # (L, N, 3)
        # A point at exactly 1.0 belongs to the last cell (frac = 1), not to a cell outside the grid.
        cell = torch.minimum(scaled.floor(), res - 1.0)
        frac = scaled - cell
        cell = cell.to(self._index_dtype)
        n_levels, n = cell.shape[:2]
        nd = self.n_dense
        # Each corner index is a sum (dense) or xor (hash) of one term per axis, and each axis has two
        # values (cell, cell + 1): build the small (L, N, 3, 2) terms, fold the level offset and the
        # table mask into them, and broadcast them together straight into the (L, N, 2, 2, 2) result.
        # The encoding is memory-bound on a CPU: every full-size temporary saved counts.
        index = torch.empty((n_levels, n, 2, 2, 2), dtype=self._index_dtype, device=points.device)
        offset = self._level_offset.view(-1, 1, 1)
        if nd:
            stride = self._dense_stride  # (nd, 1, 3): 1, side, side^2
            lo = cell[:nd] * stride
            terms = torch.stack([lo, lo + stride], dim=-1)  # (nd, N, 3, 2)
            terms[:, :, 2] += offset[:nd]
            xy = terms[:, :, 0, :, None] + terms[:, :, 1, None, :]
            torch.add(xy[..., None], terms[:, :, 2, None, None, :], out=index[:nd])
        if nd < n_levels:
            # Only the low log2(T) bits of a product survive the mask, so the primes are reduced mod T:
            # the products then fit in 32 bits (see _index_dtype). Masking each term before the xor is
            # the same as masking after; the offset (a multiple of T) is or-ed into one term.
            primes = self._primes_mod
            lo = cell[nd:] * primes
            terms = torch.stack([lo, lo + primes], dim=-1) & (self.table_size - 1)
            terms[:, :, 0] |= offset[nd:]
            xy = terms[:, :, 0, :, None] ^ terms[:, :, 1, None, :]
            torch.bitwise_xor(xy[..., None], terms[:, :, 2, None, None, :], out=index[nd:])
        w = torch.stack([1.0 - frac, frac], dim=-1)  # (L, N, 3, 2)
        wxy = w[:, :, 0, :, None] * w[:, :, 1, None, :]
        weight = wxy[..., None] * w[:, :, 2, None, None, :]
        return index.view(n_levels, n, 8), weight.view(n_levels, n, 8)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """Encode ``points`` ``(N, 3)`` -> ``(N, L * F)`` (see the class docstring)."""
        if points.ndim != 2 or points.shape[1] != 3:
            raise InputError(f"hash encoding expects points of shape (N, 3), got {tuple(points.shape)}")
        index, weight = self.corner_indices(points)
        table = self.table.view(-1, self.features_per_level)
        out = _Interpolate.apply(table, index, weight.to(table.dtype))  # (L, N, F)
        return out.permute(1, 0, 2).reshape(points.shape[0], self.output_dim)


class _Interpolate(torch.autograd.Function):
    """``out[l, n] = sum_k weight[l, n, k] * table[index[l, n, k]]`` with a hand-written backward.

    Autograd's own backward of a row gather (``index_add_``) is several times slower on a CPU than one
    flat ``scatter_add_``, and it keeps the gathered ``(L, N, 8, F)`` rows alive; this keeps only the
    indices and weights. No gradient flows to the weights (the points are inputs, not parameters).

    Shapes: ``table`` ``(L * T, F)``, ``index`` ``(L, N, 8)`` int, ``weight`` ``(L, N, 8)``; output
    ``(L, N, F)``.
    """

    @staticmethod
    def forward(ctx: Any, table: torch.Tensor, index: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        n_levels, n, n_corners = index.shape
        n_feat = table.shape[1]
        rows = nn.functional.embedding(index.reshape(-1), table)  # fastest CPU gather, int32 too (measured)
        out = torch.bmm(weight.reshape(-1, 1, n_corners), rows.view(-1, n_corners, n_feat))
        ctx.save_for_backward(index, weight)
        ctx.table_shape = table.shape
        return out.view(n_levels, n, n_feat)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, None, None]:
        index, weight = ctx.saved_tensors
        n_rows, n_feat = ctx.table_shape
        if not ctx.needs_input_grad[0]:
            return None, None, None
        n_corners = index.shape[2]
        # (L*N, 8, 1) @ (L*N, 1, F): each corner's share of the output gradient.
        contrib = torch.bmm(weight.reshape(-1, n_corners, 1), grad.reshape(-1, 1, n_feat))
        rows = index.reshape(-1, 1).long().expand(-1, n_feat)
        table_grad = torch.zeros(n_rows, n_feat, dtype=grad.dtype, device=grad.device)
        table_grad.scatter_add_(0, rows, contrib.view(-1, n_feat))
        return table_grad, None, None

"""Losses of a control-point mesh warp: the paper's rectangular constraints and a smoothness term.

A mesh is a (B, U+1, V+1, 2) tensor of control-point positions [x, y] in pixels (U rows of cells,
V columns) over a W x H region. The paper's rectangular warping constraints keep the warped grid
close to a rectangle:

- ``shape_loss`` (l_shape): horizontal edges stay horizontal, vertical edges vertical;
- ``size_loss`` (l_size): edges keep their length (a cell is W/V wide and H/U high);
- ``fold_loss`` (l_fold): no edge flips its orientation (a ReLU on the reversed direction);
- ``rectangular_loss``: the three, weighted (the network's training and the test-time adaptation).

``smoothness_loss`` penalises the second differences of the displacement, the bending part of
UDIS2's distortion term: neighbouring cells move alike unless the images ask otherwise.

Each loss is written once, as its value and its gradient in closed form, and enters autograd as
one node (``_ClosedForm``). Why: the test-time adaptation evaluates them on a 21 x 21 grid at
every Adam step, where autograd's ~110 dispatched tensor ops cost a quarter of the step; on the
CPU the same formulas run in NumPy (a few microseconds per op), on CUDA in torch. ``xp`` below is
the array module, ``numpy`` or ``torch``: the formulas use only what the two share.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch.autograd.function import once_differentiable

Array = Any  # a NumPy array or a torch tensor, whichever ``xp`` makes
Terms = Callable[[Any, Array], tuple[Array, Array]]
Weights = tuple[float, float, float]  # shape, size, fold


class _ClosedForm(torch.autograd.Function):
    """A scalar loss of one tensor from ``terms(xp, array) -> (value, d value / d array)``."""

    @staticmethod
    def forward(ctx: Any, tensor: torch.Tensor, terms: Terms) -> torch.Tensor:
        if tensor.device.type == "cpu" and tensor.dtype in (torch.float32, torch.float64):
            value, grad = terms(np, tensor.detach().numpy())
            value, grad = torch.as_tensor(value, dtype=tensor.dtype), torch.from_numpy(grad)
        else:  # CUDA, or a dtype NumPy has not got (bfloat16): the same formulas in torch
            value, grad = terms(torch, tensor.detach())
        ctx.save_for_backward(grad)
        return value

    @staticmethod
    @once_differentiable  # the gradient is a constant of the forward: no second derivative
    def backward(ctx: Any, grad_output: torch.Tensor) -> tuple[torch.Tensor, None]:
        (grad,) = ctx.saved_tensors
        return grad_output * grad, None


def _edge_terms(
    xp: Any, edges: Array, along: int, cells: int, extents: tuple[float, float], weights: Weights
) -> tuple[Array, Array]:
    """Weighted shape, size and fold terms of one set of edges (..., 2) and their gradient.

    ``along`` is the component the edges should have (0 for horizontal edges, 1 for vertical);
    ``cells`` of them span ``extents`` = (the region's extent along them, across them).
    """
    shape, size, fold = weights
    count = math.prod(edges.shape[:-1])
    length, drift = edges[..., along], edges[..., 1 - along]
    shape_scale, size_scale = cells / extents[1], cells / extents[0]
    # 0 at an edge of one cell, the kink of |.|: there the rounded scale picks a side (either is a
    # subgradient; rounding as |length| * cells / extent instead moves 9 of 44 benchmark sets by
    # up to 0.13 dB, either way)
    stretch = abs(length) * size_scale - 1
    value = (
        shape * shape_scale * abs(drift).mean()
        + size * abs(stretch).mean()
        + fold * (-length).clip(min=0).mean()
    )
    grad = xp.zeros_like(edges)
    grad[..., 1 - along] = shape * shape_scale / count * xp.sign(drift)
    sign = xp.sign(length)
    grad[..., along] = (size * size_scale * xp.sign(stretch) * sign + fold * sign.clip(max=0)) / count
    return value, grad


def _rectangular_terms(
    xp: Any, mesh: Array, width: float, height: float, weights: Weights
) -> tuple[Array, Array]:
    rows, cols = mesh.shape[1] - 1, mesh.shape[2] - 1
    horizontal = mesh[:, :, 1:] - mesh[:, :, :-1]  # (B, U+1, V, 2)
    vertical = mesh[:, 1:] - mesh[:, :-1]  # (B, U, V+1, 2)
    value_h, grad_h = _edge_terms(xp, horizontal, 0, cols, (width, height), weights)
    value_v, grad_v = _edge_terms(xp, vertical, 1, rows, (height, width), weights)
    grad = xp.zeros_like(mesh)
    grad[:, :, 1:] += grad_h
    grad[:, :, :-1] -= grad_h
    grad[:, 1:] += grad_v
    grad[:, :-1] -= grad_v
    return value_h + value_v, grad


def _span(axis: int, start: int, stop: int | None) -> tuple[slice, ...]:
    """An index taking ``start:stop`` along ``axis`` and everything before it."""
    return (slice(None),) * axis + (slice(start, stop),)


def _smoothness_terms(xp: Any, displacement: Array) -> tuple[Array, Array]:
    grad = xp.zeros_like(displacement)
    value = (displacement * 0).sum()  # 0 of the input's kind (dtype, device): a one-cell grid adds nothing
    for axis in (2, 1):  # along columns, then along rows
        after, middle, before = _span(axis, 2, None), _span(axis, 1, -1), _span(axis, 0, -2)
        bend = displacement[after] - 2 * displacement[middle] + displacement[before]
        if math.prod(bend.shape) == 0:  # a grid one cell long on this axis cannot bend along it
            continue
        value = value + (bend * bend).mean()
        bend_grad = bend * (2.0 / math.prod(bend.shape))
        grad[after] += bend_grad
        grad[middle] -= 2 * bend_grad
        grad[before] += bend_grad
    return value, grad


def rectangular_loss(
    mesh: torch.Tensor, width: float, height: float, shape: float = 1.0, size: float = 1.0, fold: float = 1.0
) -> torch.Tensor:
    """The paper's rectangular constraints, g1 l_shape + g2 l_size + g3 l_fold, with their weights.

    mesh: (B, U+1, V+1, 2) control points over a width x height region -> a scalar, the mean over
    the batch's edges.
    """
    terms = functools.partial(_rectangular_terms, width=width, height=height, weights=(shape, size, fold))
    return _ClosedForm.apply(mesh, terms)


def shape_loss(mesh: torch.Tensor, width: float, height: float) -> torch.Tensor:
    """l_shape: the vertical part of horizontal edges and the horizontal part of vertical edges."""
    return rectangular_loss(mesh, width, height, 1.0, 0.0, 0.0)


def size_loss(mesh: torch.Tensor, width: float, height: float) -> torch.Tensor:
    """l_size: each edge's length along its own axis, relative to a cell, stays 1."""
    return rectangular_loss(mesh, width, height, 0.0, 1.0, 0.0)


def fold_loss(mesh: torch.Tensor) -> torch.Tensor:
    """l_fold: horizontal edges must point right (+x) and vertical edges down (+y)."""
    return rectangular_loss(mesh, 1.0, 1.0, 0.0, 0.0, 1.0)


def smoothness_loss(displacement: torch.Tensor) -> torch.Tensor:
    """Squared second differences of a (B, U+1, V+1, 2) displacement along rows and columns."""
    return _ClosedForm.apply(displacement, _smoothness_terms)


def regular_mesh(rows: int, cols: int, width: float, height: float, batch: int = 1) -> torch.Tensor:
    """(B, rows+1, cols+1, 2) control points of an undeformed grid over a width x height region."""
    ys = torch.linspace(0.0, height, rows + 1)
    xs = torch.linspace(0.0, width, cols + 1)
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([grid_x, grid_y], dim=-1).expand(batch, -1, -1, -1).clone()

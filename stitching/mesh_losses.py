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
"""

from __future__ import annotations

import torch


def _edges(mesh: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Horizontal (B, U+1, V, 2) and vertical (B, U, V+1, 2) edge vectors of a mesh."""
    return mesh[:, :, 1:] - mesh[:, :, :-1], mesh[:, 1:] - mesh[:, :-1]


def shape_loss(mesh: torch.Tensor, width: float, height: float) -> torch.Tensor:
    """l_shape: the vertical part of horizontal edges and the horizontal part of vertical edges."""
    horizontal, vertical = _edges(mesh)
    rows, cols = mesh.shape[1] - 1, mesh.shape[2] - 1
    return (horizontal[..., 1].abs() * cols / height).mean() + (vertical[..., 0].abs() * rows / width).mean()


def size_loss(mesh: torch.Tensor, width: float, height: float) -> torch.Tensor:
    """l_size: each edge's length along its own axis, relative to a cell, stays 1."""
    horizontal, vertical = _edges(mesh)
    rows, cols = mesh.shape[1] - 1, mesh.shape[2] - 1
    return (horizontal[..., 0].abs() * cols / width - 1).abs().mean() + (
        vertical[..., 1].abs() * rows / height - 1
    ).abs().mean()


def fold_loss(mesh: torch.Tensor) -> torch.Tensor:
    """l_fold: horizontal edges must point right (+x) and vertical edges down (+y)."""
    horizontal, vertical = _edges(mesh)
    return torch.relu(-horizontal[..., 0]).mean() + torch.relu(-vertical[..., 1]).mean()


def rectangular_loss(
    mesh: torch.Tensor, width: float, height: float, shape: float = 1.0, size: float = 1.0, fold: float = 1.0
) -> torch.Tensor:
    """The paper's rectangular constraints, g1 l_shape + g2 l_size + g3 l_fold, with their weights."""
    return (
        shape * shape_loss(mesh, width, height)
        + size * size_loss(mesh, width, height)
        + fold * fold_loss(mesh)
    )


def smoothness_loss(displacement: torch.Tensor) -> torch.Tensor:
    """Squared second differences of a (B, U+1, V+1, 2) displacement along rows and columns."""
    along_cols = displacement[:, :, 2:] - 2 * displacement[:, :, 1:-1] + displacement[:, :, :-2]
    along_rows = displacement[:, 2:] - 2 * displacement[:, 1:-1] + displacement[:, :-2]
    return along_cols.pow(2).mean() + along_rows.pow(2).mean()


def regular_mesh(rows: int, cols: int, width: float, height: float, batch: int = 1) -> torch.Tensor:
    """(B, rows+1, cols+1, 2) control points of an undeformed grid over a width x height region."""
    ys = torch.linspace(0.0, height, rows + 1)
    xs = torch.linspace(0.0, width, cols + 1)
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([grid_x, grid_y], dim=-1).expand(batch, -1, -1, -1).clone()

"""Differentiable warps of a target image into its reference's frame: a homography plus a mesh.

Coordinates are pixels with integer values at pixel centres (OpenCV's convention). A pair's motion
is a homography H (target pixels -> reference pixels) and a residual: the motion of the target's
(U+1) x (V+1) control points, in target pixels, so the warped target control point g lands at
H(g + residual(g)). Sampling goes backwards: reference pixel p reads the target at
q - residual(q) with q = H^-1(p), the residual's first-order inverse, exact for a constant residual
and good for the smooth residuals the distortion terms keep.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from chatstitch.stitching.mesh_losses import regular_mesh


def pixel_grid(height: int, width: int, batch: int = 1, device: torch.device | None = None) -> torch.Tensor:
    """(B, height, width, 2) [x, y] pixel centres."""
    ys, xs = torch.meshgrid(
        torch.arange(height, dtype=torch.float32, device=device),
        torch.arange(width, dtype=torch.float32, device=device),
        indexing="ij",
    )
    return torch.stack([xs, ys], dim=-1).expand(batch, -1, -1, -1)


def grid_coordinates(coords: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(..., 2) pixel coordinates in a (height, width) image -> grid_sample's [-1, 1], align_corners=False."""
    scale = coords.new_tensor([2.0 / width, 2.0 / height])
    return coords * scale + (scale / 2 - 1)


def sample_grid(image: torch.Tensor, grid: torch.Tensor, padding: str = "zeros") -> torch.Tensor:
    """Bilinear samples of (B, C, h, w) at (B, H, W, 2) ``grid_coordinates`` -> (B, C, H, W)."""
    return F.grid_sample(image, grid, mode="bilinear", padding_mode=padding, align_corners=False)


def sample_at(image: torch.Tensor, coords: torch.Tensor, padding: str = "zeros") -> torch.Tensor:
    """Bilinear samples of (B, C, h, w) at (B, H, W, 2) pixel coordinates -> (B, C, H, W)."""
    return sample_grid(image, grid_coordinates(coords, *image.shape[-2:]), padding)


def transform_points(homography: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) applied to (B, ..., 2) points."""
    shape = points.shape
    flat = points.reshape(shape[0], -1, 2)
    ones = torch.ones_like(flat[..., :1])
    mapped = torch.cat([flat, ones], dim=-1) @ homography.transpose(1, 2)
    w = mapped[..., 2:].clamp(min=1e-6)  # points behind the projective line stay finite
    return (mapped[..., :2] / w).reshape(shape)


def residual_at(residual: torch.Tensor, points: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """A (B, U+1, V+1, 2) control-point residual over a height x width target, at (B, H, W, 2) points."""
    grid = torch.stack([points[..., 0] / (width - 1) * 2 - 1, points[..., 1] / (height - 1) * 2 - 1], dim=-1)
    field = F.grid_sample(
        residual.permute(0, 3, 1, 2), grid, mode="bilinear", padding_mode="border", align_corners=True
    )
    return field.permute(0, 2, 3, 1)


def warped_mesh(homography: torch.Tensor, residual: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """The target's control points in the reference frame: H(g + residual(g)), (B, U+1, V+1, 2)."""
    rows, cols = residual.shape[1] - 1, residual.shape[2] - 1
    # Control points span the target's pixel centres, 0 .. width - 1 and 0 .. height - 1.
    grid = regular_mesh(rows, cols, width - 1, height - 1, residual.shape[0]).to(residual)
    return transform_points(homography, grid + residual)


def warp_target(
    target: torch.Tensor,
    target_valid: torch.Tensor,
    homography: torch.Tensor,
    residual: torch.Tensor | None,
    size: tuple[int, int],
) -> tuple[torch.Tensor, torch.Tensor]:
    """Target (B, C, h, w) and its validity (B, 1, h, w) seen in a reference frame of ``size`` (H, W)."""
    height, width = target.shape[-2:]
    at = transform_points(torch.linalg.inv(homography), pixel_grid(*size, target.shape[0], target.device))
    if residual is not None:
        at = at - residual_at(residual, at, height, width)
    return sample_at(target, at), sample_at(target_valid, at)

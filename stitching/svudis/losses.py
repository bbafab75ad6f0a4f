"""The SV-UDIS warp loss: L = alpha L_align + beta L_dist + gamma (g1 l_shape + g2 l_size + g3 l_fold).

- alignment: mean absolute difference between the reference and the warped target over their
  overlap, for the homography alone and for homography + mesh (UDIS2 weighs the two stages);
- distortion: UDIS2's terms on the mesh: neighbouring edges stay collinear (inter-grid) and the
  residual stays smooth (second differences);
- rectangular: the paper's constraints on the warped target mesh (``mesh_losses``).
The mean over the overlap, not the sum, so shrinking the overlap does not lower the loss.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F

from chatstitch.stitching.mesh_losses import rectangular_loss, smoothness_loss
from chatstitch.stitching.svudis.network import Motion
from chatstitch.stitching.svudis.warping import warp_target, warped_mesh

MIN_OVERLAP = 0.01  # of the image: below it the alignment term is an average of almost nothing


@dataclass(frozen=True)
class LossWeights:
    alpha: float = 1.0  # alignment
    homography_share: float = 1.0  # UDIS2 weighs the homography stage's alignment as well
    beta: float = 0.5  # distortion
    gamma: float = 0.005  # rectangular constraints, and their parts:
    shape: float = 1.0  # g1
    size: float = 1.0  # g2
    fold: float = 10.0  # g3

    def as_dict(self) -> dict:
        return asdict(self)


def masked_l1(reference: torch.Tensor, warped: torch.Tensor, overlap: torch.Tensor) -> torch.Tensor:
    """(B,) mean |reference - warped| over each sample's overlap (B, 1, H, W)."""
    area = overlap.flatten(1).sum(1).clamp(min=MIN_OVERLAP * overlap[0].numel())
    return ((reference - warped).abs() * overlap).flatten(1).sum(1) / (area * reference.shape[1])


def inter_grid(mesh: torch.Tensor) -> torch.Tensor:
    """1 - cos between consecutive edges along rows and columns of a (B, U+1, V+1, 2) mesh."""
    horizontal = mesh[:, :, 1:] - mesh[:, :, :-1]
    vertical = mesh[:, 1:] - mesh[:, :-1]
    along_rows = 1 - F.cosine_similarity(horizontal[:, :, 1:], horizontal[:, :, :-1], dim=-1)
    along_cols = 1 - F.cosine_similarity(vertical[:, 1:], vertical[:, :-1], dim=-1)
    return along_rows.mean() + along_cols.mean()


def warp_loss(
    reference: torch.Tensor,
    target: torch.Tensor,
    reference_valid: torch.Tensor,
    target_valid: torch.Tensor,
    motion: Motion,
    weights: LossWeights = LossWeights(),
) -> tuple[torch.Tensor, dict[str, float]]:
    """The scalar loss of a batch and its parts (for logs). Images (B, 3, H, W), masks (B, 1, H, W)."""
    height, width = target.shape[-2:]
    size = (height, width)
    alignments = {}
    for stage, residual in (("homography", None), ("mesh", motion.residual)):
        warped, valid = warp_target(target, target_valid, motion.homography, residual, size)
        overlap = reference_valid * (valid > 0.999).float()
        alignments[stage] = masked_l1(reference, warped, overlap).mean()
    alignment = weights.homography_share * alignments["homography"] + alignments["mesh"]
    mesh = warped_mesh(motion.homography, motion.residual, height, width)
    distortion = inter_grid(mesh) + smoothness_loss(motion.residual / max(height, width))
    # In units of one cell, so the three terms weigh the same at any network size.
    rows, cols = mesh.shape[1] - 1, mesh.shape[2] - 1
    cells = mesh / mesh.new_tensor([(width - 1) / cols, (height - 1) / rows])
    rectangular = rectangular_loss(cells, cols, rows, weights.shape, weights.size, weights.fold)
    total = weights.alpha * alignment + weights.beta * distortion + weights.gamma * rectangular
    parts = {
        "loss": float(total.detach()),
        "align_h": float(alignments["homography"].detach()),
        "align_mesh": float(alignments["mesh"].detach()),
        "distortion": float(distortion.detach()),
        "rectangular": float(rectangular.detach()),
    }
    return total, parts

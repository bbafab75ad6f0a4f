"""The contextual correlation layer (CCL): where each target feature finds itself in the reference.

For every target position p the layer correlates its (unit-length) feature with every valid
reference feature q, turns the scores into a soft assignment (softmax with a temperature) and
returns the expected match minus p: a flow field in feature cells the heads regress from, with
large displacements (small overlaps) costing nothing extra. Two confidences come with it: the soft
probability of a round trip (target -> reference -> the same target cell), near zero where a cell
has no true match such as outside a small overlap, and the hard mutual nearest neighbours, which
give the unbiased matches a robust motion fit needs (a diffuse soft assignment pulls its expected
match towards the middle of the reference).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass
class Correlation:
    flow: torch.Tensor  # (B, 2, h, w) expected match minus position, cells
    confidence: torch.Tensor  # (B, 1, h, w) soft round-trip probability
    matched: torch.Tensor  # (B, h * w, 2) hard best match, cells
    mutual: torch.Tensor  # (B, h * w) the best match's best match is the cell itself
    similarity: torch.Tensor  # (B, h * w) cosine similarity of the best match
    margin: torch.Tensor  # (B, h * w) best minus second-best similarity: 0 on a featureless wall


def cell_coordinates(height: int, width: int, device: torch.device | None = None) -> torch.Tensor:
    """(height * width, 2) [x, y] of the cells of a feature map, row-major."""
    ys, xs = torch.meshgrid(
        torch.arange(height, dtype=torch.float32, device=device),
        torch.arange(width, dtype=torch.float32, device=device),
        indexing="ij",
    )
    return torch.stack([xs.flatten(), ys.flatten()], dim=-1)


def contextual_correlation(
    target: torch.Tensor,
    reference: torch.Tensor,
    reference_valid: torch.Tensor,
    target_valid: torch.Tensor,
    temperature: float,
    radius: float | None = None,
) -> Correlation:
    """Correlate (B, C, h, w) target and reference features; valid masks (B, 1, h, w) in [0, 1].

    ``radius`` (cells) limits the search around p, for the refinement stage after a homography.
    """
    batch, _, height, width = target.shape
    t = F.normalize(target.flatten(2), dim=1)  # (B, C, P)
    r = F.normalize(reference.flatten(2), dim=1)  # (B, C, Q)
    cosine = torch.einsum("bcp,bcq->bpq", t, r)
    valid_q = reference_valid.flatten(2) > 0.5  # (B, 1, Q)
    valid_p = target_valid.flatten(2).transpose(1, 2) > 0.5  # (B, P, 1)
    allowed = valid_q & valid_p
    cells = cell_coordinates(height, width, target.device)
    if radius is not None:
        allowed = allowed & (torch.cdist(cells, cells) <= radius)[None]
    scores = (cosine * temperature).masked_fill(~allowed, -1e4)
    assignment = torch.softmax(scores, dim=-1)
    back = torch.softmax(scores, dim=-2)
    reachable = allowed.any(dim=-1).float()  # (B, P)
    flow = (assignment @ cells - cells[None]) * reachable[..., None]
    confidence = (assignment * back).sum(dim=-1) * reachable
    with torch.no_grad():
        best_q = scores.argmax(dim=-1)  # (B, P)
        best_p = scores.argmax(dim=-2)  # (B, Q)
        mutual = (torch.gather(best_p, 1, best_q) == torch.arange(height * width, device=target.device)) & (
            reachable > 0
        )
        similarity = torch.gather(cosine, 2, best_q[..., None])[..., 0]
        top = torch.topk(cosine.masked_fill(~allowed, -2.0), k=min(2, cosine.shape[-1]), dim=-1).values
        margin = (top[..., 0] - top[..., -1]) * reachable
    return Correlation(
        flow=flow.transpose(1, 2).reshape(batch, 2, height, width),
        confidence=confidence.reshape(batch, 1, height, width),
        matched=cells[best_q],
        mutual=mutual,
        similarity=similarity,
        margin=margin,
    )

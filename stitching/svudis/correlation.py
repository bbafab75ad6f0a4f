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


def local_correlation(
    target: torch.Tensor,
    reference: torch.Tensor,
    reference_valid: torch.Tensor,
    target_valid: torch.Tensor,
    temperature: float,
    radius: float,
) -> Correlation:
    """``contextual_correlation`` with a search ``radius`` (cells), at the cost of the window only.

    The dense layer scores every (p, q) pair and masks those farther apart than the radius: at the
    refinement size that is millions of scores of which a few dozen per cell count. Here each
    offset d within the radius is one shifted copy of the reference: scores are (B, K, h, w), the
    soft assignment a softmax over K, and the round trip's softmax over the target cells that see
    a reference cell q gathers, for each q, the K scores that land on it. Same values as the dense
    layer where a cell can reach a match (elsewhere flow and confidence are 0 in both).
    """
    batch, _, height, width = target.shape
    reach = int(radius)
    offsets = [
        (dx, dy)
        for dy in range(-reach, reach + 1)
        for dx in range(-reach, reach + 1)
        if dx * dx + dy * dy <= radius**2
    ]
    t = F.normalize(target, dim=1)
    r = F.normalize(reference, dim=1)
    valid_q = reference_valid > 0.5
    valid_p = (target_valid > 0.5)[:, 0]
    inside = torch.ones_like(valid_p)

    def shifted(x: torch.Tensor, dx: int, dy: int, fill: float | bool) -> torch.Tensor:
        """y[..., i, j] = x[..., i + dy, j + dx], ``fill`` where that falls off the map."""
        padded = (
            F.pad(x, (reach, reach, reach, reach), value=fill)
            if x.dtype != torch.bool
            else (F.pad(x.to(torch.uint8), (reach, reach, reach, reach), value=int(fill)).bool())
        )
        return padded[..., reach + dy : reach + dy + height, reach + dx : reach + dx + width]

    cosine = torch.stack([(t * shifted(r, dx, dy, 0.0)).sum(1) for dx, dy in offsets], 1)  # (B, K, h, w)
    allowed = torch.stack(
        [
            shifted(valid_q, dx, dy, False)[:, 0] & shifted(inside, dx, dy, False) & valid_p
            for dx, dy in offsets
        ],
        1,
    )
    scores = (cosine * temperature).masked_fill(~allowed, -1e4)
    assignment = torch.softmax(scores, dim=1)
    # the scores that land on each reference cell q: offset k's score at p = q - d_k
    landing = torch.stack([shifted(scores[:, k], -dx, -dy, -1e4) for k, (dx, dy) in enumerate(offsets)], 1)
    column_max = landing.max(dim=1).values  # (B, h, w) per q
    column_sum = torch.exp(landing - column_max[:, None]).sum(dim=1)
    back = torch.stack(
        [
            torch.exp(scores[:, k] - shifted(column_max, dx, dy, 0.0)) / shifted(column_sum, dx, dy, 1.0)
            for k, (dx, dy) in enumerate(offsets)
        ],
        1,
    )
    steps = torch.tensor(offsets, dtype=target.dtype, device=target.device)  # (K, 2) [dx, dy]
    reachable = allowed.any(dim=1).to(target.dtype)  # (B, h, w)
    flow = torch.einsum("bkhw,kc->bchw", assignment, steps) * reachable[:, None]
    confidence = (assignment * back).sum(dim=1, keepdim=True) * reachable[:, None]
    with torch.no_grad():
        best = scores.argmax(dim=1)  # (B, h, w): offset of each target cell's best match
        # mutual: the best target cell of that match is this one (its best offset lands here)
        column_best = landing.argmax(dim=1)
        back_best = torch.stack([shifted(column_best, dx, dy, -1) for dx, dy in offsets], 1)
        mutual = (torch.gather(back_best, 1, best[:, None])[:, 0] == best) & (reachable > 0)
        similarity = torch.gather(cosine, 1, best[:, None])[:, 0]
        # a plane of -2 below the window, as the dense layer's masked scores: one offset still has a second
        candidates = F.pad(cosine.masked_fill(~allowed, -2.0), (0, 0, 0, 0, 0, 1), value=-2.0)
        top = torch.topk(candidates, k=2, dim=1).values
        margin = (top[:, 0] - top[:, -1]) * reachable
    cells = cell_coordinates(height, width, target.device)
    return Correlation(
        flow=flow,
        confidence=confidence,
        matched=cells[None] + steps[best.flatten(1)],
        mutual=mutual.flatten(1),
        similarity=similarity.flatten(1),
        margin=margin.flatten(1),
    )

"""Seam finding: where, inside each overlap, the composite switches from one camera to its neighbour.

``midline`` (the default) keeps the composition's first ownership: each seam in the middle of its
overlap (``composition.midline_owner``). ``dp`` cuts each adjacent pair's overlap with OpenCV's
dynamic-programming seam finder (OpenStitching's default) on the exposure-compensated images, so
the seam runs where the two images agree; the paper (after UDIS2) predicts a composition mask per
pair and multiplies each image's pairwise masks, and a pairwise cut here decides, inside that
pair's overlap, between the two cameras only (a pixel a third camera owns stays its): the product
of pairwise masks wherever overlaps are pairwise, and no pixel left unowned where three meet. The
cut is searched on each overlap's bounding block (plus a margin) scaled to at most
``SEAM_MEGAPIX`` and scaled back; the blend's feather (``composition.FEATHER_PX``) softens either.
``network`` decides the same blocks with the paper's learned composition masks
(``svudis.composition_net``, a UNet trained unsupervised with UDIS2's boundary and smoothness
terms by ``chatstitch train-composition``): the first camera where its predicted share is at
least one half.

Why the midline is the default: on the benchmark (the ``seam artefact`` column,
``metrics.seam_artefact``, with ``svudis-dp-seams`` in the ablation) the cut was a few per cent
better on three of the four set families and worse on weir, and narrower feathers changed the
ranking; it is not a clear win for its cost. The network learned to keep the midline (its cut
leaves the midline of the cut-out block on 0.025 % of the overlap) and scored 0.5-2 % worse than
the canvas's midline on every set family.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from chatstitch.stitching.canvas import true_runs
from chatstitch.stitching.composition import midline_owner

SeamFinder = Literal["midline", "dp", "network"]
DEFAULT_SEAM_FINDER: SeamFinder = "midline"
SEAM_MEGAPIX = 0.05  # the overlap block the cut is searched on
SEAM_COST = "COLOR_GRAD"  # DpSeamFinder's cost: it scored better than "COLOR" and the graph cuts in a sweep
MIN_SEAM_SIDE = 4  # an overlap block thinner than this (after scaling) keeps its midline
SEAM_MARGIN_PX = 4  # pixels (after scaling) of the cameras' own areas around the overlap block


@dataclass(frozen=True)
class OverlapBlock:
    """A pair's overlap on the canvas, cut out with a margin and scaled for a seam finder.

    ``rows`` and ``columns`` index the canvas (columns may run across a wrapping canvas's edge);
    ``overlap`` is the (h, w) bool overlap there, at full resolution; ``images`` the pair's two
    (sh, sw, 3) float32 exposure-compensated crops and ``masks`` their (sh, sw) uint8 (0 or 255)
    warp masks, at the finder's scale.
    """

    rows: slice
    columns: np.ndarray
    overlap: np.ndarray
    images: tuple[np.ndarray, np.ndarray]
    masks: tuple[np.ndarray, np.ndarray]


def find_owner(
    warped: Sequence[np.ndarray],
    warp_masks: Sequence[np.ndarray],
    gains: np.ndarray,
    pairs: Sequence[tuple[int, int]],
    wraps: bool,
    finder: SeamFinder = DEFAULT_SEAM_FINDER,
) -> np.ndarray:
    """(H, W) owner index per pixel (``len(warped)`` where no camera covers it).

    warped: per camera (H, W, 3) uint8 on the canvas; warp_masks: (H, W) bool; gains: (N, 3)
    exposure gains; pairs: the adjacent pairs whose seams are cut; wraps: the canvas's columns
    wrap around (a ring's last overlap may straddle the edge).
    """
    owner = midline_owner(warp_masks)
    if finder == "midline":
        return owner
    cuts = {"dp": dp_cut, "network": _network_cut}
    if finder not in cuts:
        raise ValueError(f"unknown seam finder {finder!r}; choose one of midline, {', '.join(cuts)}")
    cut = cuts[finder]
    for i, j in pairs:
        block = overlap_block(warped, warp_masks, gains, i, j, wraps)
        if block is not None:
            _decide(owner, block, cut(block), i, j)
    return owner


def dp_cut(block: OverlapBlock) -> np.ndarray:
    """(sh, sw) bool: where OpenCV's DP seam finder gives the block to the pair's first camera."""
    masks = [cv2.UMat(mask) for mask in block.masks]
    cut = cv2.detail_DpSeamFinder(SEAM_COST).find(list(block.images), [(0, 0), (0, 0)], masks)
    return cut[0].get() >= 128


def _network_cut(block: OverlapBlock) -> np.ndarray:
    """(sh, sw) bool: where the composition network gives the block to the pair's first camera
    (outside the overlap each camera keeps its own pixels: ``_decide``'s upsampling would carry the
    untrained share there into the overlap's border)."""
    from chatstitch.stitching.svudis.composition_net import cut_block, load_composition_net

    return cut_block(load_composition_net(), block.images, block.masks)


def overlap_block(
    warped: Sequence[np.ndarray],
    warp_masks: Sequence[np.ndarray],
    gains: np.ndarray,
    i: int,
    j: int,
    wraps: bool,
) -> OverlapBlock | None:
    """The (i, j) overlap's block for a seam finder; None where there is no overlap or it is too thin."""
    overlap = warp_masks[i] & warp_masks[j]
    rows = np.flatnonzero(overlap.any(axis=1))
    if rows.size == 0:
        return None
    columns = _overlap_columns(overlap[rows[0] : rows[-1] + 1].any(axis=0), wraps)
    height, width = rows[-1] + 1 - rows[0], columns.size
    scale = min(1.0, float(np.sqrt(SEAM_MEGAPIX * 1e6 / (height * width))))
    if min(height, width) * scale < MIN_SEAM_SIDE:
        return None
    # Pixels around the overlap that only one camera sees tell the finder which side is whose (a
    # block of overlap alone could go wholly to either camera at no cost).
    margin = math.ceil(SEAM_MARGIN_PX / scale)
    rows = slice(max(0, int(rows[0]) - margin), min(overlap.shape[0], int(rows[-1]) + 1 + margin))
    columns = _grown(columns, margin, overlap.shape[1], wraps)
    block = overlap[rows][:, columns]
    height, width = block.shape
    small = (max(1, round(width * scale)), max(1, round(height * scale)))
    images, masks = [], []
    for k in (i, j):
        crop = np.take(warped[k][rows], columns, axis=1)
        crop = cv2.resize(crop, small, interpolation=cv2.INTER_AREA).astype(np.float32)
        images.append(crop * gains[k].astype(np.float32))
        mask = np.take(warp_masks[k][rows], columns, axis=1).astype(np.uint8) * 255
        masks.append(cv2.resize(mask, small, interpolation=cv2.INTER_NEAREST))
    return OverlapBlock(rows, columns, block, (images[0], images[1]), (masks[0], masks[1]))


def _decide(owner: np.ndarray, block: OverlapBlock, i_wins_small: np.ndarray, i: int, j: int) -> None:
    """Re-decide, in place, the pixels of the block's overlap that i or j owns: i where it wins."""
    height, width = block.overlap.shape
    small = i_wins_small.astype(np.uint8) * 255
    i_wins = cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR) >= 128
    owned = np.take(owner[block.rows], block.columns, axis=1)
    decided = block.overlap & ((owned == i) | (owned == j))
    owned[decided & i_wins] = i
    owned[decided & ~i_wins] = j
    owner_rows = owner[block.rows]  # a view: writing its columns writes the owner
    owner_rows[:, block.columns] = owned


def _grown(columns: np.ndarray, margin: int, width: int, wraps: bool) -> np.ndarray:
    """Consecutive column indices grown by ``margin`` on both sides (around the wrap, or clipped)."""
    if wraps:
        count = min(width, columns.size + 2 * margin)
        return (columns[0] - margin + np.arange(count)) % width
    return np.arange(max(0, columns[0] - margin), min(width, columns[-1] + 1 + margin))


def _overlap_columns(used: np.ndarray, wraps: bool) -> np.ndarray:
    """Column indices spanning every used column, left to right; on a wrapping canvas an overlap
    that touches both edges starts after its widest gap of unused columns."""
    runs = true_runs(used)
    width = used.size
    if wraps and len(runs) > 1 and runs[0][0] == 0 and runs[-1][1] == width:
        gap, gap_stop = max((runs[k + 1][0] - runs[k][1], runs[k + 1][0]) for k in range(len(runs) - 1))
        return (gap_stop + np.arange(width - gap)) % width
    return np.arange(runs[0][0], runs[-1][1])

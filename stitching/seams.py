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

Why the midline is the default: on the benchmark (the ``seam artefact`` column,
``metrics.seam_artefact``, with ``svudis-dp-seams`` in the ablation) the cut was a few per cent
better on three of the four set families and worse on weir, and narrower feathers changed the
ranking; it is not a clear win for its cost.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import cv2
import numpy as np

from chatstitch.stitching.canvas import true_runs
from chatstitch.stitching.composition import midline_owner

SeamFinder = Literal["midline", "dp"]
DEFAULT_SEAM_FINDER: SeamFinder = "midline"
SEAM_MEGAPIX = 0.05  # the overlap block the cut is searched on
SEAM_COST = "COLOR_GRAD"  # DpSeamFinder's cost: it scored better than "COLOR" and the graph cuts in a sweep
MIN_SEAM_SIDE = 4  # an overlap block thinner than this (after scaling) keeps its midline
SEAM_MARGIN_PX = 4  # pixels (after scaling) of the cameras' own areas around the overlap block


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
    for i, j in pairs:
        _cut_pair(owner, warped, warp_masks, gains, i, j, wraps)
    return owner


def _cut_pair(
    owner: np.ndarray,
    warped: Sequence[np.ndarray],
    warp_masks: Sequence[np.ndarray],
    gains: np.ndarray,
    i: int,
    j: int,
    wraps: bool,
) -> None:
    """Re-decide, in place, the pixels of the (i, j) overlap that i or j owns."""
    overlap = warp_masks[i] & warp_masks[j]
    rows = np.flatnonzero(overlap.any(axis=1))
    if rows.size == 0:
        return
    columns = _overlap_columns(overlap[rows[0] : rows[-1] + 1].any(axis=0), wraps)
    height, width = rows[-1] + 1 - rows[0], columns.size
    scale = min(1.0, float(np.sqrt(SEAM_MEGAPIX * 1e6 / (height * width))))
    if min(height, width) * scale < MIN_SEAM_SIDE:
        return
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
        masks.append(cv2.UMat(cv2.resize(mask, small, interpolation=cv2.INTER_NEAREST)))
    cut = cv2.detail_DpSeamFinder(SEAM_COST).find(images, [(0, 0), (0, 0)], masks)
    i_wins = cv2.resize(cut[0].get(), (width, height), interpolation=cv2.INTER_LINEAR) >= 128
    owned = np.take(owner[rows], columns, axis=1)
    decided = block & ((owned == i) | (owned == j))
    owned[decided & i_wins] = i
    owned[decided & ~i_wins] = j
    owner_rows = owner[rows]  # a view: writing its columns writes the owner
    owner_rows[:, columns] = owned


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

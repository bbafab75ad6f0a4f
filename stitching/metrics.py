"""Seam quality: the paper's overlap-only PSNR / SSIM, extended to N images.

For each adjacent pair of warped images (and the wrap-around pair of a closed ring) the scores
are computed over the overlap of their warp masks only: pixels outside the overlap are excluded,
not zeroed. A set's score is the mean over its seams.

Conventions (identical to ``shared/tools/seam_metrics.py`` so outside checks agree):
- PSNR uses the mean squared error over all channels of the overlap, floored at ``MSE_FLOOR``;
  identical images therefore score the cap ``PSNR_CAP_DB`` (about 148.1 dB), never infinity.
- Gain-normalised PSNR first fits a per-channel least-squares gain of b onto a over the overlap:
  it isolates alignment from the cameras' auto-exposure.
- SSIM is scikit-image's on the grayscale bounding box of the overlap, averaged over the overlap.
- A seam with fewer than ``MIN_OVERLAP_PX`` overlap pixels has no score (it is counted apart).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np
from skimage.metrics import structural_similarity

from chatstitch.stitching.canvas import box_overlap, grown_box, mask_box
from chatstitch.stitching.composition import apply_gain

MSE_FLOOR = 1e-10
PSNR_CAP_DB = 10 * math.log10(255.0**2 / MSE_FLOOR)
MIN_OVERLAP_PX = 100
SSIM_MIN_SIDE = 7


@dataclass(frozen=True)
class SeamScore:
    pair: tuple[int, int]
    overlap_px: int
    overlap_frac: float
    psnr: float | None
    gpsnr: float | None
    ssim: float | None


@dataclass(frozen=True)
class SetScore:
    seams: list[SeamScore] = field(default_factory=list)

    @property
    def scored(self) -> list[SeamScore]:
        return [s for s in self.seams if s.psnr is not None]

    def _mean(self, name: str) -> float | None:
        return mean_or_none(getattr(s, name) for s in self.scored)

    @property
    def psnr(self) -> float | None:
        return self._mean("psnr")

    @property
    def gpsnr(self) -> float | None:
        return self._mean("gpsnr")

    @property
    def ssim(self) -> float | None:
        return self._mean("ssim")

    @property
    def overlap_frac(self) -> float | None:
        return float(np.mean([s.overlap_frac for s in self.seams])) if self.seams else None

    def as_dict(self) -> dict:
        return {
            "mean_psnr": self.psnr,
            "mean_gpsnr": self.gpsnr,
            "mean_ssim": self.ssim,
            "mean_overlap_frac": self.overlap_frac,
            "seams_without_overlap": len(self.seams) - len(self.scored),
            "seams": [{**asdict(s), "pair": list(s.pair)} for s in self.seams],
        }


def mean_or_none(values: Iterable[float | None]) -> float | None:
    """The mean of the finite values, None when there are none."""
    kept = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(kept)) if kept else None


def mean_squared_error(a: np.ndarray, b: np.ndarray) -> float:
    """Mean squared difference of two equally shaped arrays, over all their elements."""
    if np.issubdtype(a.dtype, np.integer) and np.issubdtype(b.dtype, np.integer):
        # Integer pixels: an exact integer sum, which is also what float64 sums to (every partial
        # sum stays far below 2**53), at a fraction of the float temporaries' cost.
        diff = a.astype(np.int64) - b.astype(np.int64)
        return float(np.square(diff).sum()) / diff.size
    return float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR in dB of two equally shaped arrays of 0..255 values (capped at ``PSNR_CAP_DB``)."""
    return 10 * math.log10(255.0**2 / max(mean_squared_error(a, b), MSE_FLOOR))


def gain_normalised_psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR after the per-channel least-squares gain of b onto a. a, b: (P, C) overlap pixels."""
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    gain = (a * b).sum(0) / np.maximum((b * b).sum(0), 1e-9)
    return psnr(a, b * gain)


def overlap_ssim(img_a: np.ndarray, img_b: np.ndarray, overlap: np.ndarray) -> float | None:
    """Mean SSIM over the overlap. img_*: (H, W, 3) uint8 BGR; overlap: (H, W) bool."""
    ys, xs = np.nonzero(overlap)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    if min(y1 - y0, x1 - x0) < SSIM_MIN_SIDE:
        return None
    gray_a = cv2.cvtColor(img_a[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY)
    gray_b = cv2.cvtColor(img_b[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY)
    _, ssim_map = structural_similarity(gray_a, gray_b, full=True, data_range=255)
    return float(ssim_map[overlap[y0:y1, x0:x1]].mean())


def seam_score(
    img_a: np.ndarray, mask_a: np.ndarray, img_b: np.ndarray, mask_b: np.ndarray, pair: tuple[int, int]
) -> SeamScore:
    """Scores of one seam. img_*: (H, W, 3) uint8 in panorama coordinates; mask_*: (H, W) bool."""
    # Every score reads only the overlap, so only the block where both masks lie is looked at.
    box = box_overlap(mask_box(mask_a), mask_box(mask_b))
    overlap = mask_a[box] & mask_b[box] if box is not None else np.zeros((0, 0), bool)
    count = int(np.count_nonzero(overlap))
    fraction = count / max(1, min(int(np.count_nonzero(mask_a)), int(np.count_nonzero(mask_b))))
    if count < MIN_OVERLAP_PX:
        return SeamScore(pair, count, fraction, None, None, None)
    img_a, img_b = img_a[box], img_b[box]
    a, b = img_a[overlap], img_b[overlap]
    return SeamScore(
        pair, count, fraction, psnr(a, b), gain_normalised_psnr(a, b), overlap_ssim(img_a, img_b, overlap)
    )


def adjacent_pairs(count: int, closed: bool) -> list[tuple[int, int]]:
    """Seams of a left-to-right chain, plus the wrap-around seam of a closed ring."""
    pairs = [(i, i + 1) for i in range(count - 1)]
    if closed and count > 2:
        pairs.append((count - 1, 0))
    return pairs


def score_set(warped: list[tuple[np.ndarray, np.ndarray]], closed: bool = False) -> SetScore:
    """Scores of every seam of a set of warped (image, bool mask) pairs, left to right."""
    return SetScore(
        [seam_score(*warped[i], *warped[j], pair=(i, j)) for i, j in adjacent_pairs(len(warped), closed)]
    )


# Composition quality: how much the composite's edges differ, around each seam, from those of
# whichever camera seen there they are closer to. Where the composite shows one camera the difference
# is zero; a seam through disagreeing content, or a feather band mixing misaligned images
# (ghosting), makes edges no camera has. The zone is the pair's overlap grown by ``ARTEFACT_REACH_PX``
# (the blend's feather reaches past the overlap's border), the same whatever the seams: grey levels
# per pixel (Sobel 3x3), lower is better.
ARTEFACT_REACH_PX = 20  # more than the feather's half width (composition.FEATHER_PX // 2)
ARTEFACT_MARGIN_PX = 2  # a camera's pixels this close to its mask border read remap's black edge


def seam_artefact(
    composite: np.ndarray,
    sources: tuple[np.ndarray, np.ndarray],
    masks: tuple[np.ndarray, np.ndarray],
    gains: np.ndarray,
) -> float | None:
    """Mean over the seam's zone of min_k |grad composite - grad (gain_k source_k)| over the cameras k
    that see the pixel; None for a tiny overlap.

    composite: (H, W, 3) uint8; sources: the pair's warped (H, W, 3) uint8 images; masks: their
    (H, W) bool warp masks; gains: (2, 3) the exposure gains the composite applied to them.
    """
    box = box_overlap(mask_box(masks[0]), mask_box(masks[1]))
    if box is None or np.count_nonzero(masks[0][box] & masks[1][box]) < MIN_OVERLAP_PX:
        return None
    box = grown_box(box, ARTEFACT_REACH_PX, masks[0].shape)
    side = 2 * ARTEFACT_MARGIN_PX + 1
    seen = [
        cv2.erode(m[box].astype(np.uint8), np.ones((side, side), np.uint8), borderValue=0) > 0 for m in masks
    ]
    reach = 2 * ARTEFACT_REACH_PX + 1
    near = cv2.dilate((masks[0][box] & masks[1][box]).astype(np.uint8), np.ones((reach, reach), np.uint8)) > 0
    zone = near & (seen[0] | seen[1])
    composite_edges = _edges(composite[box])
    distances = [
        np.where(visible, np.hypot(*(composite_edges - _edges(apply_gain(source[box], gain)))), np.inf)[zone]
        for source, gain, visible in zip(sources, gains, seen)
    ]
    return float(np.minimum(*distances).mean())


def _edges(image: np.ndarray) -> np.ndarray:
    """(h, w, 3) uint8 -> (2, h, w) float32 horizontal and vertical Sobel gradients of its grey."""
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32)
    return np.stack([cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)])

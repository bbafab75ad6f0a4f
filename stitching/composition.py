"""Multi-image composition: which camera owns each panorama pixel, and a blend that hides seams.

Ownership goes to the camera whose warp mask is deepest at that pixel (largest distance to its
own border), which puts each seam in the middle of its overlap. The blend feathers each
ownership mask over ``FEATHER_PX`` pixels, limited to where the camera has data, and normalises.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

FEATHER_PX = 31


def ownership_masks(warp_masks: Sequence[np.ndarray]) -> list[np.ndarray]:
    """(H, W) bool warp masks -> (H, W) uint8 composition masks (255 where the camera is used)."""
    depth = np.stack([cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3) for m in warp_masks])
    owner = np.argmax(depth, axis=0)
    covered = depth.max(axis=0) > 0
    return [((owner == i) & covered).astype(np.uint8) * 255 for i in range(len(warp_masks))]


def blend_weights(composition_masks: Sequence[np.ndarray], warp_masks: Sequence[np.ndarray]) -> np.ndarray:
    """(N, H, W) float32 weights summing to 1 wherever any camera has data."""
    weights = np.stack(
        [
            cv2.blur(owned.astype(np.float32) / 255.0, (FEATHER_PX, FEATHER_PX)) * valid
            for owned, valid in zip(composition_masks, warp_masks)
        ]
    )
    # A pixel that one camera sees only outside every feather band still needs its owner's weight.
    weights = np.maximum(weights, np.stack([m > 0 for m in composition_masks]).astype(np.float32) * 1e-3)
    total = weights.sum(axis=0, keepdims=True)
    return np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)


def blend(warped: Sequence[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """Weighted sum of (H, W, 3) uint8 warped images with (N, H, W) weights -> (H, W, 3) uint8."""
    out = np.zeros(warped[0].shape, np.float32)
    for image, weight in zip(warped, weights):
        out += image.astype(np.float32) * weight[..., None]
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


# Gain compensation (as OpenCV's GainCompensator): per camera and channel, the gains that make
# overlapping means agree, pulled towards 1 so a uniformly dark rig is not brightened.
GAIN_NOISE_SIGMA = 10.0
GAIN_PRIOR_SIGMA = 0.3  # looser than OpenCV's 0.1: car cameras auto-expose in big steps


def exposure_gains(
    warped: Sequence[np.ndarray], warp_masks: Sequence[np.ndarray], pairs: Sequence[tuple[int, int]]
) -> np.ndarray:
    """(N, 3) per-channel gains from the overlaps of the given camera pairs (least squares)."""
    count = len(warped)
    gains = np.ones((count, 3))
    stats = []
    for i, j in pairs:
        overlap = warp_masks[i] & warp_masks[j]
        pixels = int(overlap.sum())
        if pixels:
            stats.append((i, j, pixels, warped[i][overlap].mean(0), warped[j][overlap].mean(0)))
    if not stats:
        return gains
    for channel in range(3):
        system = np.zeros((count, count))
        rhs = np.zeros(count)
        for i, j, pixels, mean_i, mean_j in stats:
            a, b = mean_i[channel], mean_j[channel]
            # d/dg of pixels * ((g_i a - g_j b)^2 / sn^2) + prior terms, as in OpenCV's compensator.
            system[i, i] += pixels * a * a / GAIN_NOISE_SIGMA**2
            system[j, j] += pixels * b * b / GAIN_NOISE_SIGMA**2
            system[i, j] -= pixels * a * b / GAIN_NOISE_SIGMA**2
            system[j, i] -= pixels * a * b / GAIN_NOISE_SIGMA**2
            for k in (i, j):
                system[k, k] += pixels / GAIN_PRIOR_SIGMA**2
                rhs[k] += pixels / GAIN_PRIOR_SIGMA**2
        touched = np.diag(system) > 0
        gains[touched, channel] = np.linalg.solve(system[np.ix_(touched, touched)], rhs[touched])
    return gains


def apply_gain(image: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """(h, w, 3) uint8 image times a (3,) per-channel gain, rounded and clipped, via a lookup table."""
    levels = np.arange(256, dtype=np.float64)[:, None] * np.asarray(gain)[None, :]
    table = np.clip(levels + 0.5, 0, 255).astype(np.uint8).reshape(256, 1, 3)
    return cv2.LUT(image, table)

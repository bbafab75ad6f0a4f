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

"""Multi-image composition: which camera owns each panorama pixel, and a blend that hides seams.

Ownership goes to the camera whose warp mask is deepest at that pixel (largest distance to its
own border), which puts each seam in the middle of its overlap (``seams`` can instead cut each
overlap where its two images agree). The blend feathers each ownership mask over ``FEATHER_PX``
pixels, limited to where the camera has data, and normalises.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from chatstitch.stitching.canvas import Box, box_overlap, mask_box

FEATHER_PX = 31
OWNER_FLOOR = np.float32(1e-3)  # the least weight an owner keeps on its own pixels


def midline_owner(warp_masks: Sequence[np.ndarray]) -> np.ndarray:
    """(H, W) bool warp masks -> (H, W) owner index per pixel (``len(warp_masks)`` where none covers)."""
    shape = warp_masks[0].shape
    deepest = np.zeros(shape, np.float32)
    # The first camera of the deepest wins a tie (argmax's rule); cameras <= 255 fit uint8 owners.
    owner = np.full(shape, len(warp_masks), np.uint16 if len(warp_masks) > 254 else np.uint8)
    for index, mask in enumerate(warp_masks):
        # One black pixel around the mask's block keeps every distance what it is on the whole canvas.
        box = mask_box(mask, margin=1)
        if box is None:
            continue
        depth = cv2.distanceTransform(mask[box].astype(np.uint8), cv2.DIST_L2, 3)
        deeper = depth > deepest[box]
        owner[box][deeper] = index
        np.maximum(deepest[box], depth, out=deepest[box])
    return owner


def owner_masks(owner: np.ndarray, count: int) -> list[np.ndarray]:
    """(H, W) owner indices -> ``count`` (H, W) uint8 composition masks (255 where the camera is used)."""
    return [cv2.compare(owner, index, cv2.CMP_EQ) for index in range(count)]


@dataclass(frozen=True)
class BlendWeights:
    """Each camera's normalised blend weight on the block of the canvas its feather reaches (zero
    outside it): a camera covers a fraction of the canvas, so the weights of N cameras take far
    less memory than N whole canvases."""

    shape: tuple[int, int]  # (H, W) of the canvas
    boxes: list[Box | None]  # per camera; None for a camera that owns no pixel
    blocks: list[np.ndarray | None]  # per camera, (h, w) float32 on its box

    def full(self) -> np.ndarray:
        """(N, H, W) float32 weights on the whole canvas."""
        out = np.zeros((len(self.blocks), *self.shape), np.float32)
        for weight, box, block in zip(out, self.boxes, self.blocks):
            if box is not None:
                weight[box] = block
        return out

    def at(self, camera: int, flat: np.ndarray) -> np.ndarray:
        """(P,) float32 weights of one camera at (P,) flat canvas indices (zero outside its block)."""
        out = np.zeros(flat.shape, np.float32)
        box, block = self.boxes[camera], self.blocks[camera]
        if box is None:
            return out
        rows, cols = np.divmod(flat, self.shape[1])
        inside = (rows >= box[0].start) & (rows < box[0].stop) & (cols >= box[1].start) & (cols < box[1].stop)
        out[inside] = block[rows[inside] - box[0].start, cols[inside] - box[1].start]
        return out


def blend_weights(composition_masks: Sequence[np.ndarray], warp_masks: Sequence[np.ndarray]) -> BlendWeights:
    """Per camera, weights summing to 1 (over the cameras) wherever any camera has data."""
    shape = composition_masks[0].shape
    total = np.zeros(shape, np.float32)
    boxes, blocks = [], []
    for owned, valid in zip(composition_masks, warp_masks):
        # The feather reaches FEATHER_PX // 2 beyond the owned block; one more pixel of margin and
        # the blur's reflected border sees only zeros: the block gives what the whole canvas would.
        box = mask_box(owned, margin=FEATHER_PX // 2 + 1)
        boxes.append(box)
        if box is None:
            blocks.append(None)
            continue
        mine = owned[box] > 0
        feathered = cv2.blur(mine.astype(np.float32), (FEATHER_PX, FEATHER_PX)) * valid[box]
        # A pixel that one camera sees only outside every feather band still needs its owner's weight.
        block = np.maximum(feathered, mine * OWNER_FLOOR).astype(np.float32, copy=False)
        blocks.append(block)
        total[box] += block
    for box, block in zip(boxes, blocks):
        if box is not None:
            np.divide(block, total[box], out=block, where=total[box] > 0)
    return BlendWeights(shape, boxes, blocks)


def blend(warped: Sequence[np.ndarray], weights: BlendWeights) -> np.ndarray:
    """Weighted sum of (H, W, 3) uint8 warped images -> (H, W, 3) uint8."""
    out = np.zeros(warped[0].shape, np.float32)
    for image, box, block in zip(warped, weights.boxes, weights.blocks):
        if box is not None:
            out[box] += image[box].astype(np.float32) * block[..., None]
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
    boxes = [mask_box(mask) for mask in warp_masks]
    for i, j in pairs:
        box = box_overlap(boxes[i], boxes[j])
        if box is None:
            continue
        overlap = warp_masks[i][box] & warp_masks[j][box]
        pixels = int(np.count_nonzero(overlap))
        if pixels:
            stats.append((i, j, pixels, warped[i][box][overlap].mean(0), warped[j][box][overlap].mean(0)))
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


def apply_gain(image: np.ndarray, gain: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(h, w, 3) uint8 image times a (3,) per-channel gain, rounded to the nearest level (ties to
    even) and clipped -> (h, w, 3) uint8, into ``out`` when given one of that shape (use the
    returned array either way).

    ``cv2.transform`` with a diagonal matrix: a third faster than a per-channel ``cv2.LUT``.
    """
    return cv2.transform(image, np.diag(np.asarray(gain, np.float64)), dst=out)

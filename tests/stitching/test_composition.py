"""Composition: ownership masks partition the canvas; exposure gains equalise overlapping cameras."""

from __future__ import annotations

import numpy as np
import pytest

from chatstitch.stitching.composition import (
    apply_gain,
    blend_weights,
    exposure_gains,
    midline_owner,
    owner_masks,
)


def ownership_masks(warp_masks):
    """The stitcher's default composition: the midline owners as uint8 masks."""
    return owner_masks(midline_owner(warp_masks), len(warp_masks))


def _pair(darker: float):
    rng = np.random.default_rng(1)
    scene = rng.integers(60, 200, (40, 120, 3)).astype(np.float64)
    left = np.zeros_like(scene)
    right = np.zeros_like(scene)
    left[:, :80] = scene[:, :80]
    right[:, 40:] = scene[:, 40:] * darker
    masks = [np.zeros((40, 120), bool), np.zeros((40, 120), bool)]
    masks[0][:, :80] = True
    masks[1][:, 40:] = True
    return [left.astype(np.uint8), np.clip(right, 0, 255).astype(np.uint8)], masks


def test_gains_equalise_an_exposure_step():
    images, masks = _pair(darker=0.7)
    gains = exposure_gains(images, masks, [(0, 1)])
    overlap = masks[0] & masks[1]
    means = [apply_gain(im, g)[overlap].mean() for im, g in zip(images, gains)]
    before = abs(images[0][overlap].mean() - images[1][overlap].mean())
    assert abs(means[0] - means[1]) < 0.2 * before
    assert gains[0].mean() < 1.0 < gains[1].mean()  # both move, the prior keeps them near 1


def test_equal_exposure_keeps_unit_gains():
    images, masks = _pair(darker=1.0)
    assert exposure_gains(images, masks, [(0, 1)]) == pytest.approx(np.ones((2, 3)), abs=1e-3)
    assert exposure_gains(images, masks, []) == pytest.approx(np.ones((2, 3)))


def test_ownership_partitions_covered_pixels_and_splits_the_overlap():
    _, masks = _pair(darker=1.0)
    owners = ownership_masks(masks)
    assert np.array_equal(((owners[0] > 0).astype(int) + (owners[1] > 0)), np.ones((40, 120), int))
    columns = np.nonzero((owners[0] > 0).all(axis=0))[0]
    assert 55 <= columns.max() <= 65  # the seam falls in the middle of the 40..80 overlap


def test_block_wise_composition_equals_the_whole_canvas_formula():
    """Ownership and weights are computed on each camera's block; the whole canvas must give the same."""
    import cv2

    from chatstitch.stitching.composition import FEATHER_PX

    height, width = 90, 400
    rng = np.random.default_rng(2)
    warp_masks = []
    for left in (0, 110, 230):  # interior blocks, the canvas edges, and ragged borders all occur
        mask = np.zeros((height, width), bool)
        mask[5 + rng.integers(0, 4) : height - rng.integers(0, 4), left : left + 170] = True
        mask[rng.integers(0, height, 40), rng.integers(left, left + 170, 40)] = False
        warp_masks.append(mask)
    depth = np.stack([cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3) for m in warp_masks])
    owner, covered = np.argmax(depth, axis=0), depth.max(axis=0) > 0
    expected_masks = [((owner == i) & covered).astype(np.uint8) * 255 for i in range(len(warp_masks))]
    masks = ownership_masks(warp_masks)
    assert all(np.array_equal(a, b) for a, b in zip(masks, expected_masks))
    weights = np.stack(
        [
            cv2.blur(owned.astype(np.float32) / 255.0, (FEATHER_PX, FEATHER_PX)) * valid
            for owned, valid in zip(masks, warp_masks)
        ]
    )
    weights = np.maximum(weights, np.stack([m > 0 for m in masks]).astype(np.float32) * 1e-3)
    total = weights.sum(axis=0, keepdims=True)
    expected = np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)
    assert np.array_equal(blend_weights(masks, warp_masks).full(), expected)


def test_blend_weights_read_at_canvas_indices_match_the_whole_canvas():
    _, masks = _pair(darker=1.0)
    extra = np.zeros_like(masks[0])  # a camera that owns nothing has no block and weighs zero
    cameras = [*masks, extra]
    weights = blend_weights(ownership_masks(cameras), cameras)
    full = weights.full()
    assert weights.boxes[2] is None and not full[2].any()
    flat = np.random.default_rng(3).integers(0, full[0].size, 500)
    for camera in range(3):
        assert np.array_equal(weights.at(camera, flat), full[camera].ravel()[flat])
    assert np.allclose(full.sum(axis=0), 1.0, atol=1e-6)


def test_apply_gain_rounds_the_product_at_every_level_into_a_given_buffer():
    levels = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    rng = np.random.default_rng(7)
    for gain in rng.uniform(0.4, 2.5, (20, 3)):
        buffer = np.empty_like(levels)
        out = apply_gain(levels, gain, out=buffer)
        exact = np.clip(np.rint(levels * gain), 0, 255)  # ties to even, as cv2 rounds
        assert out is buffer or np.shares_memory(out, buffer)
        assert np.array_equal(out, exact.astype(np.uint8))
    # a tie goes to the even level, not always up
    assert apply_gain(np.full((1, 1, 3), 3, np.uint8), np.array([1.5, 0.5, 1.0]))[0, 0].tolist() == [4, 2, 3]

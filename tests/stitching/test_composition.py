"""Composition: ownership masks partition the canvas; exposure gains equalise overlapping cameras."""

from __future__ import annotations

import numpy as np
import pytest

from chatstitch.stitching.composition import apply_gain, exposure_gains, ownership_masks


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

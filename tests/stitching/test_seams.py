"""Seam finding: each pairwise cut runs where its two images agree, across a wrap too, and the
owners still partition the covered canvas."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from chatstitch.stitching.composition import midline_owner
from chatstitch.stitching.seams import find_owner

HEIGHT, WIDTH = 120, 400
BLOB = (slice(40, 80), slice(175, 225))  # where the two images disagree (parallax), on the midline


def _pair(roll: int = 0):
    """Two cameras overlapping on columns 150..250 (rolled by ``roll``), disagreeing only in BLOB."""
    rng = np.random.default_rng(4)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (HEIGHT, WIDTH, 3)).astype(np.float32), (0, 0), 4)
    scene = np.clip((texture - texture.mean()) * 4 + 100, 0, 200).astype(np.uint8)
    other = scene.copy()
    other[BLOB] += np.uint8(50)
    masks = [np.zeros((HEIGHT, WIDTH), bool), np.zeros((HEIGHT, WIDTH), bool)]
    masks[0][:, :250], masks[1][:, 150:] = True, True
    images = [np.where(masks[0][..., None], scene, 0), np.where(masks[1][..., None], other, 0)]
    return [np.roll(a, roll, axis=1).astype(a.dtype) for a in images], [
        np.roll(m, roll, axis=1) for m in masks
    ]


def _seam_columns(owner: np.ndarray, roll: int) -> np.ndarray:
    """Per row, the first (unrolled) column camera 1 owns."""
    return np.argmax(np.roll(owner, -roll, axis=1) == 1, axis=1)


@pytest.mark.parametrize("roll", [0, 300])  # 300: the overlap straddles the edge of a wrapping canvas
def test_the_cut_goes_around_where_the_images_disagree(roll):
    images, masks = _pair(roll)
    gains = np.ones((2, 3))
    midline = find_owner(images, masks, gains, [(0, 1)], wraps=roll > 0)  # the default
    assert np.array_equal(midline, midline_owner(masks))
    assert np.all(np.abs(_seam_columns(midline, roll) - 200) <= 1)  # the middle of 150..250
    cut = find_owner(images, masks, gains, [(0, 1)], wraps=roll > 0, finder="dp")
    seams = _seam_columns(cut, roll)[BLOB[0]]
    assert np.all((seams < BLOB[1].start) | (seams > BLOB[1].stop))
    covered = masks[0] | masks[1]
    assert np.array_equal(cut < 2, covered)  # every covered pixel has an owner that sees it
    assert not np.any((cut == 0) & ~masks[0]) and not np.any((cut == 1) & ~masks[1])


def test_a_pixel_a_third_camera_owns_stays_its_own():
    images, masks = _pair()
    third = np.zeros((HEIGHT, WIDTH), bool)
    third[:40, 100:300] = True  # over the whole top of the overlap: the deepest there
    images.append(np.full((HEIGHT, WIDTH, 3), 128, np.uint8))
    masks.append(third)
    before = midline_owner(masks)
    after = find_owner(images, masks, np.ones((3, 3)), [(0, 1)], wraps=False, finder="dp")
    assert np.array_equal(after == 2, before == 2)
    assert np.array_equal(after < 3, masks[0] | masks[1] | masks[2])

"""The seam metric: known shifts give the expected PSNR drop; identical images give the cap."""

from __future__ import annotations

import math

import numpy as np
import pytest
from skimage import data

from chatstitch.stitching.metrics import (
    PSNR_CAP_DB,
    adjacent_pairs,
    gain_normalised_psnr,
    psnr,
    score_set,
    seam_score,
)


@pytest.fixture(scope="module")
def photo() -> np.ndarray:
    return np.ascontiguousarray(data.astronaut()[:, :, ::-1])


def test_identical_images_score_the_documented_cap(photo):
    mask = np.ones(photo.shape[:2], bool)
    score = seam_score(photo, mask, photo, mask, (0, 1))
    assert score.psnr == pytest.approx(PSNR_CAP_DB) and PSNR_CAP_DB == pytest.approx(148.13, abs=0.01)
    assert score.ssim == pytest.approx(1.0)
    assert score.overlap_frac == 1.0


def test_constant_offset_gives_the_analytic_psnr():
    a = np.full((40, 40, 3), 100, np.uint8)
    b = a + 10
    assert psnr(a, b) == pytest.approx(10 * math.log10(255**2 / 100))
    assert gain_normalised_psnr(a.reshape(-1, 3), (a * 2).reshape(-1, 3)) == pytest.approx(PSNR_CAP_DB)


def test_psnr_drops_monotonically_with_a_known_shift(photo):
    mask = np.zeros(photo.shape[:2], bool)
    mask[50:450, 50:450] = True
    scores = []
    for shift in (0, 1, 2, 4, 8):
        moved = np.roll(photo, shift, axis=1)
        scores.append(seam_score(photo, mask, moved, mask, (0, 1)))
    psnrs = [s.psnr for s in scores]
    assert psnrs[0] == pytest.approx(PSNR_CAP_DB)
    assert all(a > b for a, b in zip(psnrs, psnrs[1:]))
    # A one-pixel shift of a natural photo costs well over 100 dB from the cap but stays above 20 dB.
    assert 20 < psnrs[1] < 40 and psnrs[-1] < psnrs[1] - 5
    assert scores[1].ssim > scores[-1].ssim


def test_only_the_overlap_counts(photo):
    mask_a = np.zeros(photo.shape[:2], bool)
    mask_b = np.zeros_like(mask_a)
    mask_a[:, :300] = True
    mask_b[:, 200:] = True
    other = photo.copy()
    other[:, 300:] = 0  # outside the overlap: must not change the score
    score = seam_score(photo, mask_a, other, mask_b, (0, 1))
    assert score.psnr == pytest.approx(PSNR_CAP_DB)
    assert score.overlap_px == 100 * 512
    assert score.overlap_frac == pytest.approx(100 / 300)


def test_tiny_overlap_is_not_scored(photo):
    mask_a = np.zeros(photo.shape[:2], bool)
    mask_b = np.zeros_like(mask_a)
    mask_a[:5, :5] = True
    mask_b[:5, :5] = True
    assert seam_score(photo, mask_a, photo, mask_b, (0, 1)).psnr is None


def test_pairs_of_open_and_closed_sets(photo):
    assert adjacent_pairs(4, closed=False) == [(0, 1), (1, 2), (2, 3)]
    assert adjacent_pairs(4, closed=True)[-1] == (3, 0)
    mask = np.ones(photo.shape[:2], bool)
    result = score_set([(photo, mask)] * 3, closed=True)
    assert len(result.seams) == 3 and result.psnr == pytest.approx(PSNR_CAP_DB)


def test_seam_artefact_is_zero_for_aligned_cameras_and_grows_with_ghosting(photo):
    from chatstitch.stitching.metrics import seam_artefact

    height, width = 200, 300
    scene = photo[:height, :width]
    masks = (np.zeros((height, width), bool), np.zeros((height, width), bool))
    masks[0][:, :200], masks[1][:, 100:] = True, True

    def cameras(shift: int) -> tuple[np.ndarray, np.ndarray]:
        right = np.roll(scene, shift, axis=1)  # the same scene, misaligned by ``shift`` pixels
        return tuple(np.where(m[..., None], im, 0).astype(np.uint8) for m, im in zip(masks, (scene, right)))

    def composite(sources, right_weight: np.ndarray) -> np.ndarray:
        mixed = sources[0] * (1 - right_weight[None, :, None]) + sources[1] * right_weight[None, :, None]
        return mixed.round().astype(np.uint8)

    columns = np.arange(width)
    hard_cut = (columns >= 150).astype(np.float64)
    whole_overlap = np.clip((columns - 100) / 100, 0, 1)  # a feather as wide as the overlap
    unit = np.ones((2, 3))
    aligned = cameras(0)
    assert seam_artefact(composite(aligned, hard_cut), aligned, masks, unit) == pytest.approx(0.0)
    assert seam_artefact(composite(aligned, whole_overlap), aligned, masks, unit) == pytest.approx(
        0.0, abs=0.3
    )
    misaligned = cameras(6)
    cut = seam_artefact(composite(misaligned, hard_cut), misaligned, masks, unit)
    ghost = seam_artefact(composite(misaligned, whole_overlap), misaligned, masks, unit)
    assert 0.3 < cut < ghost / 3  # one broken column of edges is less than a whole overlap of double edges
    # the sources are compared after the composite's exposure gains
    even = aligned[0] // 2 * 2, aligned[1] // 2 * 2
    halved = even[0], even[1] // 2
    brighter = np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]])
    assert seam_artefact(composite(even, hard_cut), halved, masks, brighter) == pytest.approx(0.0)
    tiny = (masks[0], np.zeros_like(masks[1]))
    tiny[1][:5, 195:205] = True
    assert seam_artefact(aligned[0], aligned, tiny, unit) is None

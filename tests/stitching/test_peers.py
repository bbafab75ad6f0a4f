"""Peer stitchers: cv2.Stitcher (both modes) and OpenStitching with recovered per-image warps."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from skimage import data as skdata

from chatstitch.stitching.peers import PEERS, PeerResult, _openstitching, place_on_canvas, run_peer

SHARED_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
WEIR = SHARED_DATA / "real_sets" / "weir"
WIDTH = 600  # the 1333 px originals stitch the same, only slower

# Measured on the weir set at 600 px: aligned overlap PSNR of the raw warps is ~15.9 dB (pair 0-1)
# and ~16.8 dB (pair 1-2); shifting the second image by 40 px drops it to ~10.5 / ~12.6 dB, and two
# unrelated photos score ~8.5 dB. The thresholds sit between with a margin for OpenStitching's
# run-to-run jitter (its panorama size varies by a pixel or two between identical runs).
ALIGNED_MIN_DB = 14.0
SHIFT_PX = 40
SHIFT_DROP_MIN_DB = 2.0


def psnr_in(a: np.ndarray, b: np.ndarray, where: np.ndarray) -> float:
    """PSNR of (H, W, 3) uint8 ``a`` vs ``b`` over the (H, W) bool ``where``, all channels pooled."""
    diff = a[where].astype(np.float64) - b[where].astype(np.float64)
    return 10 * math.log10(255.0**2 / max(float(np.mean(diff**2)), 1e-10))


def shifted(img: np.ndarray, mask: np.ndarray, dx: int) -> tuple[np.ndarray, np.ndarray]:
    """``img`` (H, W, 3) and ``mask`` (H, W) moved ``dx`` px right, zero/False where they enter."""
    out, out_mask = np.zeros_like(img), np.zeros_like(mask)
    out[:, dx:], out_mask[:, dx:] = img[:, :-dx], mask[:, :-dx]
    return out, out_mask


@pytest.fixture(scope="module")
def weir() -> list[np.ndarray]:
    """The three weir photos, left to right, (H, 600, 3) uint8 BGR."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder absent: {SHARED_DATA}")
    images = []
    for i in (1, 2, 3):
        img = cv2.imread(str(WEIR / f"weir_{i}.jpg"))
        assert img is not None, f"cannot read weir_{i}.jpg"
        height = round(img.shape[0] * WIDTH / img.shape[1])
        images.append(cv2.resize(img, (WIDTH, height), interpolation=cv2.INTER_AREA))
    return images


@pytest.fixture(scope="module")
def unrelated() -> list[np.ndarray]:
    """Two photos with nothing in common, BGR uint8."""
    return [
        cv2.cvtColor(skdata.astronaut(), cv2.COLOR_RGB2BGR),
        cv2.cvtColor(skdata.coffee(), cv2.COLOR_RGB2BGR),
    ]


@pytest.fixture(scope="module")
def weir_openstitching(weir: list[np.ndarray]) -> PeerResult:
    """One OpenStitching run on the weir set, shared by the tests that inspect it."""
    return run_peer("openstitching", weir)


@pytest.mark.parametrize("name", ["opencv-panorama", "opencv-scans"])
def test_opencv_stitches_weir(weir: list[np.ndarray], name: str) -> None:
    result = run_peer(name, weir)
    assert result.error is None
    assert result.method == name
    assert result.panorama is not None and result.panorama.dtype == np.uint8
    assert result.panorama.ndim == 3 and result.panorama.shape[2] == 3
    # Three 600 px images with partial overlap make something clearly wider than one of them.
    assert result.panorama.shape[1] > 1.3 * WIDTH
    assert result.warped is None and result.kept is None
    assert result.seconds > 0


def test_openstitching_stitches_weir(weir_openstitching: PeerResult) -> None:
    result = weir_openstitching
    assert result.error is None
    assert result.panorama is not None and result.panorama.dtype == np.uint8
    assert result.panorama.shape[2] == 3 and result.panorama.shape[1] > 1.3 * WIDTH
    assert result.kept == [0, 1, 2]  # with default settings it keeps the whole weir set


def test_openstitching_warps_are_canvas_aligned(weir_openstitching: PeerResult) -> None:
    result = weir_openstitching
    assert result.warped is not None and result.kept is not None and result.panorama is not None
    assert len(result.warped) == len(result.kept)
    canvas = result.panorama.shape[:2]
    for img, mask in result.warped:
        assert img.shape == (*canvas, 3) and img.dtype == np.uint8
        assert mask.shape == canvas and mask.dtype == bool
        assert mask.sum() > 0.1 * mask.size
        assert not img[~mask].any()  # zero outside its footprint
    # Together the raw warps cover the (cropped) panorama.
    assert np.logical_or.reduce([mask for _, mask in result.warped]).mean() > 0.99


def test_openstitching_warps_overlap_where_aligned(weir_openstitching: PeerResult) -> None:
    warped = weir_openstitching.warped
    assert warped is not None
    for (img_a, mask_a), (img_b, mask_b) in itertools.pairwise(warped):
        overlap = mask_a & mask_b
        assert overlap.sum() > 1000
        aligned = psnr_in(img_a, img_b, overlap)
        moved, moved_mask = shifted(img_b, mask_b, SHIFT_PX)
        misaligned = psnr_in(img_a, moved, mask_a & moved_mask)
        assert aligned > ALIGNED_MIN_DB, (aligned, misaligned)
        assert aligned - misaligned > SHIFT_DROP_MIN_DB, (aligned, misaligned)


@pytest.mark.parametrize("name", ["opencv-panorama", "opencv-scans"])
def test_opencv_fails_readably_on_unrelated(unrelated: list[np.ndarray], name: str) -> None:
    result = run_peer(name, unrelated)
    assert result.panorama is None and result.warped is None
    assert result.error is not None and result.error.startswith("cv2.")
    assert "\n" not in result.error
    assert "ERR_" in result.error or "cv2.error" in result.error


def test_openstitching_fails_cleanly_on_unrelated(unrelated: list[np.ndarray]) -> None:
    result = run_peer("openstitching", unrelated)
    assert result.panorama is None and result.warped is None and result.kept is None
    assert result.error is not None and "\n" not in result.error
    assert result.error.startswith("StitchingError:")


def test_openstitching_single_image_is_an_error_not_a_raise(unrelated: list[np.ndarray]) -> None:
    result = run_peer("openstitching", unrelated[:1])
    assert result.panorama is None and result.error is not None


def test_unknown_peer_raises_value_error() -> None:
    with pytest.raises(ValueError, match="unknown peer"):
        run_peer("hugin", [])
    assert "openstitching" in PEERS and len(PEERS) == 3


def test_openstitching_module_is_the_installed_package() -> None:
    # Our own chatstitch.stitching shadows it when the repo root is on sys.path.
    import chatstitch.stitching as ours

    module = _openstitching()
    assert hasattr(module, "Stitcher")
    assert Path(module.__file__).resolve().parent != Path(ours.__file__).resolve().parent


def test_place_on_canvas_offsets_by_min_corner() -> None:
    img = np.full((2, 3, 3), 7, np.uint8)
    mask = np.array([[255, 255, 0], [255, 255, 255]], np.uint8)
    placed = place_on_canvas([img, img], [mask, mask], [(-5, 10), (-3, 11)], (3, 5))
    (a, ma), (b, mb) = placed
    assert ma[:2, :3].tolist() == (mask > 0).tolist() and not ma[2].any()
    assert mb[1:, 2:].tolist() == (mask > 0).tolist() and not mb[0].any()
    assert a[0, 2].tolist() == [0, 0, 0]  # outside the mask stays zero
    assert b[2, 4].tolist() == [7, 7, 7]

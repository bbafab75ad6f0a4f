"""The benchmark's peer stitchers, run on our image sets and returned in one shape.

Three peers:

- ``opencv-panorama`` / ``opencv-scans``: ``cv2.Stitcher`` in its PANORAMA (rotation model, spherical
  warp) and SCANS (affine model, planar) modes. They only hand back the blended panorama, so
  ``warped`` is ``None``.
- ``openstitching``: the OpenStitching package (``stitching`` on PyPI, ``stitching-headless``) with its
  default settings. Besides the panorama we record its *raw* per-image warps at final resolution
  (after its crop, before exposure compensation and blending) and place them on a canvas in the
  panorama's coordinates, so seams can be scored with the same overlap PSNR as our methods.

Every stitching failure comes back as ``PeerResult.error`` (one line); only a bad peer name raises.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import sys
import time
import warnings
from dataclasses import dataclass
from functools import cache
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from chatstitch.errors import InputError

PEERS: tuple[str, ...] = ("opencv-panorama", "opencv-scans", "openstitching")

# Readable names for cv2.Stitcher's status codes (cv::Stitcher::Status).
_CV_STATUS: dict[int, tuple[str, str]] = {
    cv2.Stitcher_OK: ("OK", "ok"),
    cv2.Stitcher_ERR_NEED_MORE_IMGS: ("ERR_NEED_MORE_IMGS", "need more images"),
    cv2.Stitcher_ERR_HOMOGRAPHY_EST_FAIL: ("ERR_HOMOGRAPHY_EST_FAIL", "homography estimation failed"),
    cv2.Stitcher_ERR_CAMERA_PARAMS_ADJUST_FAIL: (
        "ERR_CAMERA_PARAMS_ADJUST_FAIL",
        "camera parameter adjustment failed",
    ),
}
_CV_MODES: dict[str, int] = {
    "opencv-panorama": cv2.Stitcher_PANORAMA,
    "opencv-scans": cv2.Stitcher_SCANS,
}


@dataclass
class PeerResult:
    """What one peer made of one image set.

    - ``panorama``: (H, W, 3) uint8 BGR, ``None`` on failure.
    - ``warped``: one ``(image (H, W, 3) uint8, mask (H, W) bool)`` per *kept* input, in input order,
      all on the same canvas (the panorama's H, W); ``None`` when the peer does not expose its warps.
    - ``kept``: indices of the inputs the peer actually used; ``None`` when unknown (cv2 peers, or a
      failure before the peer chose its subset).
    """

    method: str
    panorama: np.ndarray | None
    warped: list[tuple[np.ndarray, np.ndarray]] | None
    seconds: float
    error: str | None
    kept: list[int] | None


def run_peer(name: str, images: list[np.ndarray]) -> PeerResult:
    """Stitch ``images`` ((H, W, 3) uint8 BGR each, left to right) with the peer ``name``.

    Raises ``InputError`` (a ``ValueError``) for a name not in ``PEERS``; never raises for a stitch
    that fails.
    """
    if name in _CV_MODES:
        return _run_opencv(name, images)
    if name == "openstitching":
        return _run_openstitching(images)
    raise InputError(f"unknown peer {name!r}: choose one of {', '.join(PEERS)}")


def _one_line(exc: BaseException) -> str:
    """``ExceptionClass: message`` on one line (cv2 and OpenStitching messages span several)."""
    message = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


# --- OpenCV's high-level stitcher ------------------------------------------------------------------


def _status_error(status: int) -> str | None:
    """One-line error for a non-OK ``cv2.Stitcher`` status, ``None`` for OK."""
    if status == cv2.Stitcher_OK:
        return None
    code, meaning = _CV_STATUS.get(status, (f"status {status}", "unknown status"))
    return f"cv2.Stitcher: {code} ({meaning})"


def _run_opencv(name: str, images: list[np.ndarray]) -> PeerResult:
    """Run ``cv2.Stitcher`` in the mode for ``name``; the panorama is (H, W, 3) uint8 BGR."""
    start = time.perf_counter()
    panorama: np.ndarray | None = None
    try:
        stitcher = cv2.Stitcher.create(_CV_MODES[name])
        status, result = stitcher.stitch(images)
        error = _status_error(status)
        # A non-OK status can still come with a stale or empty array: only trust it on OK.
        if error is None:
            if result is None or result.size == 0:
                error = "cv2.Stitcher: OK but returned an empty panorama"
            else:
                panorama = np.ascontiguousarray(result[..., :3], dtype=np.uint8)
    except cv2.error as exc:
        error = "cv2.error: " + " ".join(str(exc).split())
    except Exception as exc:  # noqa: BLE001 - a peer failure is a result, not a crash
        error = _one_line(exc)
    return PeerResult(name, panorama, None, time.perf_counter() - start, error, None)


# --- OpenStitching ---------------------------------------------------------------------------------


@cache
def _openstitching() -> ModuleType:
    """The installed OpenStitching package.

    Our own subpackage is also called ``stitching``: when the repository root is on ``sys.path``
    (``python -m pytest`` from it does that) a plain ``import stitching`` finds *ours*. In that case
    load the installed distribution's files under a private module name, leaving ``sys.modules``'s
    ``stitching`` entry alone for everybody else.
    """
    module = importlib.import_module("stitching")
    if hasattr(module, "Stitcher"):
        return module
    init = importlib.metadata.distribution("stitching-headless").locate_file("stitching/__init__.py")
    private = "_chatstitch_openstitching"
    spec = importlib.util.spec_from_file_location(
        private, str(init), submodule_search_locations=[str(init.parent)]
    )
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load OpenStitching from {init}")
    loaded = importlib.util.module_from_spec(spec)
    sys.modules[private] = loaded  # its relative imports resolve through this entry
    spec.loader.exec_module(loaded)
    return loaded


@dataclass
class _FinalWarps:
    """OpenStitching's final-resolution warps, as fed to its compensator and blender.

    ``imgs[k]`` (h, w, 3) uint8 and ``masks[k]`` (h, w) uint8 {0, 255} sit at ``corners[k]`` (x, y)
    on the panorama plane; ``sizes[k]`` is the (w, h) it declared to its blender.
    """

    imgs: list[np.ndarray]
    masks: list[np.ndarray]
    corners: list[tuple[int, int]]
    sizes: list[tuple[int, int]]


def _recording_stitcher(module: ModuleType) -> Any:
    """An OpenStitching ``Stitcher`` (default settings) that keeps its final-resolution warps.

    Rather than re-running the pipeline a second time, this hooks the step of ``Stitcher.stitch``
    that yields the cropped final-resolution warps: the lazy generators are materialised once,
    a copy is kept, and the same values are handed on, so the recorded warps are exactly what its
    blender received (same cameras, same crop) and the run costs no extra stages.
    """

    class RecordingStitcher(module.Stitcher):  # type: ignore[misc, name-defined]
        final_warps: _FinalWarps | None = None

        def crop_final_resolution(self, imgs, masks, corners, sizes):
            imgs, masks, corners, sizes = super().crop_final_resolution(imgs, masks, corners, sizes)
            imgs, masks = list(imgs), list(masks)
            # Copies: the exposure compensator may correct the images in place afterwards.
            self.final_warps = _FinalWarps(
                [np.array(img) for img in imgs],
                [np.array(mask) for mask in masks],
                [(int(x), int(y)) for x, y in corners],
                [(int(w), int(h)) for w, h in sizes],
            )
            return iter(imgs), iter(masks), corners, sizes

    return RecordingStitcher()


def _kept_indices(stitcher: Any) -> list[int] | None:
    """Input indices that survived OpenStitching's subset step, in input order.

    Its numpy-image loader names inputs "1".."n" and subsets that name list alongside the images.
    """
    try:
        return sorted(int(name) - 1 for name in stitcher.images.names)
    except (AttributeError, AssertionError, ValueError):
        return None


def place_on_canvas(
    imgs: list[np.ndarray], masks: list[np.ndarray], corners: list[tuple[int, int]], shape: tuple[int, int]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Paste each warped ``imgs[k]`` (h, w, 3) with ``masks[k]`` (h, w) at ``corners[k]`` (x, y).

    The canvas origin is the minimum corner and its size ``shape`` (H, W); returns per image an
    (H, W, 3) uint8 image, zero outside its mask, and an (H, W) bool mask. Parts outside the canvas
    (rounding of the crop rectangles can overhang by a pixel) are clipped.
    """
    height, width = shape
    x0 = min(x for x, _ in corners)
    y0 = min(y for _, y in corners)
    placed: list[tuple[np.ndarray, np.ndarray]] = []
    for img, mask, (cx, cy) in zip(imgs, masks, corners, strict=True):
        canvas = np.zeros((height, width, 3), np.uint8)
        canvas_mask = np.zeros((height, width), bool)
        x, y = cx - x0, cy - y0
        h = min(img.shape[0], mask.shape[0], height - y)
        w = min(img.shape[1], mask.shape[1], width - x)
        if h > 0 and w > 0:
            inside = mask[:h, :w] > 0
            # The warp fills outside its footprint by reflection: keep only the mask's pixels.
            canvas[y : y + h, x : x + w][inside] = img[:h, :w, :3][inside]
            canvas_mask[y : y + h, x : x + w] = inside
        placed.append((canvas, canvas_mask))
    return placed


def _canvas_shape(warps: _FinalWarps) -> tuple[int, int]:
    """(H, W) of the union of the declared warp rectangles, which is what OpenStitching blends into."""
    x0 = min(x for x, _ in warps.corners)
    y0 = min(y for _, y in warps.corners)
    x1 = max(x + w for (x, _), (w, _) in zip(warps.corners, warps.sizes, strict=True))
    y1 = max(y + h for (_, y), (_, h) in zip(warps.corners, warps.sizes, strict=True))
    return y1 - y0, x1 - x0


def _recover_warped(
    warps: _FinalWarps | None, kept: list[int] | None, panorama: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """Canvas-placed warps ordered by input index, or ``None`` if they do not line up with the panorama."""
    if warps is None or kept is None or len(kept) != len(warps.imgs):
        return None
    shape = _canvas_shape(warps)
    # The blender's output is the union rectangle; anything else means the coordinates are not the
    # panorama's and seam scores would be meaningless.
    if shape != panorama.shape[:2]:
        return None
    placed = place_on_canvas(warps.imgs, warps.masks, warps.corners, shape)
    order = sorted(range(len(kept)), key=lambda k: kept[k])
    return [placed[k] for k in order]


def _run_openstitching(images: list[np.ndarray]) -> PeerResult:
    """Run OpenStitching with its defaults and recover its raw warps (see ``_recording_stitcher``)."""
    start = time.perf_counter()
    try:
        module = _openstitching()
        stitcher = _recording_stitcher(module)
        with warnings.catch_warnings():
            # "Not all images are included": reported through ``kept`` instead.
            warnings.simplefilter("ignore", module.stitching_error.StitchingWarning)
            panorama = stitcher.stitch(list(images))
        if panorama is None or panorama.size == 0:
            raise RuntimeError("OpenStitching returned an empty panorama")
        panorama = np.ascontiguousarray(panorama[..., :3], dtype=np.uint8)
    except Exception as exc:  # noqa: BLE001 - a peer failure is a result, not a crash
        # kept=None: before its subset step the name list still holds every input, which would
        # wrongly claim they were all used.
        return PeerResult("openstitching", None, None, time.perf_counter() - start, _one_line(exc), None)
    kept = _kept_indices(stitcher)
    try:
        warped = _recover_warped(stitcher.final_warps, kept, panorama)
    except Exception:  # noqa: BLE001 - a missing warp recovery still leaves a valid panorama
        warped = None
    return PeerResult("openstitching", panorama, warped, time.perf_counter() - start, None, kept)

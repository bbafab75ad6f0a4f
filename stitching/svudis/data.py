"""Training pairs for SV-UDIS: adjacent cameras of synthetic rings and pairs cut from real photos.

A sample is a reference and a target at the network's size, (3, H, W) float RGB in [0, 1], each with
its validity mask (1, H, W): both come from each camera's own cylinder image, so their black
borders are masked out. Photo pairs imitate neighbouring car cameras: two windows of one photo
with a horizontal offset (overlap 15-60 %), the target's corners jittered by a random homography,
separate exposure, and a cylinder mask of a random field of view. The training rings use seeds
the benchmark never uses (the benchmark's are 1000 * n + k, below 9000).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from chatstitch.stitching.cylinder import cylinder_maps
from chatstitch.stitching.rig import intrinsics_from_fov, load_images, load_rig

TRAINING_SEED_BASE = 100_000
RING_FOV_RANGE = (64.0, 90.0)  # the benchmark's spread of rigs
RING_OVERLAP_RANGE = (0.05, 0.40)
RING_BASELINE_SCALES = (0.5, 1.0, 1.5)
RING_SIZE = (640, 360)
PHOTO_OVERLAP_RANGE = (0.15, 0.6)
PHOTO_CORNER_JITTER = 0.06  # of the window size
PHOTO_FOV_RANGE = (60.0, 120.0)


@dataclass
class Pair:
    reference: torch.Tensor  # (3, H, W)
    target: torch.Tensor
    reference_valid: torch.Tensor  # (1, H, W)
    target_valid: torch.Tensor
    features: tuple[torch.Tensor, ...] | None = None  # a frozen backbone's, computed once


def generate_rings(count: int, work_dir: Path, progress: bool = False) -> list[Path]:
    """``count`` synthetic rigs (N = 3..6, FOV, overlap and baseline spread) under ``work_dir``, cached."""
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    folders = []
    rng = np.random.default_rng(TRAINING_SEED_BASE)
    for i in range(count):
        config = SynthConfig(
            n_cameras=int(rng.integers(3, 7)),
            fov_deg=round(float(rng.uniform(*RING_FOV_RANGE)), 1),
            overlap=round(float(rng.uniform(*RING_OVERLAP_RANGE)), 3),
            baseline_scale=float(RING_BASELINE_SCALES[i % len(RING_BASELINE_SCALES)]),
            width=RING_SIZE[0],
            height=RING_SIZE[1],
            seed=TRAINING_SEED_BASE + i,
        )
        folder = Path(work_dir) / f"train_ring_{i:03d}"
        if not (folder / "rig.json").is_file():
            generate(config, folder, progress=progress, overwrite=True)
        folders.append(folder)
    return folders


def cylinder_image(
    image_bgr: np.ndarray, K: np.ndarray, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """A camera's own cylinder image and mask, resized to ``size`` (W, H): RGB float32, float32 mask."""
    height, width = image_bgr.shape[:2]
    map_x, map_y, valid = cylinder_maps(K, width, height)
    cylinder = cv2.remap(image_bgr, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    return resized_view(cylinder, valid, size)


def resized_view(
    image_bgr: np.ndarray, valid: np.ndarray, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """A (h, w, 3) uint8 BGR image and its (h, w) valid mask at ``size`` (W, H): RGB float32 in 0..1
    and a float32 mask, 1 where the whole resized pixel is valid."""
    small = cv2.resize(image_bgr, size, interpolation=cv2.INTER_AREA)[:, :, ::-1].astype(np.float32) / 255.0
    mask = cv2.resize(valid.astype(np.float32), size, interpolation=cv2.INTER_AREA)
    return small, (mask > 0.99).astype(np.float32)


def _tensor(image: np.ndarray, mask: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1), torch.from_numpy(mask)[None]


def ring_pairs(folders: list[Path], size: tuple[int, int]) -> list[Pair]:
    """Every adjacent pair of every rig (the closing pair of rings too), in both orders."""
    pairs = []
    for folder in folders:
        rig = load_rig(folder / "rig.json")
        images, _ = load_images(rig)
        cylinders = [_tensor(*cylinder_image(im, c.intrinsics, size)) for im, c in zip(images, rig.ordered)]
        count = len(cylinders)
        links = [(i, i + 1) for i in range(count - 1)] + ([(count - 1, 0)] if rig.closed else [])
        for left, right in links:
            (image_l, mask_l), (image_r, mask_r) = cylinders[left], cylinders[right]
            pairs.append(Pair(image_l, image_r, mask_l, mask_r))
            pairs.append(Pair(image_r, image_l, mask_r, mask_l))
    return pairs


def photo_pair(photo_rgb: np.ndarray, size: tuple[int, int], rng: np.random.Generator) -> Pair:
    """Two overlapping windows of one (H, W, 3) uint8 RGB photo, as neighbouring cameras would see it."""
    net_w, net_h = size
    overlap = rng.uniform(*PHOTO_OVERLAP_RANGE)
    span = 2.0 - overlap + 0.02  # both windows together (and some slack), in window widths
    scale = min(photo_rgb.shape[1] / (span * net_w), photo_rgb.shape[0] / (1.15 * net_h))
    window_w, window_h = net_w * scale, net_h * scale
    x0 = rng.uniform(0, max(0.0, photo_rgb.shape[1] - span * window_w))
    y0 = rng.uniform(0, max(0.0, photo_rgb.shape[0] - 1.1 * window_h))
    reference = np.float32(
        [[x0, y0], [x0 + window_w, y0], [x0 + window_w, y0 + window_h], [x0, y0 + window_h]]
    )
    shift = np.float32([(1.0 - overlap) * window_w, rng.uniform(-0.05, 0.05) * window_h])
    jitter = rng.uniform(-PHOTO_CORNER_JITTER, PHOTO_CORNER_JITTER, (4, 2)) * [window_w, window_h]
    target = (reference + shift + jitter).astype(np.float32)
    target[:, 1] = np.clip(target[:, 1], 0, photo_rgb.shape[0] - 1)
    target[:, 0] = np.clip(target[:, 0], 0, photo_rgb.shape[1] - 1)
    out = np.float32([[0, 0], [net_w, 0], [net_w, net_h], [0, net_h]])
    fov = rng.uniform(*PHOTO_FOV_RANGE)
    K = intrinsics_from_fov(net_w, net_h, fov)
    map_x, map_y, valid = cylinder_maps(K, net_w, net_h)
    views = []
    for corners in (reference, target):
        plane = cv2.warpPerspective(photo_rgb, cv2.getPerspectiveTransform(corners, out), (net_w, net_h))
        # The window is a pinhole view; its cylinder image carries the curved border of a real camera.
        cylinder = cv2.remap(plane, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        gain, bias = rng.uniform(0.8, 1.2), rng.uniform(-0.05, 0.05)
        image = np.clip(cylinder.astype(np.float32) / 255.0 * gain + bias, 0, 1) * valid[..., None]
        views.append(_tensor(image.astype(np.float32), valid.astype(np.float32)))
    (image_r, mask_r), (image_t, mask_t) = views
    if rng.random() < 0.5:  # the target on the reference's left half the time
        image_r, mask_r, image_t, mask_t = (
            torch.flip(x, dims=[-1]) for x in (image_r, mask_r, image_t, mask_t)
        )
    return Pair(image_r, image_t, mask_r, mask_t)


def load_training_photos(folder: Path | None) -> list[np.ndarray]:
    """(H, W, 3) uint8 RGB photos: a folder's, or scikit-image's bundled ones (the synthetic world's)."""
    from chatstitch.rendering.synthetic_world import load_photos

    return [photo for _, photo in load_photos(folder)]


IMAGE_FIELDS = ("reference", "target", "reference_valid", "target_valid")


def batch_of(pairs: list[Pair]) -> tuple[tuple[torch.Tensor, ...], tuple[torch.Tensor, ...] | None]:
    """Stacked (B, ...) reference, target, reference_valid, target_valid; and features if all have them."""
    images = tuple(torch.stack([getattr(p, name) for p in pairs]) for name in IMAGE_FIELDS)
    if any(p.features is None for p in pairs):
        return images, None
    return images, tuple(torch.stack([p.features[i] for p in pairs]) for i in range(4))

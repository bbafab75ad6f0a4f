"""The baseline methods, each a short recipe that returns one warp per camera (left to right).

- ``identity``: no warp; images side by side, each overlapping its neighbour by an assumed fraction.
- ``calibrated``: the rotation-only cylinder around the ego, from ``cam2ego`` and K.
- ``homography``: each camera's own cylinder image, chained to the centre camera by SIFT + RANSAC.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from chatstitch.errors import InputError, StitchingError
from chatstitch.stitching.cylinder import cylinder_maps
from chatstitch.stitching.features import Features, detect, match_features, match_homography
from chatstitch.stitching.rig import Rig
from chatstitch.stitching.warps import CylinderHomographyWarp, GlobalCylinderWarp, PlacementWarp, Warp

ASSUMED_OVERLAP = 0.15


@dataclass(frozen=True)
class WarpSet:
    warps: list[Warp]
    period: float | None = None
    notes: tuple[str, ...] = ()


def centre_index(count: int) -> int:
    """The reference camera that every other camera is propagated to."""
    return count // 2


def identity(rig: Rig, images: list[np.ndarray], assumed_overlap: float = ASSUMED_OVERLAP) -> WarpSet:
    offsets = np.cumsum([0.0] + [im.shape[1] * (1.0 - assumed_overlap) for im in images[:-1]])
    return WarpSet(
        [PlacementWarp(float(x)) for x in offsets], notes=(f"assumed overlap {assumed_overlap:.0%}",)
    )


def calibrated(rig: Rig, images: list[np.ndarray]) -> WarpSet:
    if not rig.has_extrinsics:
        raise InputError(
            f"rig {rig.name}: method 'calibrated' needs cam2ego for every camera; use --method homography"
        )
    cameras = rig.ordered
    focal = float(np.mean([c.intrinsics[0, 0] for c in cameras]))
    period = 2 * math.pi * focal if rig.closed else None
    if rig.closed:
        # A full turn with ego forward in the middle: the wrap-around seam falls straight behind.
        azimuth_left = math.pi
    else:
        axis = cameras[centre_index(len(cameras))].extrinsics[:3, 2]
        azimuth_left = math.atan2(axis[1], axis[0])  # any value: the canvas origin absorbs it
    warps: list[Warp] = [GlobalCylinderWarp(c.intrinsics, c.extrinsics, focal, azimuth_left) for c in cameras]
    return WarpSet(warps, period, notes=("rotation-only: camera translation (parallax) is ignored",))


class Cylinders(list[tuple[np.ndarray, np.ndarray]]):
    """Per camera: its image on its own cylinder (full resolution) and the mask of valid pixels;
    each camera's features over its whole mask are detected once, for all the pairs it is in."""

    def __init__(self, items: list[tuple[np.ndarray, np.ndarray]]) -> None:
        super().__init__(items)
        self._features: dict[int, Features] = {}

    def features(self, camera: int) -> Features:
        if camera not in self._features:
            self._features[camera] = detect(*self[camera])
        return self._features[camera]


def cylinder_images(rig: Rig, images: list[np.ndarray]) -> Cylinders:
    """Per camera: its image on its own cylinder (full resolution) and the mask of valid pixels."""
    cylinders = []
    for camera, image in zip(rig.ordered, images):
        map_x, map_y, valid = cylinder_maps(camera.intrinsics, image.shape[1], image.shape[0])
        cylinders.append((cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR), valid))
    return Cylinders(cylinders)


def chain_to_centre(count: int, pair_motion: Callable[[int, int], np.ndarray]) -> list[np.ndarray]:
    """Per camera, the 3x3 H into the centre camera's frame: pair motions multiplied outwards.

    ``pair_motion(target, reference)`` takes the target's pixels into its neighbour's (the one
    nearer the centre); the centre camera gets the identity.
    """
    centre = centre_index(count)
    to_centre: list[np.ndarray] = [np.eye(3) for _ in range(count)]
    for i in range(centre + 1, count):
        to_centre[i] = to_centre[i - 1] @ pair_motion(i, i - 1)
    for i in range(centre - 1, -1, -1):
        to_centre[i] = to_centre[i + 1] @ pair_motion(i, i + 1)
    return to_centre


def homography(rig: Rig, images: list[np.ndarray]) -> WarpSet:
    cameras = rig.ordered
    cylinders = cylinder_images(rig, images)
    to_centre = chain_to_centre(
        len(cameras), lambda target, reference: feature_pair(cylinders, cameras, target, reference)[0]
    )
    warps: list[Warp] = [CylinderHomographyWarp(c.intrinsics, H) for c, H in zip(cameras, to_centre)]
    return WarpSet(
        warps, notes=("open chain to the centre camera; a closed ring's last seam is not enforced",)
    )


def feature_pair(cylinders: Cylinders, cameras, target: int, reference: int) -> tuple[np.ndarray, int]:
    """H (target cylinder pixels -> reference's) and its inlier count, from features + RANSAC.

    Match the whole images first; if that fails, only the halves that face each other.

    The second try uses the known left-to-right order: at low overlap, repeated texture elsewhere
    in the frame drowns the few true matches in the ratio test.
    """
    (image_t, mask_t), (image_r, mask_r) = cylinders[target], cylinders[reference]
    label = f"cameras {cameras[target].name} -> {cameras[reference].name}"
    try:
        return match_features(cylinders.features(target), cylinders.features(reference), label=label)
    except StitchingError:
        target_is_right = target > reference
        return match_homography(
            image_t,
            image_r,
            _side(mask_t, left=target_is_right),
            _side(mask_r, left=not target_is_right),
            label=f"{label} (facing halves)",
        )


def _side(mask: np.ndarray, left: bool) -> np.ndarray:
    """The mask limited to the half of the image nearest the neighbour."""
    limited = mask.copy()
    half = mask.shape[1] // 2
    if left:
        limited[:, half:] = False
    else:
        limited[:, :half] = False
    return limited


METHODS = {"identity": identity, "calibrated": calibrated, "homography": homography}

"""The pair motions SV-UDIS gives the stitcher, propagated to the centre camera.

Every camera is projected onto its own cylinder (masks kept), the network estimates each adjacent
pair at its input size, and the motion is scaled back to full-resolution cylinder pixels. On an
open chain the homographies multiply towards the centre camera (the paper's propagation). On a
closed ring a chain cannot meet itself, so each pair contributes its shift at the target's centre
(a rotation about the vertical axis is a shift on the cylinder): the shifts around the ring sum to
the panorama's period, the vertical ones are balanced to sum to zero, and the panorama wraps with
no jump at the seam where the two ends meet.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from chatstitch.errors import StitchingError
from chatstitch.stitching.baselines import WarpSet, centre_index
from chatstitch.stitching.cylinder import cylinder_to_source, source_to_cylinder
from chatstitch.stitching.rig import Rig
from chatstitch.stitching.svudis.checkpoint import load_network
from chatstitch.stitching.svudis.data import cylinder_image
from chatstitch.stitching.svudis.network import SVUDISNet
from chatstitch.stitching.warps import CylinderHomographyWarp, Warp, apply_homography

MIN_SUPPORT = 10  # distinct matches agreeing with the motion before it is trusted
REFINE_SCALE = 2


@dataclass(frozen=True)
class PlaneHomographyWarp:
    """Panorama coordinates = H applied to source pixels (the ablation without cylindrical projection)."""

    H: np.ndarray

    def forward(self, x: np.ndarray, y: np.ndarray):
        return apply_homography(self.H, x, y)

    def backward(self, u: np.ndarray, v: np.ndarray):
        return apply_homography(np.linalg.inv(self.H), u, v)


@dataclass(frozen=True)
class RingCylinderWarp:
    """The camera's own cylinder shifted by (offset_x, offset_y) on a panorama ``period`` pixels round."""

    K: np.ndarray
    offset_x: float
    offset_y: float
    period: float

    def forward(self, x: np.ndarray, y: np.ndarray):
        cu, cv = source_to_cylinder(x, y, self.K)
        return cu + self.offset_x, cv + self.offset_y

    def backward(self, u: np.ndarray, v: np.ndarray):
        # Columns are read around the camera's own centre, so a camera across the wrap stays whole.
        centre = self.K[0, 2] + self.offset_x
        du = np.mod(u - centre + self.period / 2, self.period) - self.period / 2
        return cylinder_to_source(du + self.K[0, 2], v - self.offset_y, self.K)


def _to_network(scale_x: float, scale_y: float) -> np.ndarray:
    """Full-resolution pixels -> network pixels (pixel centres kept: n = (f + 0.5) s - 0.5)."""
    return np.array([[scale_x, 0, 0.5 * scale_x - 0.5], [0, scale_y, 0.5 * scale_y - 0.5], [0, 0, 1.0]])


class PairEstimator:
    """Runs the network on (reference, target) camera pairs of one rig.

    The motion is estimated at the network's input size, then refined at ``REFINE_SCALE`` times it
    (the backbone and the correlation are fully convolutional; only the homography head has a
    fixed size), so the finer cells of a larger input make a finer motion.
    """

    def __init__(self, rig: Rig, images: list[np.ndarray], network: SVUDISNet, cylindrical: bool = True):
        self.rig, self.network = rig, network
        size = (network.config.width, network.config.height)
        fine = (size[0] * REFINE_SCALE, size[1] * REFINE_SCALE)
        self.views: list[dict[str, tuple[torch.Tensor, torch.Tensor]]] = []
        self.to_fine: list[np.ndarray] = []
        for camera, image in zip(rig.ordered, images):
            height, width = image.shape[:2]
            if cylindrical:
                picture, mask = cylinder_image(image, camera.intrinsics, fine)
            else:
                picture = (
                    cv2.resize(image, fine, interpolation=cv2.INTER_AREA)[:, :, ::-1].astype(np.float32) / 255
                )
                mask = np.ones(fine[::-1], np.float32)
            big = (
                torch.from_numpy(np.ascontiguousarray(picture)).permute(2, 0, 1)[None],
                torch.from_numpy(mask)[None, None],
            )
            small = (
                torch.nn.functional.interpolate(big[0], size=size[::-1], mode="area"),
                (torch.nn.functional.interpolate(big[1], size=size[::-1], mode="area") > 0.99).float(),
            )
            self.views.append({"network": small, "fine": big})
            self.to_fine.append(_to_network(fine[0] / width, fine[1] / height))
        self.between = _to_network(REFINE_SCALE, REFINE_SCALE)  # network pixels -> fine pixels

    def motion(self, target: int, reference: int) -> np.ndarray:
        """3x3 H: target's full-resolution (cylinder) pixels -> reference's; StitchingError if unsupported."""
        (ref, ref_valid), (tgt, tgt_valid) = self.views[reference]["network"], self.views[target]["network"]
        (ref_f, ref_valid_f), (tgt_f, tgt_valid_f) = self.views[reference]["fine"], self.views[target]["fine"]
        with torch.no_grad():
            motion = self.network(ref, tgt, ref_valid, tgt_valid)
            names = self.rig.ordered[target].name, self.rig.ordered[reference].name
            if float(motion.support[0]) < MIN_SUPPORT:
                raise StitchingError(
                    f"cameras {names[0]} -> {names[1]}: the network found {int(motion.support[0])} "
                    f"consistent matches (needs {MIN_SUPPORT}): too little overlap to place them; "
                    "try --method mesh (features + RANSAC)"
                )
            between = torch.from_numpy(self.between).float()
            coarse = between @ motion.homography[0] @ torch.linalg.inv(between)
            refined = self.network.refine(ref_f, tgt_f, ref_valid_f, tgt_valid_f, coarse[None])[0]
        H = np.linalg.inv(self.to_fine[reference]) @ refined.double().numpy() @ self.to_fine[target]
        return H / H[2, 2]


def network_warps(
    rig: Rig, images: list[np.ndarray], checkpoint: Path | None = None, cylindrical: bool = True
) -> WarpSet:
    """One warp per camera from the network's pair motions (open chain or closed ring, see above)."""
    estimator = PairEstimator(rig, images, load_network(checkpoint), cylindrical)
    cameras = rig.ordered
    count = len(cameras)
    if rig.closed and count > 2 and cylindrical:
        return _closed_ring(estimator, images)
    centre = centre_index(count)
    to_centre = [np.eye(3) for _ in cameras]
    for i in range(centre + 1, count):
        to_centre[i] = to_centre[i - 1] @ estimator.motion(target=i, reference=i - 1)
    for i in range(centre - 1, -1, -1):
        to_centre[i] = to_centre[i + 1] @ estimator.motion(target=i, reference=i + 1)
    warps: list[Warp] = (
        [CylinderHomographyWarp(c.intrinsics, H) for c, H in zip(cameras, to_centre)]
        if cylindrical
        else [PlaneHomographyWarp(H) for H in to_centre]
    )
    note = "network motion, homographies chained to the centre camera"
    if rig.closed and count > 2:
        note += "; without cylindrical projection a closed ring is stitched as an open chain"
    return WarpSet(warps, notes=(note,))


def _closed_ring(estimator: PairEstimator, images: list[np.ndarray]) -> WarpSet:
    cameras = estimator.rig.ordered
    count = len(cameras)
    shifts = []
    for i in range(count):
        H = estimator.motion(target=(i + 1) % count, reference=i)
        height, width = images[(i + 1) % count].shape[:2]
        centre = np.array([[(width - 1) / 2], [(height - 1) / 2]])
        moved = np.array(apply_homography(H, centre[0], centre[1])).ravel()
        shifts.append(moved - centre.ravel())
    shifts = np.array(shifts)  # (N, 2): where camera i + 1 sits relative to camera i
    period = float(shifts[:, 0].sum())
    widths = [im.shape[1] for im in images]
    if not (0.5 * sum(widths) < period < 2.0 * sum(widths)):
        raise StitchingError(
            f"the ring's pair shifts add up to {period:.0f} px for cameras {sum(widths)} px wide in all: "
            "the network's motions do not close a 360-degree ring; try --method mesh (features + RANSAC)"
        )
    shifts[:, 1] -= shifts[:, 1].mean()  # no net climb around a closed ring
    offsets = np.vstack([[0.0, 0.0], np.cumsum(shifts[:-1], axis=0)])
    centre = centre_index(count)
    # The centre camera in the middle of the panorama, like the calibrated ring's forward view.
    offsets[:, 0] += period / 2 - offsets[centre, 0] - (widths[centre] - 1) / 2
    offsets[:, 1] -= offsets[centre, 1]
    warps: list[Warp] = [
        RingCylinderWarp(c.intrinsics, float(x), float(y), period) for c, (x, y) in zip(cameras, offsets)
    ]
    return WarpSet(warps, period, notes=(f"network motion, closed ring of {period:.0f} px, loop closed",))

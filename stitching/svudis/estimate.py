"""The pair motions SV-UDIS gives the stitcher, propagated to the centre camera.

Every camera is projected onto its own cylinder (masks kept), the network estimates each adjacent
pair at its input size, and the motion is scaled back to full-resolution cylinder pixels. On an
open chain the homographies multiply towards the centre camera (the paper's propagation). On a
closed ring a chain cannot meet itself, so each pair contributes its shift at the target's centre
(a rotation about the vertical axis is a shift on the cylinder): the shifts around the ring sum to
the panorama's period, the vertical ones are balanced to sum to zero, and the panorama wraps with
no jump at the seam where the two ends meet.

With ``with_features`` (what ``svudis`` does on a rig without cam2ego) each pair also gets the
features + RANSAC motion, and the motion whose overlap agrees better (zero-mean normalised
cross-correlation of the two cylinder views at the refinement size, so exposure does not count)
is taken; the warp set's notes say which, and why. The network alone fails on repeated texture
and exposure changes that features handle, and the other way round at small overlaps.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import torch

from chatstitch.errors import StitchingError
from chatstitch.stitching.baselines import (
    WarpSet,
    centre_index,
    chain_to_centre,
    cylinder_images,
    feature_pair,
)
from chatstitch.stitching.rig import Rig
from chatstitch.stitching.svudis.checkpoint import load_network
from chatstitch.stitching.svudis.data import resized_view
from chatstitch.stitching.svudis.network import SVUDISNet
from chatstitch.stitching.warps import (
    CylinderHomographyWarp,
    PlaneHomographyWarp,
    RingCylinderWarp,
    Warp,
    apply_homography,
)

MIN_SUPPORT = 10  # distinct matches agreeing with the motion before it is trusted
REFINE_SCALE = 2
# A motion whose overlap is below this share of the reference view is not scored: the
# correlation of a sliver says nothing.
MIN_AGREEMENT_OVERLAP = 0.02
# Below this ZNCC the two views do not show the same scene where the motion overlaps them (placed
# pairs of the real sets score 0.58-0.98; two unrelated map sheets 0.15): the pair is refused.
MIN_AGREEMENT = 0.3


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
        self.grays: list[tuple[np.ndarray, np.ndarray]] = []  # fine gray view and mask, for agreement()
        # full-resolution (cylinder) images and masks, which the features' motion matches too
        self.sources = (
            cylinder_images(rig, images)
            if cylindrical
            else [(im, np.ones(im.shape[:2], bool)) for im in images]
        )
        for image, (source, valid) in zip(images, self.sources):
            height, width = image.shape[:2]
            picture, mask = resized_view(source, valid, fine)
            big = (
                torch.from_numpy(np.ascontiguousarray(picture)).permute(2, 0, 1)[None],
                torch.from_numpy(mask)[None, None],
            )
            small = (
                torch.nn.functional.interpolate(big[0], size=size[::-1], mode="area"),
                (torch.nn.functional.interpolate(big[1], size=size[::-1], mode="area") > 0.99).float(),
            )
            self.views.append({"network": small, "fine": big})
            self.grays.append((cv2.cvtColor(picture, cv2.COLOR_RGB2GRAY), mask))
            self.to_fine.append(_to_network(fine[0] / width, fine[1] / height))
        self.between = _to_network(REFINE_SCALE, REFINE_SCALE)  # network pixels -> fine pixels
        # each camera's masked features per view: a camera is in two pairs (three on a ring's ends)
        self._features: dict[tuple[int, str], tuple[torch.Tensor, torch.Tensor]] = {}

    def features(self, camera: int, view: str) -> tuple[torch.Tensor, torch.Tensor]:
        """(1/8, 1/16) masked features of a camera's "network" or "fine" view, computed once."""
        if (camera, view) not in self._features:
            with torch.no_grad():
                self._features[camera, view] = self.network.features(*self.views[camera][view])
        return self._features[camera, view]

    def motion(self, target: int, reference: int) -> np.ndarray:
        """3x3 H: target's full-resolution (cylinder) pixels -> reference's; StitchingError if unsupported."""
        (ref, ref_valid), (tgt, tgt_valid) = self.views[reference]["network"], self.views[target]["network"]
        (ref_f, ref_valid_f), (tgt_f, tgt_valid_f) = self.views[reference]["fine"], self.views[target]["fine"]
        with torch.no_grad():
            features = (*self.features(reference, "network"), *self.features(target, "network"))
            motion = self.network(ref, tgt, ref_valid, tgt_valid, features=features)
            names = self.rig.ordered[target].name, self.rig.ordered[reference].name
            if float(motion.support[0]) < MIN_SUPPORT:
                raise StitchingError(
                    f"cameras {names[0]} -> {names[1]}: the network found {int(motion.support[0])} "
                    f"consistent matches (needs {MIN_SUPPORT}): too little overlap to place them; "
                    "try --method mesh (features + RANSAC)"
                )
            between = torch.from_numpy(self.between).float()
            coarse = between @ motion.homography[0] @ torch.linalg.inv(between)
            fine = self.features(reference, "fine")[0], self.features(target, "fine")[0]
            refined = self.network.refine(
                ref_f, tgt_f, ref_valid_f, tgt_valid_f, coarse[None], features=fine
            )[0]
        H = np.linalg.inv(self.to_fine[reference]) @ refined.double().numpy() @ self.to_fine[target]
        return H / H[2, 2]

    def agreement(self, target: int, reference: int, H: np.ndarray) -> float:
        """ZNCC (-1..1) of both fine views where ``H`` (full-resolution pixels) overlaps them; -inf: none."""
        (tgt, tgt_mask), (ref, ref_mask) = self.grays[target], self.grays[reference]
        fine = self.to_fine[reference] @ H @ np.linalg.inv(self.to_fine[target])
        size = (ref.shape[1], ref.shape[0])
        warped = cv2.warpPerspective(tgt, fine, size, flags=cv2.INTER_LINEAR)
        inside = cv2.warpPerspective(tgt_mask, fine, size, flags=cv2.INTER_LINEAR) > 0.99
        overlap = inside & (ref_mask > 0.99)
        if overlap.mean() < MIN_AGREEMENT_OVERLAP:
            return float("-inf")
        a, b = ref[overlap].astype(np.float64), warped[overlap].astype(np.float64)
        a, b = a - a.mean(), b - b.mean()
        return float((a * b).sum() / max(np.sqrt((a * a).sum() * (b * b).sum()), 1e-12))


class PairMotions:
    """The motion of each (target, reference) pair: the network's, or the better of it and the features'."""

    def __init__(self, estimator: PairEstimator, with_features: bool):
        self.estimator = estimator
        self.cylinders = estimator.sources if with_features else None  # features match cylinder images
        self.choices: list[str] = []

    def __call__(self, target: int, reference: int) -> np.ndarray:
        cameras = self.estimator.rig.ordered
        candidates: dict[str, np.ndarray] = {}
        failures = []
        try:
            candidates["network"] = self.estimator.motion(target, reference)
        except StitchingError as error:
            failures.append(str(error))
        if self.cylinders is not None:
            try:
                candidates["features"] = feature_pair(self.cylinders, cameras, target, reference)[0]
            except StitchingError as error:
                failures.append(str(error))
        if not candidates:
            raise StitchingError(" and ".join(failures))
        scores = {name: self.estimator.agreement(target, reference, H) for name, H in candidates.items()}
        best = max(scores, key=lambda name: scores[name])
        pair = f"{cameras[target].name} -> {cameras[reference].name}"
        scored = ", ".join(f"{name} {score:.2f}" for name, score in scores.items())
        if scores[best] < MIN_AGREEMENT:
            advice = "; try --method mesh (features + RANSAC)" if self.cylinders is None else ""
            raise StitchingError(
                f"cameras {pair}: no motion lines their overlap up (ZNCC {scored}, needs {MIN_AGREEMENT}): "
                f"do they show the same scene?{advice}"
            )
        self.choices.append(f"{pair}: {best} (ZNCC {scored})")
        return candidates[best]


def network_warps(
    rig: Rig,
    images: list[np.ndarray],
    checkpoint: Path | None = None,
    cylindrical: bool = True,
    with_features: bool = False,
) -> WarpSet:
    """One warp per camera from the pair motions (open chain or closed ring, see above).

    ``with_features`` (cylindrical only) lets each pair take the features' motion where it agrees better.
    """
    estimator = PairEstimator(rig, images, load_network(checkpoint), cylindrical)
    motion = PairMotions(estimator, with_features and cylindrical)
    source = "network motion" if motion.cylinders is None else "per pair the network's or features' motion"
    cameras = rig.ordered
    count = len(cameras)
    if rig.closed and count > 2 and cylindrical:
        ring = _closed_ring(motion, rig, images, source)
        return WarpSet(ring.warps, ring.period, notes=(*ring.notes, *motion.choices))
    to_centre = chain_to_centre(count, motion)
    warps: list[Warp] = (
        [CylinderHomographyWarp(c.intrinsics, H) for c, H in zip(cameras, to_centre)]
        if cylindrical
        else [PlaneHomographyWarp(H) for H in to_centre]
    )
    note = f"{source}, homographies chained to the centre camera"
    if rig.closed and count > 2:
        note += "; without cylindrical projection a closed ring is stitched as an open chain"
    return WarpSet(warps, notes=(note, *motion.choices))


def _closed_ring(
    motion: Callable[[int, int], np.ndarray],
    rig: Rig,
    images: list[np.ndarray],
    source: str = "network motion",
) -> WarpSet:
    cameras = rig.ordered
    count = len(cameras)
    shifts = []
    for i in range(count):
        H = motion(target=(i + 1) % count, reference=i)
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
            "the pair motions do not close a 360-degree ring; try --method mesh (features + RANSAC)"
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
    return WarpSet(warps, period, notes=(f"{source}, closed ring of {period:.0f} px, loop closed",))

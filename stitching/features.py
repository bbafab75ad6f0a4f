"""Feature matching between two adjacent images: SIFT, ratio test, RANSAC homography.

Used by the ``homography`` baseline and as an optional initial motion for SV-UDIS. Masks keep
features off the black borders of cylinder images.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from chatstitch.errors import StitchingError

MAX_FEATURES = 4000
RATIO_TEST = 0.75
RANSAC_REPROJECTION_PX = 3.0
MIN_INLIERS = 12
MASK_ERODE_PX = 5


Features = tuple[Sequence[cv2.KeyPoint], np.ndarray | None]  # keypoints and their descriptors


def detect(image: np.ndarray, mask: np.ndarray | None = None) -> Features:
    """SIFT keypoints and descriptors of an (H, W, 3) uint8 image, where the (H, W) bool mask allows."""
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    if mask is not None:
        mask = cv2.erode(mask.astype(np.uint8) * 255, np.ones((MASK_ERODE_PX, MASK_ERODE_PX), np.uint8))
    return cv2.SIFT_create(nfeatures=MAX_FEATURES).detectAndCompute(gray, mask)


def match_homography(
    target: np.ndarray,
    reference: np.ndarray,
    target_mask: np.ndarray | None = None,
    reference_mask: np.ndarray | None = None,
    label: str = "pair",
) -> tuple[np.ndarray, int]:
    """3x3 homography taking target pixels onto reference pixels, and its inlier count.

    target, reference: (H, W, 3) uint8; masks: (H, W) bool, where features may be taken.
    Raises StitchingError when the two images do not match well enough.
    """
    return match_features(detect(target, target_mask), detect(reference, reference_mask), label)


def match_features(target: Features, reference: Features, label: str = "pair") -> tuple[np.ndarray, int]:
    """``match_homography`` from features already detected (a camera in two pairs is detected once)."""
    (kp_t, desc_t), (kp_r, desc_r) = target, reference
    if desc_t is None or desc_r is None or len(kp_t) < MIN_INLIERS or len(kp_r) < MIN_INLIERS:
        raise StitchingError(f"{label}: too few features to match (textureless or tiny images?)")
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(desc_t, desc_r, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < RATIO_TEST * m[1].distance]
    if len(good) < MIN_INLIERS:
        raise StitchingError(
            f"{label}: only {len(good)} feature matches (need {MIN_INLIERS}); too little overlap?"
        )
    src = np.float32([kp_t[m.queryIdx].pt for m in good])
    dst = np.float32([kp_r[m.trainIdx].pt for m in good])
    H, inliers = cv2.findHomography(src, dst, cv2.RANSAC, RANSAC_REPROJECTION_PX)
    count = int(inliers.sum()) if inliers is not None else 0
    if H is None or count < MIN_INLIERS:
        raise StitchingError(
            f"{label}: RANSAC kept {count} inliers (need {MIN_INLIERS}); the images do not overlap"
        )
    return H, count

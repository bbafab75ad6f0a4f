"""SV-UDIS in the stitcher, with the shipped checkpoint: open chains, closed rings and refusals."""

from __future__ import annotations

import numpy as np
import pytest

from chatstitch.errors import StitchingError
from chatstitch.stitching.rig import load_images, load_rig, rig_from_folder
from chatstitch.stitching.stitcher import stitch
from chatstitch.stitching.svudis.checkpoint import load_network
from chatstitch.stitching.svudis.estimate import MIN_AGREEMENT, PairEstimator, PairMotions, _closed_ring


@pytest.fixture(scope="module")
def ring(tmp_path_factory):
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    config = SynthConfig(n_cameras=5, fov_deg=90, closed=True, width=480, height=270, seed=33)
    return load_rig(generate(config, tmp_path_factory.mktemp("svudis") / "ring").rig)


def test_network_places_real_photos_better_than_side_by_side(weir_small):
    rig = rig_from_folder(weir_small, 60.0)
    images, _ = load_images(rig)
    identity = stitch(rig, images, "identity").report
    network = stitch(rig, images, "svudis-network-no-adaptation").report
    assert "network motion" in network["notes"][0]
    assert network["mean_psnr"] > identity["mean_psnr"] + 1.0


def test_a_closed_ring_is_closed_from_the_pair_shifts(ring):
    """Loop closure on its own: known pair shifts (with a vertical drift) in, a wrapping ring out."""
    images, _ = load_images(ring)
    width = images[0].shape[1]
    step, drift = 0.8 * width, 3.0

    def known_shift(target: int, reference: int) -> np.ndarray:
        return np.array([[1.0, 0, step], [0, 1, drift], [0, 0, 1]])

    warp_set = _closed_ring(known_shift, ring, images)
    assert warp_set.period == pytest.approx(5 * step)
    offsets = [(w.offset_x, w.offset_y) for w in warp_set.warps]
    assert np.allclose(np.diff([x for x, _ in offsets]), step)
    assert np.allclose([y for _, y in offsets], 0.0)  # the climb around the ring is balanced out
    # The first camera's left edge shows on the far side of the wrap, next to the last camera.
    u, _ = warp_set.warps[0].backward(np.array([warp_set.period - 1.0]), np.array([135.0]))
    assert np.isfinite(u[0])
    panorama = stitch(ring, images, "calibrated")
    assert len(panorama.report["seams"]) == len(ring.cameras)  # the wrap-around seam is scored too


def test_default_svudis_uses_calibration_when_the_rig_has_it(ring):
    images, _ = load_images(ring)
    report = stitch(ring, images, "svudis").report
    assert "rotation-only" in report["notes"][0] and "adaptation" in report


def test_a_pair_without_overlap_is_refused_with_advice(weir_small):
    import cv2
    import skimage.data

    rig = rig_from_folder(weir_small, 60.0)
    images, _ = load_images(rig)
    unrelated = cv2.resize(skimage.data.coffee()[:, :, ::-1], images[1].shape[1::-1])
    for other in (unrelated, np.zeros_like(images[1])):
        with pytest.raises(StitchingError, match="--method mesh"):
            PairEstimator(rig, [images[0], other, images[2]], load_network()).motion(target=1, reference=0)


def test_each_pair_takes_the_motion_that_agrees_better(weir_small):
    rig = rig_from_folder(weir_small, 60.0)
    images, _ = load_images(rig)
    estimator = PairEstimator(rig, images, load_network())
    motions = PairMotions(estimator, with_features=True)
    H = motions(target=1, reference=0)
    (choice,) = motions.choices
    scores = dict(part.rsplit(" ", 1) for part in choice.split("(ZNCC ")[1].rstrip(")").split(", "))
    assert set(scores) == {"network", "features"}
    best = max(scores, key=lambda name: float(scores[name]))
    assert f": {best} (" in choice
    assert estimator.agreement(1, 0, H) == pytest.approx(float(scores[best]), abs=0.005)
    # Agreement is a real test of alignment: 20 px off is clearly worse than the chosen motion.
    shifted = np.array([[1.0, 0, 20.0], [0, 1, 0], [0, 0, 1]]) @ H
    assert estimator.agreement(1, 0, shifted) < estimator.agreement(1, 0, H) - 0.1
    report = stitch(rig, images, "svudis").report
    assert sum("ZNCC" in note for note in report["notes"]) == len(rig.cameras) - 1


def test_a_pair_neither_motion_can_place_is_refused_with_both_reasons(weir_small):
    rig = rig_from_folder(weir_small, 60.0)
    images, _ = load_images(rig)
    blank = [images[0], np.zeros_like(images[1]), images[2]]
    motions = PairMotions(PairEstimator(rig, blank, load_network()), with_features=True)
    with pytest.raises(StitchingError, match="network found .* and "):
        motions(target=1, reference=0)


def test_a_motion_that_does_not_line_the_views_up_is_refused(weir_small, monkeypatch):
    rig = rig_from_folder(weir_small, 60.0)
    images, _ = load_images(rig)
    estimator = PairEstimator(rig, images, load_network())
    away = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1]])  # the identity: weir's cameras are not one view
    monkeypatch.setattr(estimator, "motion", lambda target, reference: away)
    assert estimator.agreement(1, 0, away) < MIN_AGREEMENT
    with pytest.raises(StitchingError, match=r"no motion lines their overlap up .*--method mesh"):
        PairMotions(estimator, with_features=False)(target=1, reference=0)

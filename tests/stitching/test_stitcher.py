"""The stitch recipe's choices: where SV-UDIS's start comes from (``better_start``)."""

from __future__ import annotations

import pytest

from chatstitch.stitching import load_images, load_rig, stitcher
from chatstitch.stitching.metrics import SeamScore, SetScore


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """An open 3-camera chain with wide overlaps and parallax: features match, calibration is off."""
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    out = tmp_path_factory.mktemp("chain") / "rig3"
    generate(SynthConfig(n_cameras=3, fov_deg=68, overlap=0.4, width=384, height=216, seed=7), out)
    rig = load_rig(out / "rig.json")
    assert not rig.closed
    return rig, load_images(rig)[0]


def _score(psnr: float, overlap: float) -> SetScore:
    return SetScore([SeamScore((0, 1), 1000, overlap, psnr, psnr, 0.5)])


@pytest.mark.parametrize(
    ("features", "expected"),
    [
        ((18.0, 0.30), "features"),  # agrees better at a larger overlap
        ((18.0, 0.19), "features"),  # a slightly smaller overlap is allowed (0.19 >= 0.9 * 0.2)
        ((18.0, 0.17), "calibration"),  # would win by shrinking its seams
        ((15.0, 0.30), "calibration"),  # agrees worse
    ],
)
def test_the_features_start_must_agree_better_without_shrinking_the_overlap(
    monkeypatch, chain, features, expected
):
    rig, images = chain
    calibrated = stitcher.baselines.calibrated(rig, images)

    def fake_score(warp_set, images):
        return _score(16.0, 0.20) if warp_set.warps[0] is calibrated.warps[0] else _score(*features)

    monkeypatch.setattr(stitcher.baselines, "calibrated", lambda rig, images: calibrated)
    monkeypatch.setattr(stitcher, "_initial_score", fake_score)
    chosen = stitcher.better_start(rig, images)
    assert chosen.notes[-1].startswith(f"start: {expected} ")
    assert (chosen.warps[0] is calibrated.warps[0]) == (expected == "calibration")


def test_better_start_keeps_the_start_whose_seams_agree_better(chain):
    rig, images = chain
    chosen = stitcher.better_start(rig, images)
    note = chosen.notes[-1]
    calibration = stitcher._initial_score(stitcher.baselines.calibrated(rig, images), images)  # noqa: SLF001
    features = stitcher._initial_score(stitcher.baselines.homography(rig, images), images)  # noqa: SLF001
    winner = "features" if features.psnr > calibration.psnr else "calibration"
    assert note.startswith(f"start: {winner} ") and f"calibration {calibration.psnr:.2f} dB" in note
    panorama = stitcher.stitch(rig, images, "svudis-best-start")
    assert panorama.report["notes"][-1] == note and panorama.report["mean_psnr"] is not None


def test_a_closed_ring_and_failed_features_keep_the_calibration(monkeypatch, chain, tmp_path):
    from chatstitch.errors import StitchingError
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    generate(
        SynthConfig(n_cameras=6, fov_deg=80, overlap=0.25, width=192, height=108, seed=2), tmp_path / "ring"
    )
    ring = load_rig(tmp_path / "ring" / "rig.json")
    assert ring.closed
    ring_images, _ = load_images(ring)
    kept = stitcher.better_start(ring, ring_images)
    assert kept.period is not None and kept.notes[-1].startswith("start: calibration (a closed ring")

    rig, images = chain

    def no_features(rig, images):
        raise StitchingError("only 3 feature matches")

    monkeypatch.setattr(stitcher.baselines, "homography", no_features)
    chosen = stitcher.better_start(rig, images)
    assert chosen.notes[-1] == "start: calibration (features failed: only 3 feature matches)"

"""Test-time mesh adaptation on a synthetic rig with parallax: better seams, same overlap, same contract."""

from __future__ import annotations

import numpy as np
import pytest

from chatstitch.stitching import load_images, load_rig, stitch
from chatstitch.stitching.mesh_adapt import AdaptConfig


@pytest.fixture(scope="module")
def parallax_rig(tmp_path_factory):
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    out = tmp_path_factory.mktemp("adapt") / "rig"
    config = SynthConfig(
        n_cameras=4, fov_deg=80, overlap=0.25, width=480, height=270, seed=21, baseline_scale=1.5
    )
    return load_rig(generate(config, out).rig)


def test_adaptation_improves_the_seams_without_shrinking_them(parallax_rig):
    images, _ = load_images(parallax_rig)
    calibrated = stitch(parallax_rig, images, "calibrated").report
    adapted = stitch(parallax_rig, images, "mesh").report
    assert adapted["mean_psnr"] > calibrated["mean_psnr"] + 0.3  # the benchmark measures how much
    assert adapted["mean_ssim"] > calibrated["mean_ssim"]
    for before, after in zip(calibrated["seams"], adapted["seams"]):
        assert after["overlap_frac"] >= 0.9 * before["overlap_frac"], (before, after)
    info = adapted["adaptation"]
    assert info["steps"] > 0
    centre = len(images) // 2
    moved = [j for j in range(len(images)) if j != centre]
    assert all(info["alignment_after"][j] <= info["alignment_before"][j] for j in moved)
    assert any(info["alignment_after"][j] < 0.95 * info["alignment_before"][j] for j in moved)


def test_adaptation_is_deterministic_and_keeps_the_anchor(parallax_rig):
    images, _ = load_images(parallax_rig)
    config = AdaptConfig(steps=20, blur_px=(1.5,))
    first = stitch(parallax_rig, images, "mesh", adapt_config=config)
    second = stitch(parallax_rig, images, "mesh", adapt_config=config)
    for (ax, ay), (bx, by) in zip(first.maps, second.maps):
        assert np.array_equal(ax, bx, equal_nan=True) and np.array_equal(ay, by, equal_nan=True)
    base = stitch(parallax_rig, images, "calibrated")
    centre = len(images) // 2
    assert np.array_equal(first.maps[centre][0], base.maps[centre][0], equal_nan=True)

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


def test_grid_adam_takes_torch_adams_steps():
    import torch

    from chatstitch.stitching.mesh_adapt import GridAdam

    target = torch.linspace(-2, 3, 2 * 5 * 5).reshape(1, 2, 5, 5)
    ours = torch.zeros(1, 2, 5, 5, requires_grad=True)
    theirs = torch.zeros(1, 2, 5, 5, requires_grad=True)
    optimizer, reference = GridAdam(ours, lr=0.3), torch.optim.Adam([theirs], lr=0.3)
    for _ in range(50):
        ((ours - target) ** 2 + ours.abs()).sum().backward()
        optimizer.step()
        assert ours.grad is None
        reference.zero_grad()
        ((theirs - target) ** 2 + theirs.abs()).sum().backward()
        reference.step()
    assert torch.equal(ours, theirs)


def _apply_everywhere(full, cam, grid, scale, work_w):
    """The plain definition: d upsampled over the whole canvas, every pixel resampled."""
    import cv2

    from chatstitch.stitching.mesh_adapt import _displacement

    map_x, map_y = full
    height, width = map_x.shape
    field = np.zeros((max(8, round(height * scale)), work_w, 2), np.float32)
    field[cam.r0 : cam.r1, cam.c0 : cam.c1] = _displacement(grid, cam.size)[0].numpy()
    field = cv2.resize(np.roll(field, -cam.shift, axis=1), (width, height)) / scale
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    at_x, at_y = np.mod(xs + field[..., 0], width), ys + field[..., 1]
    out = [cv2.remap(m, at_x, at_y, cv2.INTER_LINEAR, borderValue=np.nan) for m in (map_x, map_y)]
    invalid = ~(np.isfinite(out[0]) & np.isfinite(out[1]))
    out[0][invalid] = out[1][invalid] = np.nan
    return out


@pytest.mark.parametrize("wrapped", [False, True])
def test_applying_a_mesh_resamples_only_the_cameras_footprint(wrapped):
    import torch

    from chatstitch.stitching.mesh_adapt import _apply, _Camera, _roll_for, _sample_full

    height, width, scale = 240, 960, 0.25
    work_w = round(width * scale)
    columns = np.arange(width)
    inside = (columns < 180) | (columns >= 840) if wrapped else (columns >= 300) & (columns < 620)
    rows = np.arange(height)[:, None]
    map_x = np.where(inside, columns * 0.7 + 5.0 + 0.0 * rows, np.nan).astype(np.float32)
    map_y = np.where(inside, rows * 1.1 + 0.0 * columns, np.nan).astype(np.float32)
    map_x[:20], map_y[:20] = np.nan, np.nan  # a hole along the top
    low = [_sample_full(m, scale, round(height * scale), work_w) for m in (map_x, map_y)]
    valid_columns = np.nonzero(np.isfinite(low[0]).any(axis=0))[0]
    image_size = (270, 680)  # the image the maps point into (x up to 677, y up to 263)
    cam = _Camera(*low, _roll_for(valid_columns, work_w, wraps=wrapped), image_size)
    grid = torch.linspace(-1.5, 2.0, 2 * 7 * 7).reshape(1, 2, 7, 7)
    expected = _apply_everywhere((map_x, map_y), cam, grid, scale, work_w)
    got = _apply((map_x.copy(), map_y.copy()), cam, grid, scale, (round(height * scale), work_w))
    for want, have, before in zip(expected, got, (map_x, map_y)):
        both = np.isfinite(want) & np.isfinite(have)
        assert both.sum() > 0.8 * np.isfinite(before).sum()
        # the field is sampled with remap's 1/32-pixel weights instead of resize's: within 0.05 px
        assert np.abs(want[both] - have[both]).max() < 0.05
        assert not (np.isfinite(want) & ~np.isfinite(have)).any()  # valid wherever the plain one is
        # beyond the footprint's reach (a working pixel of upsampling, plus the displacement) the
        # map is the one given
        near = np.logical_or.reduce([np.roll(inside, k) for k in range(-12, 13)])
        assert np.array_equal(have[:, ~near], before[:, ~near], equal_nan=True)
        assert not np.array_equal(have[:, inside], before[:, inside], equal_nan=True)


@pytest.mark.parametrize("size", [(150, 233), (9, 5), (2, 2)])
def test_the_separable_displacement_is_bilinear_upsampling(size):
    import torch
    import torch.nn.functional as F

    from chatstitch.stitching.mesh_adapt import _displacement

    grid = torch.linspace(-3, 4, 2 * 13 * 13).reshape(1, 2, 13, 13).sin()
    plain = F.interpolate(grid, size=size, mode="bilinear", align_corners=True).permute(0, 2, 3, 1)
    assert torch.allclose(_displacement(grid, size), plain, atol=1e-5)
    window = (slice(1, size[0]), slice(0, max(1, size[1] // 3)))
    assert torch.allclose(_displacement(grid, size, window), plain[:, window[0], window[1]], atol=1e-5)


def test_exposure_matching_sees_through_a_brightness_gain():
    import torch

    from chatstitch.stitching.mesh_adapt import _difference

    image = torch.linspace(0.1, 0.6, 400).reshape(1, 1, 20, 20)
    overlap = torch.zeros_like(image)
    overlap[..., 5:15, :] = 1.0
    darker = image * 0.7  # the same view, exposed darker
    matched, area = _difference(darker, image, overlap, match_exposure=True)
    plain, _ = _difference(darker, image, overlap, match_exposure=False)
    assert float(area) == 200.0
    assert float(matched) < 1e-4 * float(plain)
    shifted = torch.roll(image, 3, dims=-1) * 0.7  # misaligned too: still measured
    assert float(_difference(shifted, image, overlap, match_exposure=True)[0]) > 0.05 * float(plain)

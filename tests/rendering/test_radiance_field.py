"""Radiance field: hash encoding, rays, volume rendering, training on an analytic object, save/load.

The training views are ray-cast exactly in numpy (a striped box and two shaded spheres, with alpha),
so nothing here needs the mesh renderer or a GPU. One small field is trained once per module
(a few hundred steps on 64 px views); every quality check uses held-out views from another seed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from chatstitch.errors import InputError
from chatstitch.rendering.hash_encoding import HASH_PRIMES, HashEncoding, level_resolutions
from chatstitch.rendering.radiance_field import (
    ANALYTIC_AABB,
    FORMAT_VERSION,
    FieldConfig,
    PosedImage,
    RadianceField,
    analytic_render_fn,
    box_aabb,
    camera_rays,
    distortion_loss,
    evaluate_field,
    framing_distance,
    intrinsics_for_fov,
    ray_aabb,
    ray_cast_analytic,
    scale_intrinsics,
    sh_basis,
    train_field,
    views_around,
)
from chatstitch.tools.view import AssetFrame, View, view_camera_pose_cv

# One thread: the suite shares 2 cores with other jobs, and OpenMP's barriers stall badly when the
# cores are oversubscribed (measured: a 262k-element op 50x slower with 2 threads than with 1).
TINY = dict(
    steps=400,
    batch_rays=256,
    lr=3e-2,
    n_levels=8,
    log2_table_size=14,
    finest_resolution=128,
    samples_per_ray=96,
    occupancy_resolution=32,
    num_threads=1,
)
TRAIN_SIZE = (64, 64)
EVAL_SIZE = (96, 96)


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Renders use torch's global thread count: one thread here too, restored after the module."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def train_views() -> list[PosedImage]:
    return views_around(analytic_render_fn(TRAIN_SIZE), 32, seed=0, aabb=ANALYTIC_AABB)


@pytest.fixture(scope="module")
def test_views() -> list[PosedImage]:
    return views_around(analytic_render_fn(EVAL_SIZE), 4, seed=1000, aabb=ANALYTIC_AABB)


@pytest.fixture(scope="module")
def field(train_views) -> RadianceField:
    return train_field(train_views, ANALYTIC_AABB, TINY, progress=False)


# -------------------- hash encoding


def _reference_rows(enc: HashEncoding, point: torch.Tensor) -> list[list[tuple[int, float]]]:
    """Per level, the 8 (row, weight) pairs of one point, straight from the instant-NGP formulas."""
    out = []
    for level, res in enumerate(enc.resolutions):
        scaled = (point * torch.tensor(float(res))).tolist()  # float32, as the encoding computes it
        cell = [min(int(v), res - 1) for v in scaled]
        frac = [v - c for v, c in zip(scaled, cell)]
        rows = []
        for k in range(8):
            bits = [(k >> (2 - i)) & 1 for i in range(3)]
            x, y, z = (cell[i] + bits[i] for i in range(3))
            if (res + 1) ** 3 <= enc.table_size:
                row = x + y * (res + 1) + z * (res + 1) ** 2
            else:
                row = (x * HASH_PRIMES[0] ^ y * HASH_PRIMES[1] ^ z * HASH_PRIMES[2]) % enc.table_size
            weight = math.prod(frac[i] if bits[i] else 1.0 - frac[i] for i in range(3))
            rows.append((level * enc.table_size + row, weight))
        out.append(rows)
    return out


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_levels=6, log2_table_size=10, base_resolution=4, finest_resolution=64),
        dict(n_levels=4, log2_table_size=19, base_resolution=16, finest_resolution=4096),  # int64 path
    ],
)
def test_hash_encoding_indices_and_weights_follow_instant_ngp(kwargs):
    enc = HashEncoding(**kwargs)
    assert 0 < enc.n_dense < enc.n_levels  # both a dense and a hashed level are exercised
    points = torch.rand(30, 3, generator=torch.Generator().manual_seed(0))
    points[0] = 1.0  # the far corner belongs to the last cell
    points[1] = 0.0
    index, weight = enc.corner_indices(points)
    assert index.shape == weight.shape == (enc.n_levels, 30, 8)
    for n in range(30):
        for level, rows in enumerate(_reference_rows(enc, points[n])):
            assert index[level, n].tolist() == [r for r, _ in rows]
            np.testing.assert_allclose(weight[level, n].numpy(), [w for _, w in rows], atol=1e-5)
    torch.testing.assert_close(weight.sum(-1), torch.ones(enc.n_levels, 30))


def test_hash_encoding_interpolates_and_backpropagates_like_autograd():
    enc = HashEncoding(n_levels=5, log2_table_size=10, base_resolution=4, finest_resolution=48).double()
    with torch.no_grad():
        enc.table.normal_()
    points = torch.rand(64, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    out = enc(points)
    assert out.shape == (64, enc.output_dim) == (64, 10)
    index, weight = enc.corner_indices(points)
    ref = (enc.table.view(-1, 2)[index.long()] * weight[..., None]).sum(2).permute(1, 0, 2).reshape(64, -1)
    torch.testing.assert_close(out, ref)
    grad = torch.randn_like(out)
    (mine,) = torch.autograd.grad((out * grad).sum(), enc.table)
    (theirs,) = torch.autograd.grad((ref * grad).sum(), enc.table)
    torch.testing.assert_close(mine, theirs)


def test_hash_encoding_is_continuous_across_cell_faces():
    enc = HashEncoding(n_levels=4, log2_table_size=12, base_resolution=8, finest_resolution=32)
    with torch.no_grad():
        enc.table.normal_()
    face = 3.0 / 8.0  # a cell face of the coarsest level
    eps = 1e-6
    a = enc(torch.tensor([[face - eps, 0.41, 0.77]]))
    b = enc(torch.tensor([[face + eps, 0.41, 0.77]]))
    assert (a - b).abs().max() < 1e-3


def test_level_resolutions_grow_geometrically_to_the_finest():
    res = level_resolutions(12, 16, 256)
    assert res[0] == 16 and res[-1] == 256
    assert all(b > a for a, b in zip(res, res[1:]))


def test_hash_encoding_rejects_bad_shapes_and_settings():
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        HashEncoding(n_levels=2, log2_table_size=8)(torch.zeros(4, 2))
    with pytest.raises(InputError, match="base"):
        HashEncoding(base_resolution=64, finest_resolution=32)


# -------------------- rays, SH, compositing helpers


def test_ray_aabb_entry_exit_and_misses():
    box = torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    origins = torch.tensor([[-5.0, 0.0, 0.0], [-5.0, 3.0, 0.0], [0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    dirs = torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    t_near, t_far, hit = ray_aabb(origins, dirs, box)
    assert hit.tolist() == [True, False, True, False]  # through, beside, from inside, pointing away
    assert t_near[0] == pytest.approx(4.0) and t_far[0] == pytest.approx(6.0)
    assert t_near[2] == 0.0 and t_far[2] == pytest.approx(1.0)


def test_camera_rays_put_the_principal_point_on_the_optical_axis():
    K = np.array([[50.0, 0.0, 10.0], [0.0, 50.0, 7.0], [0.0, 0.0, 1.0]])
    pose = view_camera_pose_cv(View(azimuth_deg=30.0, elevation_deg=20.0, distance_m=4.0))
    origins, dirs, z_per_t = camera_rays(K, pose, (21, 15))
    centre = 7 * 21 + 10  # row 7, column 10: the pixel at (cx, cy)
    np.testing.assert_allclose(dirs[centre], pose[:3, 2], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    np.testing.assert_allclose(origins[0], pose[:3, 3])
    assert z_per_t[centre] == pytest.approx(1.0) and (z_per_t <= 1.0).all()


def test_sh_basis_sizes_and_constant_band():
    dirs = torch.nn.functional.normalize(torch.randn(10, 3), dim=-1)
    for degree in range(4):
        assert sh_basis(dirs, degree).shape == (10, (degree + 1) ** 2)
    torch.testing.assert_close(sh_basis(dirs, 0), torch.full((10, 1), 0.28209479177387814))


def test_distortion_loss_prefers_concentrated_weights():
    t = torch.linspace(0.0, 1.0, 32).expand(2, 32)
    spread = torch.full((32,), 1.0 / 32)
    peaked = torch.zeros(32)
    peaked[10] = 1.0
    loss = distortion_loss(torch.stack([spread, peaked]), t, 1.0 / 32)
    assert loss[1] < loss[0] / 10
    # The O(S) form equals the double sum.
    w = torch.rand(32)
    direct = (w[:, None] * w[None, :] * (t[0][:, None] - t[0][None, :]).abs()).sum() + (w * w).sum() / 96
    torch.testing.assert_close(distortion_loss(w[None], t[:1], 1.0 / 32)[0], direct)


def test_scaled_intrinsics_see_the_same_rays():
    K = intrinsics_for_fov((64, 48), 50.0)
    assert K[0, 2] == 31.5 and K[1, 2] == 23.5  # the image centre, in OpenCV pixel-centre coordinates
    K2 = scale_intrinsics(K, (64, 48), (256, 192))
    # Pixel (0, 0) of the small image covers big pixels 0..3 in each axis: its centre is theirs, 1.5;
    # the last small pixel's centre is that of big pixels 252..255 (x) and 188..191 (y).
    for small, big in (((0.0, 0.0), (1.5, 1.5)), ((63.0, 47.0), (253.5, 189.5))):
        np.testing.assert_allclose(
            np.linalg.solve(K2, [*big, 1.0]), np.linalg.solve(K, [*small, 1.0]), atol=1e-12
        )


def test_box_aabb_follows_the_asset_frame():
    box = box_aabb((4.0, 2.0, 1.5), AssetFrame(forward_axis="-z", up_axis="+y"), margin=0.0)
    np.testing.assert_allclose(box, [[-1.0, -0.75, -2.0], [1.0, 0.75, 2.0]])
    with pytest.raises(InputError, match="dims"):
        box_aabb((4.0, -2.0, 1.5))


# -------------------- inputs at the edge


def test_posed_image_validates_its_arrays():
    K = intrinsics_for_fov((8, 8))
    pose = np.eye(4)
    PosedImage(np.zeros((8, 8, 4), np.uint8), K, pose)
    with pytest.raises(InputError, match="uint8"):
        PosedImage(np.zeros((8, 8, 4), np.float32), K, pose)
    with pytest.raises(InputError, match=r"\(H, W, 4\)"):
        PosedImage(np.zeros((8, 8, 3), np.uint8), K, pose)
    with pytest.raises(InputError, match="focal"):
        PosedImage(np.zeros((8, 8, 4), np.uint8), np.diag([0.0, 1.0, 1.0]), pose)
    with pytest.raises(InputError, match="orthonormal"):
        PosedImage(np.zeros((8, 8, 4), np.uint8), K, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(InputError, match="shape"):
        PosedImage(np.zeros((8, 8, 4), np.uint8), K, np.eye(3))


def test_field_config_and_aabb_are_validated():
    with pytest.raises(InputError, match="field config"):
        FieldConfig.parse({"stepz": 3})
    with pytest.raises(InputError, match="base_resolution"):
        FieldConfig.parse({"base_resolution": 64, "finest_resolution": 32})
    with pytest.raises(InputError, match="aabb"):
        RadianceField([[0, 0, 0], [1, -1, 1]])
    with pytest.raises(InputError, match="aabb"):
        RadianceField([0, 0, 0])


def test_train_field_rejects_empty_or_blind_views(train_views):
    with pytest.raises(InputError, match="non-empty"):
        train_field([], ANALYTIC_AABB, TINY, progress=False)
    far_box = ANALYTIC_AABB + 100.0  # no camera looks there
    with pytest.raises(InputError, match="sees the aabb"):
        train_field(train_views[:2], far_box, TINY, progress=False)


# -------------------- views


def test_views_around_cover_the_turn_and_frame_the_box(train_views):
    azimuths = sorted(v.view.azimuth_deg for v in train_views)
    gaps = np.diff(azimuths + [azimuths[0] + 360.0])
    assert gaps.max() < 2 * 360.0 / len(train_views)  # stratified: no big hole in the turn
    assert all(0.0 <= v.view.elevation_deg <= 40.0 for v in train_views)
    assert train_views[0].view.distance_m == pytest.approx(framing_distance(ANALYTIC_AABB))
    for image in train_views:
        alpha = image.rgba[..., 3]
        assert alpha.any()
        assert not (alpha[0].any() or alpha[-1].any() or alpha[:, 0].any() or alpha[:, -1].any())
    other = views_around(analytic_render_fn(TRAIN_SIZE), 3, seed=7, aabb=ANALYTIC_AABB)
    assert [v.view.azimuth_deg for v in other] != azimuths[:3]


def test_views_around_validates_its_arguments():
    render = analytic_render_fn((8, 8))
    with pytest.raises(InputError, match="aabb"):
        views_around(render, 2, seed=0)
    with pytest.raises(InputError, match="n_views"):
        views_around(render, 0, seed=0, aabb=ANALYTIC_AABB)
    with pytest.raises(InputError, match="distance_m"):
        views_around(render, 2, seed=0, distance_m=-1.0)
    with pytest.raises(InputError, match="elevation"):
        views_around(render, 2, seed=0, aabb=ANALYTIC_AABB, elevation_range_deg=(50.0, 10.0))


# -------------------- training, quality, rendering


def test_held_out_quality_beats_a_flat_colour_by_far(field, test_views):
    metrics = evaluate_field(field, test_views)
    assert metrics.psnr_db > 20.0
    assert metrics.psnr_db > metrics.baseline_psnr_db + 8.0
    assert metrics.alpha_iou > 0.8
    assert metrics.n_views == 4


def test_training_report_and_occupancy(field):
    report = field.train_report
    assert report is not None and report.steps == TINY["steps"] and not report.stopped_early
    assert np.mean(report.losses[-20:]) < 0.5 * np.mean(report.losses[:20])
    assert report.alpha_outside_aabb == 0.0
    assert 0.0 < field.occupancy_fraction < 1.0  # the grid has found empty space


def test_render_128_gives_rgba_and_depth_where_the_object_is(field):
    view = View(azimuth_deg=35.0, elevation_deg=25.0, distance_m=framing_distance(ANALYTIC_AABB))
    K = intrinsics_for_fov((128, 128))
    pose = view_camera_pose_cv(view)
    rgba, depth = field.render(K, pose, (128, 128))
    assert rgba.shape == (128, 128, 4) and rgba.dtype == np.uint8
    assert depth.shape == (128, 128) and depth.dtype == np.float32
    origins, dirs, z_per_t = camera_rays(K, pose, (128, 128))
    _, t = ray_cast_analytic(origins, dirs)
    true_mask = np.isfinite(t).reshape(128, 128)
    true_depth = np.where(true_mask.ravel(), t * z_per_t, 0.0).reshape(128, 128)
    solid = (rgba[..., 3] > 200) & true_mask
    assert solid.sum() > 0.8 * true_mask.sum()
    assert (depth[rgba[..., 3] < 2] == 0).all()  # background has no depth, like the mesh renderer
    # Expected depth sits on the true surface to within a few centimetres (median, object ~1.6 m long).
    assert np.median(np.abs(depth[solid] - true_depth[solid])) < 0.05


def test_a_camera_looking_away_or_inside_the_box_renders_cleanly(field):
    K = intrinsics_for_fov((32, 32))
    away = view_camera_pose_cv(View(azimuth_deg=0.0, elevation_deg=10.0, distance_m=4.0))
    away[:3, :3] = away[:3, :3] @ np.diag([-1.0, 1.0, -1.0])  # turned about its y axis: faces outwards
    rgba, depth = field.render(K, away, (32, 32))
    assert not rgba.any() and not depth.any()
    inside = np.eye(4)  # at the asset origin, inside the object: rays start at the camera
    rgba, depth = field.render(K, inside, (32, 32))
    assert np.isfinite(depth).all() and (depth >= 0).all()


def test_render_validates_its_camera(field):
    K = intrinsics_for_fov((16, 16))
    with pytest.raises(InputError, match="render size"):
        field.render(K, np.eye(4), (0, 16))
    sheared = np.eye(4)
    sheared[0, 1] = 0.5
    with pytest.raises(InputError, match="rigid"):
        field.render(K, sheared, (16, 16))
    with pytest.raises(InputError, match="last row"):
        field.render(K, np.full((4, 4), 0.5), (16, 16))
    with pytest.raises(InputError, match="K"):
        field.render(np.eye(2), np.eye(4), (16, 16))


def test_occupancy_grid_skips_samples_without_changing_the_image(field, test_views):
    view = test_views[0]
    origins, dirs, _ = camera_rays(view.K, view.cam2asset, view.size)
    o, d = torch.from_numpy(origins).float(), torch.from_numpy(dirs).float()
    with torch.no_grad():
        skipping = field.render_rays(o, d, use_occupancy=True)
        dense = field.render_rays(o, d, use_occupancy=False)
    assert skipping.n_candidates == dense.n_candidates
    assert skipping.n_evaluated < 0.8 * dense.n_evaluated
    assert (skipping.alpha - dense.alpha).abs().mean() < 0.01
    assert (skipping.rgb - dense.rgb).abs().mean() < 0.01
    # Early stopping alone also saves work: far fewer evaluations than samples in the box.
    assert dense.n_evaluated < 0.7 * dense.n_candidates


# -------------------- save / load


def test_save_load_round_trip_renders_identically(field, tmp_path):
    path = field.save(tmp_path / "field.pt")
    assert path.stat().st_size < 20e6
    loaded = RadianceField.load(path)
    assert loaded.config == field.config
    K = intrinsics_for_fov((48, 48))
    pose = view_camera_pose_cv(View(azimuth_deg=120.0, elevation_deg=10.0, distance_m=3.6))
    a_rgba, a_depth = field.render(K, pose, (48, 48))
    b_rgba, b_depth = loaded.render(K, pose, (48, 48))
    np.testing.assert_array_equal(a_rgba, b_rgba)
    np.testing.assert_array_equal(a_depth, b_depth)
    assert torch.equal(loaded.occupancy, field.occupancy)


def test_load_refuses_missing_corrupt_and_foreign_files(field, tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        RadianceField.load(tmp_path / "nope.pt")
    good = field.save(tmp_path / "good.pt").read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good[: len(good) // 2])
    with pytest.raises(InputError, match="corrupt"):
        RadianceField.load(truncated)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a torch file at all")
    with pytest.raises(InputError, match="corrupt"):
        RadianceField.load(garbage)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(InputError, match="not a ChatStitch radiance field"):
        RadianceField.load(foreign)


def _tampered(field: RadianceField, tmp_path, change) -> object:
    payload = torch.load(field.save(tmp_path / "base.pt"), weights_only=True)
    change(payload)
    path = tmp_path / "tampered.pt"
    torch.save(payload, path)
    return path


def test_load_refuses_other_versions_and_mismatched_weights(field, tmp_path):
    path = _tampered(field, tmp_path, lambda p: p.update(version=FORMAT_VERSION + 1))
    with pytest.raises(InputError, match="format version"):
        RadianceField.load(path)
    path = _tampered(field, tmp_path, lambda p: p["config"].update(hidden_dim=32))
    with pytest.raises(InputError, match="shape"):
        RadianceField.load(path)
    path = _tampered(field, tmp_path, lambda p: p["state"].pop("encoding.table"))
    with pytest.raises(InputError, match="missing"):
        RadianceField.load(path)
    path = _tampered(field, tmp_path, lambda p: p["config"].update(steps=-1))
    with pytest.raises(InputError, match="steps"):
        RadianceField.load(path)

    def poison(p):
        p["state"]["density_mlp.0.weight"][0, 0] = float("nan")

    with pytest.raises(InputError, match="finite"):
        RadianceField.load(_tampered(field, tmp_path, poison))


# -------------------- determinism and the time budget


def test_training_is_deterministic_for_a_seed(train_views):
    short = {**TINY, "steps": 12, "occupancy_update_every": 4}
    a = train_field(train_views[:8], ANALYTIC_AABB, short, progress=False)
    b = train_field(train_views[:8], ANALYTIC_AABB, short, progress=False)
    c = train_field(train_views[:8], ANALYTIC_AABB, {**short, "seed": 1}, progress=False)
    assert a.train_report.losses == b.train_report.losses
    assert a.train_report.losses != c.train_report.losses
    for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(x, y), name


def test_max_seconds_stops_training_early(train_views):
    # 100k steps take minutes; the time limit must end the run long before (the count is what is
    # checked, not the clock, so a loaded machine cannot fail it).
    model = train_field(
        train_views[:4], ANALYTIC_AABB, {**TINY, "steps": 100_000, "max_seconds": 1.0}, progress=False
    )
    assert model.train_report.stopped_early
    assert model.train_report.steps < 100_000


def test_view_dependent_field_trains_and_renders(train_views):
    model = train_field(
        train_views[:4], ANALYTIC_AABB, {**TINY, "steps": 5, "view_sh_degree": 2}, progress=False
    )
    rgba, _ = model.render(intrinsics_for_fov((24, 24)), train_views[0].cam2asset, (24, 24))
    assert rgba.shape == (24, 24, 4)


def test_training_stops_once_the_check_views_reach_the_target(train_views, test_views):
    config = {**TINY, "target_psnr_db": 5.0, "check_every": 20}
    model = train_field(train_views[:8], ANALYTIC_AABB, config, progress=False, check_views=test_views[:1])
    report = model.train_report
    assert report.reached_target and report.steps == 20
    assert [step for step, _, _ in report.checks] == [20] and report.checks[0][2] >= 5.0
    # Without check views the target is ignored: training runs its steps.
    plain = train_field(train_views[:4], ANALYTIC_AABB, {**config, "steps": 30}, progress=False)
    assert plain.train_report.steps == 30 and not plain.train_report.checks

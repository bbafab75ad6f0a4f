"""The Panorama contract written by every baseline: files, shapes, dtypes, masks consistent with maps."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from chatstitch.errors import InputError, StitchingError
from chatstitch.stitching import Panorama, load_images, load_rig, rig_from_folder, stitch
from chatstitch.stitching.panorama import remap


@pytest.fixture(scope="module")
def synth_rig(tmp_path_factory):
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    out = tmp_path_factory.mktemp("synth") / "rig5"
    generate(SynthConfig(n_cameras=5, fov_deg=80, overlap=0.3, width=480, height=270, seed=4), out)
    return load_rig(out / "rig.json")


def check_contract(out, rig, images):
    """Our own reading of the contract (the shared contract_check is for outside checks)."""
    assert (out / "panorama.png").is_file() and (out / "report.json").is_file()
    panorama = cv2.imread(str(out / "panorama.png"))
    report = json.loads((out / "report.json").read_text())
    assert report["cameras"] == [c.name for c in rig.ordered]
    assert set(report["timings_s"]) >= {"estimate", "maps", "warp", "compose", "total"}
    with np.load(out / "panorama.npz") as data:
        assert sorted(data.files) == sorted(
            f"{k}_{i}" for i in range(len(images)) for k in ("map_x", "map_y", "mask")
        )
        for i, image in enumerate(images):
            map_x, map_y, mask = data[f"map_x_{i}"], data[f"map_y_{i}"], data[f"mask_{i}"]
            assert map_x.dtype == map_y.dtype == np.float32 and mask.dtype == np.uint8
            assert map_x.shape == map_y.shape == mask.shape == panorama.shape[:2]
            finite = np.isfinite(map_x)
            assert np.array_equal(finite, np.isfinite(map_y))
            assert finite.any() and not (mask.astype(bool) & ~finite).any()
            height, width = image.shape[:2]
            assert map_x[finite].min() >= -0.5 and map_x[finite].max() <= width - 0.5
            assert map_y[finite].min() >= -0.5 and map_y[finite].max() <= height - 0.5
            warped = cv2.imread(str(out / "warped" / f"{i:02d}_image.png"))
            warp_mask = cv2.imread(str(out / "warped" / f"{i:02d}_mask.png"), cv2.IMREAD_GRAYSCALE)
            assert np.array_equal(warp_mask > 127, finite)
            assert np.array_equal(warped, remap(image, map_x, map_y))
        owners = np.stack([data[f"mask_{i}"] > 0 for i in range(len(images))]).sum(0)
        covered = np.stack([np.isfinite(data[f"map_x_{i}"]) for i in range(len(images))]).any(0)
        # Composition masks partition the covered canvas: exactly one owner per covered pixel.
        assert np.array_equal(owners == 1, covered) and owners.max() == 1
    assert not any(p.name.startswith(".") for p in out.parent.iterdir()), "staging folder left behind"
    return report


@pytest.mark.parametrize("method", ["identity", "calibrated", "homography", "mesh", "svudis"])
def test_every_method_writes_the_contract(synth_rig, tmp_path, method):
    images, _ = load_images(synth_rig)
    panorama = stitch(synth_rig, images, method)
    out = panorama.save(tmp_path / method)
    report = check_contract(out, synth_rig, images)
    assert report["method"] == method
    assert len(report["seams"]) == len(images) - 1 + int(synth_rig.closed)


def test_calibrated_aligns_a_rig_without_parallax(tmp_path):
    """With camera centres 0.16 m apart the rotation-only cylinder is nearly exact; identity is not."""
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    config = SynthConfig(
        n_cameras=5, fov_deg=80, overlap=0.3, width=480, height=270, seed=4, baseline_scale=0.1
    )
    rig = load_rig(generate(config, tmp_path / "tight").rig)
    images, _ = load_images(rig)
    identity = stitch(rig, images, "identity").report
    calibrated = stitch(rig, images, "calibrated").report
    assert calibrated["seams_without_overlap"] == 0
    assert calibrated["mean_psnr"] > identity["mean_psnr"] + 5
    # The overlap the rig was built with (30% of the FOV) is what the calibrated warp finds.
    assert all(0.2 < seam["overlap_frac"] < 0.4 for seam in calibrated["seams"])


def test_closed_ring_wraps_one_turn(tmp_path):
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    generate(
        SynthConfig(n_cameras=6, fov_deg=70, closed=True, width=240, height=136, seed=5), tmp_path / "ring"
    )
    rig = load_rig(tmp_path / "ring" / "rig.json")
    assert rig.closed
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "calibrated")
    focal = rig.ordered[0].intrinsics[0, 0]
    assert panorama.size[1] == round(2 * np.pi * focal)
    assert len(panorama.report["seams"]) == 6 and panorama.report["seams"][-1]["pair"] == [5, 0]
    assert panorama.report["seams"][-1]["psnr"] is not None  # the wrap-around seam overlaps and is scored


@pytest.mark.parametrize("method", ["homography", "svudis"])
def test_real_weir_writes_the_contract(weir_small, tmp_path, method):
    """svudis on a rig without cam2ego: per pair the network's or the features' motion, then adaptation."""
    rig = rig_from_folder(weir_small, 60.0)
    images, _ = load_images(rig)
    out = stitch(rig, images, method).save(tmp_path / "weir")
    report = check_contract(out, rig, images)
    assert report["mean_psnr"] > 13 and report["seams_without_overlap"] == 0


def test_calibrated_needs_extrinsics(weir_small):
    rig = rig_from_folder(weir_small, 60.0)
    images, _ = load_images(rig)
    with pytest.raises(InputError, match="needs cam2ego"):
        stitch(rig, images, "calibrated")
    with pytest.raises(InputError, match="unknown method"):
        stitch(rig, images, "magic")


def test_unrelated_images_fail_cleanly(tmp_path):
    from skimage import data

    cv2.imwrite(str(tmp_path / "1.png"), data.astronaut())
    cv2.imwrite(str(tmp_path / "2.png"), np.ascontiguousarray(data.coffee()[:, :512]))
    rig = rig_from_folder(tmp_path, 60.0)
    images, _ = load_images(rig)
    with pytest.raises(StitchingError, match="cameras 1 -> 2|cameras 2 -> 1"):
        stitch(rig, images, "homography")


def test_load_round_trip_and_restitch(synth_rig, tmp_path):
    images, _ = load_images(synth_rig)
    panorama = stitch(synth_rig, images, "calibrated")
    panorama.save(tmp_path / "p")
    loaded = Panorama.load(tmp_path / "p")
    assert loaded.names == panorama.names and loaded.size == panorama.size
    assert loaded.rig is not None and loaded.rig.image_path(loaded.rig.ordered[0]).is_file()
    again = loaded.restitch(images)
    assert np.abs(again.astype(int) - panorama.image.astype(int)).max() <= 1
    with pytest.raises(InputError, match="needs 5 images"):
        loaded.restitch(images[:2])
    for wrong, got in [
        (images[0][..., 0], r"uint8 of shape \(\d+, \d+\)"),  # grey
        (images[0].astype(np.float32), "float32"),
        (np.dstack([images[0], images[0][..., :1]]), r"shape \(\d+, \d+, 4\)"),  # BGRA
        (None, "NoneType"),  # a frame that failed to load
    ]:
        with pytest.raises(InputError, match=f"camera .* must be \\(h, w, 3\\) uint8 BGR, got .*{got}"):
            loaded.restitch([wrong, *images[1:]])


def test_save_replaces_a_result_but_never_a_foreign_folder(synth_rig, tmp_path):
    images, _ = load_images(synth_rig)
    panorama = stitch(synth_rig, images, "identity")
    panorama.save(tmp_path / "out")
    panorama.save(tmp_path / "out")  # a previous result is replaced
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "holiday.jpg").write_bytes(b"precious")
    with pytest.raises(InputError, match="refusing to replace"):
        panorama.save(foreign)
    assert (foreign / "holiday.jpg").read_bytes() == b"precious"


@pytest.mark.parametrize("method", ["calibrated", "mesh"])
def test_fast_restitch_equals_remap_and_blend(synth_rig, method):
    """The atlas restitch gives what remapping every camera and blending would, for new frames too."""
    from chatstitch.stitching.composition import apply_gain, blend

    images, _ = load_images(synth_rig)
    panorama = stitch(synth_rig, images, method)
    rng = np.random.default_rng(0)
    frames = [
        np.clip(im.astype(int) + rng.integers(-20, 20, im.shape), 0, 255).astype(np.uint8) for im in images
    ]
    gained = [apply_gain(f, g) for f, g in zip(frames, panorama.exposure_gains)]
    expected = blend([remap(f, mx, my) for f, (mx, my) in zip(gained, panorama.maps)], panorama.weights)
    assert np.abs(panorama.restitch(frames).astype(int) - expected.astype(int)).max() <= 1


def test_restitch_reads_only_the_sampled_blocks_and_forgets_the_last_frame(synth_rig):
    """Pixels outside the block a camera's maps read change nothing, and a frame after another
    gives what a fresh restitcher gives (the atlas keeps no trace of the earlier frame)."""
    from chatstitch.stitching.restitch import Restitcher

    images, _ = load_images(synth_rig)
    panorama = stitch(synth_rig, images, "calibrated")
    sampled = panorama._restitcher.sampled  # noqa: SLF001 - built by the stitch
    assert any(
        block is not None and block[1].stop - block[1].start < im.shape[1]
        for block, im in zip(sampled, images)
    )  # the rig leaves some columns unread
    rng = np.random.default_rng(3)
    noise = [rng.integers(0, 256, im.shape, dtype=np.uint8) for im in images]
    frames = []
    for image, junk, block in zip(images, noise, sampled):
        frame = junk.copy()
        frame[block] = image[block]
        frames.append(frame)
    assert np.array_equal(
        panorama.restitch(noise),
        Restitcher.build(panorama.maps, panorama.weights, panorama.source_sizes)(
            noise, panorama.exposure_gains
        ),
    )
    assert np.array_equal(panorama.restitch(frames), panorama.image)


def test_restitch_handles_wide_bands_and_tall_atlases(monkeypatch, synth_rig):
    """Many band pixels and tiles beyond remap's side limit: laid out in blocks and columns."""
    from chatstitch.stitching import restitch
    from chatstitch.stitching.composition import apply_gain

    monkeypatch.setattr(restitch, "BAND_COLUMNS", 7)  # odd block width: padding exercised
    monkeypatch.setattr(restitch, "MAX_REMAP_SIDE", 600)  # forces a second column of tiles
    images, _ = load_images(synth_rig)
    panorama = stitch(synth_rig, images, "calibrated")
    fresh = restitch.Restitcher.build(panorama.maps, panorama.weights, panorama.source_sizes)
    assert fresh.atlas_shape[1] > max(im.shape[1] for im in images) + 2 * restitch.TILE_PAD
    gained = [apply_gain(im, g) for im, g in zip(images, panorama.exposure_gains)]
    assert np.abs(fresh(gained).astype(int) - panorama.image.astype(int)).max() <= 1


def test_restitch_works_in_a_forked_child(synth_rig):
    """The helper thread does not survive a fork; the child starts its own instead of waiting on it."""
    import multiprocessing

    images, _ = load_images(synth_rig)
    panorama = stitch(synth_rig, images, "calibrated")  # the parent's helper thread now exists
    context = multiprocessing.get_context("fork")
    results = context.Queue()
    child = context.Process(
        target=lambda: results.put(np.array_equal(panorama.restitch(images), panorama.image))
    )
    child.start()
    child.join(timeout=60)
    if child.is_alive():
        child.kill()
    assert child.exitcode == 0, "the forked child hung or failed"
    assert results.get(timeout=5)

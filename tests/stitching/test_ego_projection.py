"""Panorama.project against the renderer's ground truth (depth, segmentation, exact K and cam2ego)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from chatstitch.errors import InputError
from chatstitch.stitching import load_images, load_rig, rig_from_folder, stitch
from chatstitch.stitching.ego_projection import SEAM_SNAP_MAX_PX, camera_pixels

CAR_CODE = 100  # synthetic segmentation: 100 + car id


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    out = tmp_path_factory.mktemp("proj") / "arc"
    result = generate(SynthConfig(n_cameras=5, fov_deg=80, overlap=0.3, width=480, height=270, seed=4), out)
    rig = load_rig(result.rig)
    scene = json.loads(result.scene.read_text())
    names = [f"{i:02d}_{c.name}" for i, c in enumerate(rig.ordered)]
    depth = [np.load(out / "depth" / f"{n}.npy") for n in names]
    seg = [cv2.imread(str(out / "seg" / f"{n}.png"), cv2.IMREAD_UNCHANGED) for n in names]
    return rig, scene, depth, seg


def unproject(rig, index: int, depth: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    camera = rig.ordered[index]
    z = depth[pixels[:, 1], pixels[:, 0]]
    rays = np.linalg.solve(camera.intrinsics, np.stack([pixels[:, 0], pixels[:, 1], np.ones(len(pixels))]))
    cam = rays * z
    return (camera.extrinsics[:3, :3] @ cam + camera.extrinsics[:3, 3:4]).T


def sampled_surface_points(rig, depth, count=300, seed=0):
    rng = np.random.default_rng(seed)
    points = []
    for index, d in enumerate(depth):
        ys, xs = np.nonzero(d > 0)
        pick = rng.choice(len(xs), count, replace=False)
        points.append(unproject(rig, index, d, np.stack([xs[pick], ys[pick]], 1)))
    return np.concatenate(points)


def _bilinear(grid, u, v):
    return cv2.remap(grid, np.float32([[u]]), np.float32([[v]]), cv2.INTER_LINEAR)[0, 0]


@pytest.mark.parametrize("method", ["calibrated", "identity", "homography"])
def test_projected_pixel_samples_the_true_source_pixel(world, method):
    """Where project() puts a 3D point, the chosen camera's map reads back that point's true pixel."""
    rig, _, depth, _ = world
    images, _ = load_images(rig)
    panorama = stitch(rig, images, method)
    points = sampled_surface_points(rig, depth)
    result = panorama.project(points)
    truth = camera_pixels(rig, points)
    assert result.visible.mean() > 0.95
    errors = []
    for k in np.nonzero(result.visible)[0]:
        cam = result.camera[k]
        map_x, map_y = panorama.maps[cam]
        u, v = result.pixels[k]
        read = np.array([_bilinear(map_x, u, v), _bilinear(map_y, u, v)])
        errors.append(np.linalg.norm(read - truth[cam][0][k]))
    errors = np.array(errors)
    assert np.nanmax(errors) < 2.0  # source-resolution pixels
    assert np.nanmedian(errors) < 0.2


@pytest.fixture(scope="module")
def seam_world(tmp_path_factory):
    """A rig where parallax hides a near car's centre in a seam (car 1 of this seed)."""
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    out = tmp_path_factory.mktemp("seam") / "arc"
    result = generate(SynthConfig(n_cameras=4, fov_deg=80, overlap=0.25, width=480, height=270, seed=0), out)
    rig = load_rig(result.rig)
    names = [f"{i:02d}_{c.name}" for i, c in enumerate(rig.ordered)]
    seg = [cv2.imread(str(out / "seg" / f"{n}.png"), cv2.IMREAD_UNCHANGED) for n in names]
    return rig, json.loads(result.scene.read_text()), None, seg


def visible_car_centres(rig, scene, seg, panorama, seg_pano):
    """(car, centre) for every car the panorama shows whose centre's own ray is not blocked."""
    for car in scene["cars"]:
        if (seg_pano == CAR_CODE + car["id"]).sum() < 150:
            continue
        centre = np.array([car["centre_ego"]])
        result = panorama.project(centre)
        if not result.visible[0]:
            continue
        src = camera_pixels(rig, centre)[result.camera[0]][0][0]
        if seg[result.camera[0]][int(round(src[1])), int(round(src[0]))] != CAR_CODE + car["id"]:
            continue  # the centre's ray is blocked by something else in that camera: not a visible car centre
        yield car, centre


def on_car(seg_pano, pixel, car) -> bool:
    u, v = np.round(pixel).astype(int)
    return bool((seg_pano[max(0, v - 1) : v + 2, max(0, u - 1) : u + 2] == CAR_CODE + car["id"]).any())


@pytest.mark.parametrize("which", ["world", "seam_world"])
@pytest.mark.parametrize("method", ["calibrated", "mesh"])
def test_every_visible_car_centre_mark_lands_on_that_car(which, method, request):
    rig, scene, _, seg = request.getfixturevalue(which)
    images, _ = load_images(rig)
    panorama = stitch(rig, images, method)
    seg_pano = panorama.compose_labels(seg)
    checked = 0
    for car, centre in visible_car_centres(rig, scene, seg, panorama, seg_pano):
        mark = panorama.project(centre, snap_to_shown=True)
        assert mark.shown[0]
        assert on_car(seg_pano, mark.pixels[0], car), f"car {car['id']}: mark at {mark.pixels[0]} misses it"
        checked += 1
    assert checked >= 3


def test_parallax_hidden_centre_moves_to_where_its_camera_is_shown(seam_world):
    rig, scene, _, seg = seam_world
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "calibrated")
    seg_pano = panorama.compose_labels(seg)
    hidden = [
        (car, centre)
        for car, centre in visible_car_centres(rig, scene, seg, panorama, seg_pano)
        if not panorama.project(centre).shown[0]
    ]
    assert hidden, "this seed must keep a car centre in a seam (the case under test)"
    for car, centre in hidden:
        plain = panorama.project(centre)
        assert not on_car(seg_pano, plain.pixels[0], car)  # the neighbour's view of something else
        assert plain.shift_px[0] == 0
        mark = panorama.project(centre, snap_to_shown=True)
        assert 0 < mark.shift_px[0] <= SEAM_SNAP_MAX_PX
        cam = int(mark.camera[0])
        own, found = panorama.camera_to_panorama(cam, camera_pixels(rig, centre)[cam][0])
        assert found[0] and np.isclose(np.linalg.norm(mark.pixels[0] - own[0]), mark.shift_px[0])
        assert panorama.masks[mark.camera[0]][tuple(np.round(mark.pixels[0, ::-1]).astype(int))] > 0
        assert on_car(seg_pano, mark.pixels[0], car)


def test_blind_gap_and_bad_input(world):
    rig, _, _, _ = world
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "calibrated")
    assert not rig.closed
    result = panorama.project(np.array([[-20.0, 0.0, 1.0], [20.0, 0.0, 1.0]]))  # behind: the arc's blind gap
    assert list(result.visible) == [False, True]
    assert result.camera[0] == -1 and np.isnan(result.pixels[0]).all()
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        panorama.project(np.zeros((4, 2)))
    with pytest.raises(InputError, match="NaN"):
        panorama.project(np.array([[np.nan, 0, 0]]))


def test_closed_ring_sees_behind(tmp_path):
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    rig = load_rig(
        generate(
            SynthConfig(n_cameras=6, fov_deg=70, closed=True, width=240, height=136, seed=5),
            tmp_path / "ring",
        ).rig
    )
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "calibrated")
    result = panorama.project(np.array([[-20.0, 0.0, 1.6], [20.0, 0.0, 1.6], [0.0, 20.0, 1.6]]))
    assert result.visible.all()
    width = panorama.size[1]
    # Behind lands at the wrap-around seam, ahead in the middle, left a quarter turn to the left of it.
    assert min(result.pixels[0, 0], width - result.pixels[0, 0]) < 0.05 * width
    assert abs(result.pixels[1, 0] - width / 2) < 0.05 * width
    assert abs(result.pixels[2, 0] - width / 4) < 0.05 * width


def test_rig_without_extrinsics_is_approximate(weir_small):
    rig = rig_from_folder(weir_small, 60.0)
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "homography")
    result = panorama.project(np.array([[10.0, 0.0, 0.0], [-10.0, 0.0, 0.0]]))
    assert result.approximate
    assert result.visible[0] and not result.visible[1]
    assert result.camera[0] == 1  # straight ahead is the centre camera


def test_camera_to_panorama_inverts_the_map(world):
    rig, _, _, _ = world
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "mesh")
    height, width = panorama.source_sizes[1]
    uv = np.array([[width / 2, height / 2], [10.0, 10.0], [width - 20.0, height / 3]])
    pixels, found = panorama.camera_to_panorama(rig.ordered[1].name, uv)
    assert found.all()
    map_x, map_y = panorama.maps[1]
    for (u, v), expected in zip(pixels, uv):
        assert np.hypot(_bilinear(map_x, u, v) - expected[0], _bilinear(map_y, u, v) - expected[1]) < 0.5
    with pytest.raises(InputError, match="not one of"):
        panorama.camera_to_panorama("nope", uv)

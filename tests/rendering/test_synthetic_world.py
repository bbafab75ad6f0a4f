"""The synthetic surround world: geometry (K, cam2ego, pyrender conventions), ground truth and outputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pymap3d
import pytest
from pydantic import ValidationError

from chatstitch.errors import InputError
from chatstitch.rendering.offscreen import cv_pose_to_gl, get_renderer, intrinsics_camera, pyrender_module
from chatstitch.rendering.synthetic_world import SynthConfig, ego_to_gps, generate, project
from chatstitch.stitching.rig import load_rig
from chatstitch.tools.pose import GeoPose

pyrender = pyrender_module()


@pytest.fixture(scope="module")
def open_world(tmp_path_factory) -> Path:
    """4 cameras on an open front arc, tilted down, with a 3-frame sequence."""
    config = SynthConfig(
        n_cameras=4, fov_deg=75.0, overlap=0.25, width=224, height=128, seed=3, pitch_deg=4.0, n_frames=3
    )
    out = tmp_path_factory.mktemp("open") / "world"
    generate(config, out)
    return out


@pytest.fixture(scope="module")
def closed_world(tmp_path_factory) -> Path:
    """A 6-camera ring (6 x 80 deg x 0.85 >= 360)."""
    out = tmp_path_factory.mktemp("closed") / "world"
    generate(SynthConfig(n_cameras=6, fov_deg=80.0, width=160, height=96, seed=11), out)
    return out


def _scene(folder: Path) -> dict:
    return json.loads((folder / "scene.json").read_text())


def _views(folder: Path, rig) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(rgb, depth, seg) per camera, left to right."""
    out = []
    for camera in rig.ordered:
        stem = Path(camera.image).stem
        rgb = cv2.imread(str(folder / camera.image))[:, :, ::-1]
        depth = np.load(folder / "depth" / f"{stem}.npy")
        seg = cv2.imread(str(folder / "seg" / f"{stem}.png"), cv2.IMREAD_UNCHANGED)
        out.append((rgb, depth, seg))
    return out


def test_pyrender_intrinsics_match_opencv_pixel_centres():
    """A square projecting to x in [20.3, 40.7], y in [10.3, 30.7] covers columns 21..40, rows 11..30."""
    width, height, focal = 97, 61, 50.0
    k = np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])
    z = 8.0
    u0, u1, v0, v1 = 20.3, 40.7, 10.3, 30.7
    xs = [(u - k[0, 2]) * z / focal for u in (u0, u1)]
    ys = [(v - k[1, 2]) * z / focal for v in (v0, v1)]
    corners = np.array(
        [[xs[0], ys[0], z], [xs[1], ys[0], z], [xs[1], ys[1], z], [xs[0], ys[1], z]], np.float32
    )
    # Both windings so the square is drawn whatever side faces the camera.
    indices = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]], np.uint32)
    scene = pyrender.Scene()
    node = scene.add(pyrender.Mesh([pyrender.Primitive(positions=corners, indices=indices)]))
    # Rotate the whole set-up by a camera pose to exercise cv_pose_to_gl, too.
    pose = np.eye(4)
    pose[:3, :3] = cv2.Rodrigues(np.array([0.3, -0.5, 0.2]))[0]
    pose[:3, 3] = [1.0, -2.0, 0.5]
    scene.set_pose(node, pose)
    scene.add(intrinsics_camera(k, 0.1, 100.0), pose=cv_pose_to_gl(pose))
    seg, depth = get_renderer(width, height).render(
        scene, flags=pyrender.RenderFlags.SEG, seg_node_map={node: (255, 0, 0)}
    )
    rows, cols = np.nonzero(seg[:, :, 0])
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (21, 40, 11, 30)
    assert len(rows) == 20 * 20
    np.testing.assert_allclose(depth[rows, cols], z, rtol=1e-4)  # metres along the optical axis
    assert depth[0, 0] == 0.0  # nothing hit


def test_point_seen_by_two_cameras_lands_where_the_renderer_drew_it(open_world):
    """Unproject camera i's pixels with K and depth, move them through cam2ego into camera i+1, compare."""
    rig = load_rig(open_world / "rig.json")
    views = _views(open_world, rig)
    cameras = rig.ordered
    checked = 0
    for i in range(len(cameras) - 1):
        k_a, k_b = cameras[i].intrinsics, cameras[i + 1].intrinsics
        a2ego, b2ego = cameras[i].extrinsics, cameras[i + 1].extrinsics
        rgb_a, depth_a, _ = views[i]
        rgb_b, depth_b, _ = views[i + 1]
        height, width = depth_a.shape
        rows, cols = np.mgrid[0:height:2, width // 2 : width : 2]  # camera i+1 is to the right
        rows, cols = rows.ravel(), cols.ravel()
        z = depth_a[rows, cols]
        keep = z > 0
        rows, cols, z = rows[keep], cols[keep], z[keep]
        rays = np.linalg.inv(k_a) @ np.stack([cols, rows, np.ones_like(cols)]).astype(np.float64)
        points_ego = (a2ego[:3, :3] @ (rays * z) + a2ego[:3, 3:4]).T
        uv, z_b = project(k_b, np.linalg.inv(b2ego), points_ego)
        u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        inside = (z_b > 0.5) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
        assert inside.sum() > 100, f"cameras {i} and {i + 1} share too few pixels"
        drawn = depth_b[v[inside], u[inside]]
        relative = np.abs(drawn - z_b[inside]) / z_b[inside]
        assert np.median(relative) < 0.01
        # Sub-pixel: the depth map sampled bilinearly at the projection agrees to ~1e-5 when K, cam2ego and
        # the half-pixel convention are right; half a pixel off gives ~3e-3.
        sampled = cv2.remap(
            depth_b,
            uv[inside, 0].astype(np.float32)[None],
            uv[inside, 1].astype(np.float32)[None],
            cv2.INTER_LINEAR,
        )[0]
        assert np.median(np.abs(sampled - z_b[inside]) / z_b[inside]) < 5e-4
        assert np.mean(relative < 0.03) > 0.75  # the rest: pixels occluded in one view only, depth edges
        agree = relative < 0.01
        colour_a = rgb_a[rows[inside][agree], cols[inside][agree]].astype(float)
        colour_b = rgb_b[v[inside][agree], u[inside][agree]].astype(float)
        assert np.median(np.abs(colour_a - colour_b)) < 20
        checked += int(inside.sum())
    assert checked > 1000


def test_same_seed_same_bytes_other_seed_other_images(tmp_path):
    config = SynthConfig(n_cameras=2, width=96, height=64, seed=5, n_parked_cars=4)
    first, second, other = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    generate(config, first)
    generate(config, second)
    generate(config.model_copy(update={"seed": 6}), other)
    names = sorted(p.name for p in (first / "images").iterdir())
    assert len(names) == 2
    for name in names:
        assert (first / "images" / name).read_bytes() == (second / "images" / name).read_bytes()
    assert any((first / "images" / n).read_bytes() != (other / "images" / n).read_bytes() for n in names)
    assert (first / "scene.json").read_text() == (second / "scene.json").read_text()


def test_rig_open_arc(open_world):
    rig = load_rig(open_world / "rig.json")
    scene = _scene(open_world)
    assert len(rig.cameras) == 4 and not rig.closed
    assert rig.order == [c.name for c in rig.cameras]
    yaws = [c["yaw_deg"] for c in scene["cameras"]]
    spacing = 75.0 * (1 - 0.25)
    np.testing.assert_allclose(np.diff(yaws), -spacing)  # left to right: yaw decreases
    np.testing.assert_allclose(yaws[0] + yaws[-1], 0.0, atol=1e-9)  # centred on forward
    focal = 112.0 / math.tan(math.radians(75.0 / 2))
    for camera in rig.ordered:
        k = camera.intrinsics
        np.testing.assert_allclose([k[0, 0], k[1, 1], k[0, 2], k[1, 2]], [focal, focal, 111.5, 63.5])
        image = cv2.imread(str(rig.image_path(camera)))
        assert image.shape == (128, 224, 3)
        # The optical axis points along the yaw, tilted down by the pitch.
        axis = camera.extrinsics[:3, 2]
        assert axis[2] == pytest.approx(-math.sin(math.radians(4.0)))
    baselines = [b["distance"] for b in scene["baselines_m"]]
    assert len(baselines) == 3 and all(0.5 < d < 2.0 for d in baselines)
    assert rig.ego is not None and rig.ego == GeoPose(**scene["ego"])


def test_rig_closed_ring(closed_world):
    rig = load_rig(closed_world / "rig.json")
    scene = _scene(closed_world)
    assert len(rig.ordered) == 6 and rig.closed
    yaws = np.array([c["yaw_deg"] for c in scene["cameras"]])
    steps = (yaws - np.roll(yaws, -1)) % 360.0
    np.testing.assert_allclose(steps, 60.0)  # a ring spaces its cameras evenly
    assert len(scene["baselines_m"]) == 6  # the last camera pairs with the first
    assert all(c.intrinsics[0, 0] == pytest.approx(80.0 / math.tan(math.radians(40.0))) for c in rig.cameras)


def test_every_car_gps_maps_back_to_its_ego_position(closed_world):
    scene = _scene(closed_world)
    ego = scene["ego"]
    h = math.radians(ego["heading_deg"])
    assert len(scene["cars"]) >= 10
    for car in scene["cars"]:
        east, north, up = pymap3d.geodetic2enu(
            car["lat"], car["lon"], car["alt"], ego["lat"], ego["lon"], ego["alt"]
        )
        x = east * math.sin(h) + north * math.cos(h)
        y = -east * math.cos(h) + north * math.sin(h)
        np.testing.assert_allclose([x, y, up], car["centre_ego"], atol=0.01)
        assert car["heading_deg"] == pytest.approx((ego["heading_deg"] - car["yaw_deg"]) % 360.0, abs=1e-6)
        assert car["centre_ego"][2] == pytest.approx(car["height"] / 2)


def test_ego_to_gps_heading_convention():
    ego = GeoPose(lat=39.9571, lon=116.3107, heading_deg=90.0)  # facing east
    lat, lon, _ = ego_to_gps(ego, [100.0, 0.0, 0.0])
    east, north, _ = pymap3d.geodetic2enu(lat, lon, 0.0, ego.lat, ego.lon, ego.alt)
    assert (east, north) == (pytest.approx(100.0, abs=1e-6), pytest.approx(0.0, abs=1e-6))
    lat, lon, _ = ego_to_gps(ego, np.array([[0.0, 10.0, 0.0]]))  # left of an east-facing car is north
    east, north, _ = pymap3d.geodetic2enu(lat[0], lon[0], 0.0, ego.lat, ego.lon, ego.alt)
    assert (east, north) == (pytest.approx(0.0, abs=1e-6), pytest.approx(10.0, abs=1e-6))


@pytest.mark.parametrize("world", ["open_world", "closed_world"])
def test_hidden_partner_is_behind_a_building(world, request):
    folder = request.getfixturevalue(world)
    scene = _scene(folder)
    rig = load_rig(folder / "rig.json")
    views = _views(folder, rig)
    hidden = [c for c in scene["cars"] if c["hidden_behind_building"]]
    assert hidden and scene["hidden_partner_ids"] == [
        c["id"] for c in hidden if c["role"] == "hidden_partner"
    ]
    visible = [c for c in scene["cars"] if sum(c["visible_pixels"].values()) > 20]
    assert len(visible) >= 3
    for car in hidden:
        assert sum(car["visible_pixels"].values()) == 0
        occluded_in = []
        for camera, (_, depth, seg) in zip(rig.ordered, views):
            uv, z = project(
                camera.intrinsics, np.linalg.inv(camera.extrinsics), np.array([car["centre_ego"]])
            )
            u, v = np.rint(uv[0]).astype(int)
            height, width = depth.shape
            if z[0] > 0 and 0 <= u < width and 0 <= v < height:
                assert 0 < depth[v, u] < z[0] - 1.0  # something nearer is drawn there...
                assert seg[v, u] >= 1000  # ...and it is a building
                occluded_in.append(camera.name)
        assert occluded_in
    for car in scene["cars"]:  # visible_pixels counts the car's segmentation code, 100 + id
        counts = [int(np.count_nonzero(seg == scene_code(car))) for _, _, seg in views]
        assert counts == [car["visible_pixels"][c.name] for c in rig.ordered]


def scene_code(car: dict) -> int:
    return 100 + car["id"]


def test_config_validation_names_the_field():
    for field, value in (("n_cameras", 1), ("n_cameras", 9), ("overlap", 0.9), ("fov_deg", 0.0)):
        with pytest.raises(ValidationError, match=field):
            SynthConfig(**{field: value})
    with pytest.raises(ValidationError, match="extra"):
        SynthConfig(colour="red")
    with pytest.raises(ValidationError, match="closed"):
        SynthConfig(n_cameras=2, fov_deg=60.0, closed=True)
    assert SynthConfig(n_cameras=6, fov_deg=70.0, overlap=0.1).is_closed
    assert not SynthConfig(n_cameras=6, fov_deg=70.0, overlap=0.15).is_closed


def test_sequence_frames(open_world):
    sequence = json.loads((open_world / "sequence" / "sequence.json").read_text())
    frames = sequence["frames"]
    assert len(frames) == 3
    folders = sorted(p.name for p in (open_world / "sequence" / "frames").iterdir())
    assert folders == ["0000", "0001", "0002"]
    np.testing.assert_allclose([f["timestamp_s"] for f in frames], [0.0, 0.1, 0.2])
    ego0 = frames[0]["ego"]
    h = math.radians(ego0["heading_deg"])
    forward = []
    for frame, name in zip(frames, folders):
        rig = load_rig(open_world / "sequence" / "frames" / name / "rig.json")
        assert rig.ego == GeoPose(**frame["ego"])
        assert all(rig.image_path(c).is_file() for c in rig.cameras)
        east, north, _ = pymap3d.geodetic2enu(
            rig.ego.lat, rig.ego.lon, rig.ego.alt, ego0["lat"], ego0["lon"], ego0["alt"]
        )
        forward.append(east * math.sin(h) + north * math.cos(h))
        ids = {p["id"] for p in frame["partners"]}
        assert set(sequence["hidden_partner_ids"]) <= ids
    np.testing.assert_allclose(np.diff(forward), 5.0 * 0.1, atol=0.01)  # ~5 m/s forward
    # Frame 0 is the single-frame render; later frames differ because the ego and the cars move.
    name = Path(load_rig(open_world / "rig.json").ordered[1].image).name
    main = cv2.imread(str(open_world / "images" / name))
    first = cv2.imread(str(open_world / "sequence" / "frames" / "0000" / name))
    last = cv2.imread(str(open_world / "sequence" / "frames" / "0002" / name))
    assert np.array_equal(main, first) and not np.array_equal(first, last)


def test_photos_dir(tmp_path, shared_data):
    out = tmp_path / "weir_world"
    config = SynthConfig(n_cameras=2, width=96, height=64, photos_dir=shared_data / "real_sets" / "weir")
    generate(config, out)
    photos = {b["photo"] for b in _scene(out)["buildings"]}
    assert photos <= {"weir_1.jpg", "weir_2.jpg", "weir_3.jpg"} and photos
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValidationError, match="photos_dir"):
        SynthConfig(photos_dir=empty)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "not_a_photo.jpg").write_text("text")
    with pytest.raises(InputError, match="no readable photos"):
        generate(SynthConfig(n_cameras=2, width=64, height=48, photos_dir=broken), tmp_path / "never")
    assert not (tmp_path / "never").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folder left behind


def test_out_dir_refused_when_not_empty_and_left_clean(tmp_path):
    out = tmp_path / "world"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    config = SynthConfig(n_cameras=2, width=64, height=48, n_parked_cars=2)
    with pytest.raises(InputError, match="not empty"):
        generate(config, out)
    assert (out / "keep.txt").read_text() == "mine"
    result = generate(config, out, overwrite=True)
    assert not (out / "keep.txt").exists() and result.rig.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["world"]  # no temp folder left behind

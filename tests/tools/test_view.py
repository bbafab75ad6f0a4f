"""tools/view: the orbit view of a partner's asset, its camera poses, and the asset-frame conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chatstitch.errors import InputError
from chatstitch.tools.view import (
    CV_TO_GL,
    DEFAULT_CAMERA_POSITION,
    AssetFrame,
    View,
    asset_pose_in_ego,
    asset_view,
    camera_position_in_asset,
    view_camera_pose,
    view_camera_pose_cv,
)

GLTF = AssetFrame(forward_axis="-z", up_axis="+y")
FRAMES = [
    AssetFrame(),
    GLTF,
    AssetFrame(forward_axis="+y", up_axis="+z"),
    AssetFrame(forward_axis="+z", up_axis="-x"),
]


# -------------------- azimuth / elevation


@pytest.mark.parametrize(
    ("yaw", "azimuth"),
    [
        (0.0, 180.0),  # ahead of us, same way: we see its back
        (180.0, 0.0),  # facing us: we see its front
        (-180.0, 0.0),
        (90.0, 90.0),  # pointing to our left: its left side faces us
        (-90.0, -90.0),  # pointing to our right: we see its right side
        (45.0, 135.0),
    ],
)
def test_azimuth_of_a_partner_straight_ahead(yaw, azimuth):
    view = asset_view((0.0, 0.0, 1.6), (20.0, 0.0, 1.6), yaw)
    assert view.azimuth_deg == pytest.approx(azimuth, abs=1e-9)
    assert -180.0 < view.azimuth_deg <= 180.0
    assert view.elevation_deg == pytest.approx(0.0, abs=1e-9)
    assert view.distance_m == pytest.approx(20.0)
    assert view.roll_deg == 0.0


def test_azimuth_of_a_partner_on_our_left():
    # Partner 10 m to our left, facing the same way as us: we are on its right side.
    assert asset_view(None, (0.0, 10.0, 1.6), 0.0).azimuth_deg == pytest.approx(-90.0)
    # Same place, pointing at us (yaw -90): we see its front.
    assert asset_view(None, (0.0, 10.0, 1.6), -90.0).azimuth_deg == pytest.approx(0.0, abs=1e-9)


def test_default_camera_and_elevation_sign():
    far_low = asset_view(None, (200.0, 0.0, 0.75), 0.0)
    assert DEFAULT_CAMERA_POSITION == (0.0, 0.0, 1.6)
    assert far_low.elevation_deg == pytest.approx(math.degrees(math.atan2(0.85, 200.0)))
    assert 0.0 < far_low.elevation_deg < 1.0
    near_low = asset_view(None, (5.0, 0.0, 0.75), 0.0)
    assert near_low.elevation_deg > far_low.elevation_deg
    above = asset_view(None, (30.0, 0.0, 8.0), 0.0)  # on a bridge
    assert above.elevation_deg < 0.0
    assert above.distance_m == pytest.approx(math.hypot(30.0, 6.4))
    # Straight above us: elevation -90, still a valid view.
    assert asset_view((0.0, 0.0, 1.6), (0.0, 0.0, 20.0), 33.0).elevation_deg == pytest.approx(-90.0)


def test_angles_do_not_depend_on_the_asset_frame():
    views = {asset_view(None, (12.0, -7.0, 0.9), 61.0, frame).model_dump_json() for frame in FRAMES}
    assert len(views) == 1


# -------------------- poses


def _look_at_checks(pose: np.ndarray, target: np.ndarray, up: np.ndarray, distance: float) -> None:
    rotation, position = pose[:3, :3], pose[:3, 3]
    assert np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    assert np.linalg.norm(position - target) == pytest.approx(distance)
    to_target = (target - position) / np.linalg.norm(target - position)
    assert np.allclose(-rotation[:, 2], to_target, atol=1e-12)  # looks down -z at the target
    assert rotation[:, 0] @ up == pytest.approx(0.0, abs=1e-12)  # right is horizontal
    assert rotation[:, 1] @ up > 0.0 or abs(to_target @ up) == pytest.approx(1.0)  # up is up


@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: f"{f.forward_axis}{f.up_axis}")
@pytest.mark.parametrize(
    ("az", "el", "d"), [(0.0, 0.0, 10.0), (90.0, 10.0, 5.0), (-135.0, -20.0, 42.0), (180.0, 89.0, 3.0)]
)
def test_view_camera_pose_looks_at_the_origin(frame, az, el, d):
    view = View(azimuth_deg=az, elevation_deg=el, distance_m=d)
    pose = view_camera_pose(view, frame)
    _look_at_checks(pose, np.zeros(3), frame.up, d)
    assert np.allclose(pose[:3, 3], camera_position_in_asset(view, frame))
    assert np.array_equal(pose[3], [0.0, 0.0, 0.0, 1.0])
    cv = view_camera_pose_cv(view, frame)
    assert np.allclose(cv, pose @ np.diag([1.0, -1.0, -1.0, 1.0]))
    assert np.allclose(cv @ CV_TO_GL, pose)
    assert np.allclose(cv[:3, 2], -pose[:3, 2])  # OpenCV z is the viewing direction
    # Elevation in the asset's own frame.
    position = pose[:3, 3]
    assert math.degrees(math.asin(position @ frame.up / d)) == pytest.approx(el)


@pytest.mark.parametrize("el", [90.0, -90.0])
def test_straight_above_or_below_is_well_defined(el):
    pose = view_camera_pose(View(azimuth_deg=30.0, elevation_deg=el, distance_m=4.0))
    assert np.isfinite(pose).all()
    assert np.allclose(pose[:3, 3], [0.0, 0.0, 4.0 * math.copysign(1.0, el)], atol=1e-12)
    assert np.allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)


def test_gltf_frame_puts_the_camera_on_the_right_side():
    # Facing us: the asset's forward axis (-z in glTF) points at the camera (+z in an OpenGL camera).
    front = view_camera_pose(asset_view(None, (15.0, 0.0, 0.8), 180.0, GLTF), GLTF)
    forward_in_cam = front[:3, :3].T @ GLTF.forward
    assert forward_in_cam[0] == pytest.approx(0.0, abs=1e-12)  # straight ahead: no sideways component
    assert forward_in_cam[2] > 0.99
    assert front[2, 3] < 0.0  # the camera sits at negative asset z, i.e. in front of the car
    assert front[1, 3] > 0.0  # and above its centre (asset up is +y)
    # Back: forward points away from the camera.
    back = view_camera_pose(asset_view(None, (15.0, 0.0, 0.8), 0.0, GLTF), GLTF)
    assert (back[:3, :3].T @ GLTF.forward)[2] < -0.99
    assert back[2, 3] > 0.0
    # Left side towards us (yaw 90): its front points to the image's left (-x of the camera).
    side = view_camera_pose(asset_view(None, (15.0, 0.0, 1.6), 90.0, GLTF), GLTF)
    assert np.allclose(side[:3, :3].T @ GLTF.forward, [-1.0, 0.0, 0.0], atol=1e-12)
    assert np.allclose(side[:3, 3], 15.0 * GLTF.left)  # camera on the car's left (-x in glTF)
    # Its up axis (+y) is the camera's up.
    assert np.allclose(side[:3, :3].T @ GLTF.up, [0.0, 1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: f"{f.forward_axis}{f.up_axis}")
def test_render_camera_is_our_camera_when_the_asset_is_placed(frame):
    """Asset placed at the partner's pose + render camera = our camera, looking at the partner, upright."""
    rng = np.random.default_rng(7)
    for _ in range(25):
        camera = rng.uniform([-2.0, -1.0, 1.0], [3.0, 1.0, 2.5])
        center = rng.uniform([-60.0, -60.0, -1.0], [60.0, 60.0, 6.0])
        yaw = rng.uniform(-180.0, 180.0)
        view = asset_view(camera, center, yaw, frame)
        ego_from_camera = asset_pose_in_ego(center, yaw, frame) @ view_camera_pose(view, frame)
        assert np.allclose(ego_from_camera[:3, 3], camera, atol=1e-9)
        _look_at_checks(ego_from_camera, center, np.array([0.0, 0.0, 1.0]), np.linalg.norm(center - camera))


def test_asset_pose_in_ego_maps_axes():
    pose = asset_pose_in_ego((10.0, 2.0, 0.7), 90.0, GLTF)
    assert np.allclose(pose[:3, :3] @ GLTF.forward, [0.0, 1.0, 0.0], atol=1e-12)  # yaw 90: points left
    assert np.allclose(pose[:3, :3] @ GLTF.up, [0.0, 0.0, 1.0], atol=1e-12)
    assert np.allclose(pose[:3, 3], [10.0, 2.0, 0.7])


def test_roll_turns_about_the_viewing_axis():
    base = view_camera_pose(View(azimuth_deg=20.0, elevation_deg=5.0, distance_m=7.0))
    rolled = view_camera_pose(View(azimuth_deg=20.0, elevation_deg=5.0, distance_m=7.0, roll_deg=30.0))
    assert np.allclose(rolled[:3, 2], base[:3, 2])
    assert np.allclose(rolled[:3, 3], base[:3, 3])
    assert rolled[:3, 0] @ base[:3, 0] == pytest.approx(math.cos(math.radians(30.0)))
    assert rolled[:3, 0] @ base[:3, 1] == pytest.approx(math.sin(math.radians(30.0)))


def test_asset_frame_vectors():
    assert np.array_equal(AssetFrame().left, [0.0, 1.0, 0.0])
    assert np.array_equal(GLTF.left, [-1.0, 0.0, 0.0])
    for frame in FRAMES:
        basis = frame.asset_from_partner()
        assert np.linalg.det(basis) == pytest.approx(1.0)
    assert AssetFrame.parse(None) == AssetFrame()
    assert AssetFrame.parse({"forward_axis": "-z", "up_axis": "+y"}) == GLTF


# -------------------- bad input


def _raises(fn, *args, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        fn(*args)
    assert "\n" not in str(info.value)


def test_bad_asset_frames():
    _raises(
        AssetFrame.parse,
        {"forward_axis": "+y", "up_axis": "-y"},
        match=r"'\+y' and up_axis '-y' must be perpendicular",
    )
    _raises(
        AssetFrame.parse, {"forward_axis": "x"}, match=r"^asset frame: forward_axis = 'x': Input should be"
    )
    _raises(asset_view, None, (10.0, 0.0, 0.0), 0.0, {"up_axis": "+x"}, match=r"must be perpendicular")


def test_bad_views():
    _raises(
        View.parse,
        {"azimuth_deg": 0.0, "elevation_deg": 0.0, "distance_m": 0.0},
        match=r"^view: distance_m = 0: ",
    )
    _raises(
        view_camera_pose,
        {"azimuth_deg": 0.0, "elevation_deg": 0.0, "distance_m": -2.0},
        match=r"distance_m = -2",
    )
    _raises(
        view_camera_pose,
        View.model_construct(azimuth_deg=0.0, elevation_deg=0.0, distance_m=0.0, roll_deg=0.0),
        match=r"distance_m = 0.0 must be greater than 0",
    )
    _raises(
        View.parse,
        {"azimuth_deg": float("nan"), "elevation_deg": 0.0, "distance_m": 1.0},
        match=r"azimuth_deg = nan",
    )
    _raises(
        View.parse,
        {"azimuth_deg": 0.0, "elevation_deg": 91.0, "distance_m": 1.0},
        match=r"elevation_deg = 91",
    )


def test_bad_asset_view_inputs():
    _raises(
        asset_view,
        None,
        (float("nan"), 0.0, 0.0),
        0.0,
        match=r"partner_center = \[nan, 0.0, 0.0\] .*not a finite",
    )
    _raises(
        asset_view,
        (0.0, float("inf"), 1.6),
        (5.0, 0.0, 0.0),
        0.0,
        match=r"ego_camera_position = .*not a finite",
    )
    _raises(asset_view, None, (5.0, 0.0), 0.0, match=r"partner_center must be 3 numbers")
    _raises(
        asset_view, None, (5.0, 0.0, 0.0), float("inf"), match=r"partner_yaw_deg = inf is not a finite number"
    )
    _raises(asset_view, (1.0, 2.0, 1.6), (1.0, 2.0, 1.6), 0.0, match=r"is at our camera's centre")

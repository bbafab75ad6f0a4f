"""tools/pose: WGS84 <-> ENU <-> ego frame, heading/yaw conventions, partner positions, input checks."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from chatstitch.errors import InputError
from chatstitch.tools.pose import (
    MAX_BELOW_GROUND_M,
    MAX_PARTNER_RANGE_M,
    GeoPose,
    PartnerPosition,
    bearing_deg,
    degrees_apart,
    ego_to_enu,
    ego_to_gps,
    ego_yaw_to_heading,
    enu_to_ego,
    gps_to_ego,
    gps_to_ego_many,
    heading_to_ego_yaw,
    partner_to_ego,
    wrap_deg_180,
)

LATITUDES = [0.0, 39.95, 60.0, -33.0]
HEADINGS = [0.0, 37.0, 90.0, 181.5, 270.0, 359.9]


def north_east(ego: GeoPose, north_m: float, east_m: float, up_m: float = 0.0) -> tuple[float, float, float]:
    """The WGS84 point north_m north and east_m east of the ego (exact, through pymap3d)."""
    return pymap3d.enu2geodetic(east_m, north_m, up_m, ego.lat, ego.lon, ego.alt)


# -------------------- round trips


@pytest.mark.parametrize("lat0", LATITUDES)
@pytest.mark.parametrize("heading", HEADINGS)
def test_ego_gps_ego_round_trip_within_1km(lat0, heading):
    ego = GeoPose(lat=lat0, lon=116.31 if lat0 > 0 else -70.6, alt=43.0, heading_deg=heading)
    rng = np.random.default_rng(int(lat0 * 100 + heading * 10) % 2**32)
    radius = rng.uniform(0.0, 990.0, 40)
    angle = rng.uniform(-math.pi, math.pi, 40)
    points = np.stack([radius * np.cos(angle), radius * np.sin(angle), rng.uniform(-9.0, 50.0, 40)], axis=1)
    lla = []
    for x, y, z in points:
        lat, lon, alt = ego_to_gps(ego, x, y, z)
        lla.append((lat, lon, alt))
        back = gps_to_ego(ego, lat, lon, alt)
        assert np.allclose(back, (x, y, z), atol=0.01), (x, y, z, back)
    many = gps_to_ego_many(ego, np.array(lla))
    assert many.shape == (40, 3)
    assert np.allclose(many, points, atol=0.01)


def test_gps_to_ego_many_shapes_and_default_altitude():
    ego = GeoPose(lat=39.95, lon=116.31, alt=50.0, heading_deg=0.0)
    lat, lon, _ = north_east(ego, 20.0, 0.0)
    two = gps_to_ego_many(ego, np.array([[lat, lon], [ego.lat, ego.lon]]))
    assert two.shape == (2, 3)
    assert np.allclose(two, [[20.0, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=0.01)
    assert gps_to_ego_many(ego, np.zeros((0, 3))).shape == (0, 3)
    # A single GPS point without altitude is at the ego's altitude (on the ground), not at 0 m.
    assert gps_to_ego(ego, lat, lon) == pytest.approx((20.0, 0.0, 0.0), abs=0.01)


def test_enu_ego_helpers_invert_each_other():
    ego = GeoPose(lat=10.0, lon=20.0, heading_deg=123.4)
    for point in [(1.0, 2.0, 3.0), (-500.0, 40.0, -2.0), (0.0, 0.0, 0.0)]:
        assert ego_to_enu(ego, *enu_to_ego(ego, *point)) == pytest.approx(point, abs=1e-9)
        assert enu_to_ego(ego, *ego_to_enu(ego, *point)) == pytest.approx(point, abs=1e-9)


# -------------------- headings


@pytest.mark.parametrize(
    ("heading", "expected"),
    [
        (0.0, (10.0, 0.0)),  # facing north: north is ahead
        (90.0, (0.0, 10.0)),  # facing east: north is on the left
        (180.0, (-10.0, 0.0)),  # facing south: north is behind
        (270.0, (0.0, -10.0)),  # facing west: north is on the right
        (359.9, (10.0 * math.cos(math.radians(0.1)), -10.0 * math.sin(math.radians(0.1)))),
        (0.1, (10.0 * math.cos(math.radians(0.1)), 10.0 * math.sin(math.radians(0.1)))),
        (-90.0, (0.0, -10.0)),  # same as 270
        (450.0, (0.0, 10.0)),  # same as 90
    ],
)
def test_partner_10m_north(heading, expected):
    ego = GeoPose(lat=39.95, lon=116.31, heading_deg=heading)
    lat, lon, alt = north_east(ego, 10.0, 0.0)
    x, y, z = gps_to_ego(ego, lat, lon, alt)
    assert (x, y) == pytest.approx(expected, abs=0.01)
    assert z == pytest.approx(0.0, abs=0.01)
    assert enu_to_ego(ego, 0.0, 10.0) == pytest.approx((*expected, 0.0), abs=1e-9)


def test_partner_east_at_heading_0_is_on_the_right():
    ego = GeoPose(lat=-33.0, lon=151.2, heading_deg=0.0)
    lat, lon, alt = north_east(ego, 0.0, 25.0)
    assert gps_to_ego(ego, lat, lon, alt) == pytest.approx((0.0, -25.0, 0.0), abs=0.01)


def test_up_is_z():
    ego = GeoPose(lat=60.0, lon=10.0, alt=100.0, heading_deg=45.0)
    lat, lon, alt = north_east(ego, 0.0, 0.0, 7.5)
    assert gps_to_ego(ego, lat, lon, alt) == pytest.approx((0.0, 0.0, 7.5), abs=0.01)


@pytest.mark.parametrize(
    ("ego_h", "partner_h", "yaw"),
    [
        (0.0, 0.0, 0.0),
        (0.0, 90.0, -90.0),  # it points east = to our right
        (90.0, 0.0, 90.0),  # we face east, it faces north = to our left
        (0.0, 180.0, 180.0),  # oncoming: +180, never -180
        (180.0, 0.0, 180.0),
        (359.9, 0.1, -0.2),
        (0.1, 359.9, 0.2),
        (350.0, 10.0, -20.0),
        (10.0, 350.0, 20.0),
        (720.0, -90.0, 90.0),
    ],
)
def test_heading_to_ego_yaw_wraps(ego_h, partner_h, yaw):
    got = heading_to_ego_yaw(ego_h, partner_h)
    assert got == pytest.approx(yaw, abs=1e-9)
    assert -180.0 < got <= 180.0
    back = ego_yaw_to_heading(ego_h, got)
    assert 0.0 <= back < 360.0
    assert math.cos(math.radians(back - partner_h)) == pytest.approx(1.0)
    assert back == pytest.approx(partner_h % 360.0, abs=1e-9)


def test_yaw_matches_geometry():
    """The partner's forward vector, turned into the ego frame, points at yaw CCW from ego x."""
    ego = GeoPose(lat=39.95, lon=116.31, heading_deg=92.0)
    for partner_h in (0.0, 45.0, 92.0, 200.0, 359.0):
        h = math.radians(partner_h)
        fx, fy, _ = enu_to_ego(ego, math.sin(h), math.cos(h), 0.0)
        yaw = heading_to_ego_yaw(ego.heading_deg, partner_h)
        assert math.degrees(math.atan2(fy, fx)) == pytest.approx(yaw, abs=1e-9)


# -------------------- partner positions


def test_partner_position_three_kinds_agree():
    ego = GeoPose(lat=39.9571, lon=116.3107, alt=48.0, heading_deg=92.0)
    target = (30.0, -4.0, 0.5)
    lat, lon, alt = ego_to_gps(ego, *target)
    e, n, u = ego_to_enu(ego, *target)
    assert partner_to_ego(ego, {"gps": {"lat": lat, "lon": lon, "alt": alt}}) == pytest.approx(
        target, abs=0.01
    )
    assert partner_to_ego(ego, {"ego": list(target)}) == pytest.approx(target)
    assert partner_to_ego(None, {"ego": [30.0, -4.0]}) == pytest.approx((30.0, -4.0, 0.0))
    assert partner_to_ego(ego, PartnerPosition(enu=[e, n, u])) == pytest.approx(target, abs=1e-9)
    # GPS without altitude: at the ego's altitude.
    x, y, z = partner_to_ego(ego, {"gps": {"lat": lat, "lon": lon}})
    assert (x, y, z) == pytest.approx((30.0, -4.0, 0.0), abs=0.01)
    assert PartnerPosition.parse({"enu": [1, 2]}).kind == "enu"


def test_ego_as_mapping():
    assert partner_to_ego(
        {"lat": 0.0, "lon": 0.0, "heading_deg": 90.0}, {"enu": [0.0, 10.0]}
    ) == pytest.approx((0.0, 10.0, 0.0))


# -------------------- bad input

EGO = GeoPose(lat=39.95, lon=116.31, alt=40.0, heading_deg=10.0)


def _raises(fn, *args, match: str, **kwargs) -> str:
    with pytest.raises(InputError, match=match) as info:
        fn(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message, message
    return message


def test_latitude_out_of_range():
    _raises(gps_to_ego, EGO, 91.0, 116.31, match=r"latitude 91 is outside \[-90, 90\]")
    _raises(partner_to_ego, EGO, {"gps": {"lat": 91.0, "lon": 116.31}}, match=r"gps\.lat = 91.*90")
    _raises(
        gps_to_ego_many, EGO, np.array([[39.95, 116.31, 40.0], [91.0, 0.0, 0.0]]), match=r"row 1: latitude 91"
    )


def test_longitude_out_of_range():
    _raises(gps_to_ego, EGO, 39.95, -181.0, match=r"longitude -181 is outside \[-180, 180\]")
    _raises(partner_to_ego, EGO, {"gps": {"lat": 39.95, "lon": -181.0}}, match=r"gps\.lon = -181")


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_numbers(bad):
    _raises(gps_to_ego, EGO, bad, 116.31, match=r"latitude = (nan|inf|-inf) is not a finite number")
    _raises(gps_to_ego, EGO, 39.95, 116.31, bad, match=r"altitude = .* is not a finite number")
    _raises(ego_to_gps, EGO, 1.0, bad, match=r"^y = .* is not a finite number")
    _raises(heading_to_ego_yaw, bad, 0.0, match=r"ego heading_deg = .* not a finite number")
    _raises(ego_yaw_to_heading, 0.0, bad, match=r"partner yaw_deg = .* not a finite number")
    _raises(partner_to_ego, EGO, {"ego": [1.0, bad]}, match=r"ego\[1\] = .*finite number")
    _raises(partner_to_ego, EGO, {"gps": {"lat": bad, "lon": 1.0}}, match=r"gps\.lat = .*finite number")
    _raises(gps_to_ego_many, EGO, np.array([[39.95, bad, 0.0]]), match=r"row 0: longitude = .* not a finite")
    _raises(
        partner_to_ego, {"lat": 1.0, "lon": bad}, {"enu": [1, 2]}, match=r"ego pose: lon = .*finite number"
    )


def test_partner_too_far():
    lat, lon, alt = north_east(EGO, 1500.0, 0.0, 0.0)
    message = _raises(gps_to_ego, EGO, lat, lon, alt, match=r"^partner is 1500 m away")
    assert "more than 1000 m is outside any camera's range" in message
    assert "lat/lon swapped?" in message
    _raises(partner_to_ego, EGO, {"gps": {"lat": lat, "lon": lon}}, match=r"partner is 1500 m away")
    _raises(partner_to_ego, None, {"ego": [1200.0, 500.0]}, match=r"partner is 1300 m away")
    _raises(ego_to_gps, EGO, 0.0, 1001.0, match=r"partner is 1001 m away")
    _raises(
        gps_to_ego_many, EGO, np.array([[EGO.lat, EGO.lon], [lat, lon]]), match=r"partner 1 is 1500 m away"
    )
    # 0.02 degrees of longitude at 39.95 N is about 1.71 km.
    _raises(gps_to_ego, EGO, 39.95, 116.33, match=r"partner is 17[01][0-9] m away")
    # Opting out of the range check.
    x, y, _ = gps_to_ego(EGO, lat, lon, alt, check_range=False)
    assert math.hypot(x, y) == pytest.approx(1500.0, abs=0.01)
    assert MAX_PARTNER_RANGE_M == 1000.0


def test_partner_below_ground():
    lat, lon, alt = north_east(EGO, 30.0, 0.0, -20.0)
    message = _raises(gps_to_ego, EGO, lat, lon, alt, match=r"^partner is 20 m below the ground")
    assert "z = -20.0" in message
    _raises(partner_to_ego, None, {"ego": [5.0, 0.0, -20.0]}, match=r"20 m below the ground")
    _raises(partner_to_ego, EGO, {"enu": [5.0, 0.0, -10.5]}, match=r"below the ground")
    # GPS altitude 0 while the ego is at 40 m: refused, with a hint on the altitude.
    _raises(gps_to_ego, EGO, lat, lon, 0.0, match=r"40 m below.*check the altitude")
    assert partner_to_ego(None, {"ego": [5.0, 0.0, -MAX_BELOW_GROUND_M]})[2] == -10.0


def test_gps_and_enu_need_the_ego_pose():
    _raises(
        partner_to_ego,
        None,
        {"gps": {"lat": 39.95, "lon": 116.31}},
        match=r"given as 'gps' needs the ego's GPS pose",
    )
    _raises(partner_to_ego, None, {"enu": [1.0, 2.0]}, match=r"given as 'enu' needs the ego's GPS pose")


def test_two_kinds_or_none():
    _raises(
        partner_to_ego,
        EGO,
        {"gps": {"lat": 39.95, "lon": 116.31}, "ego": [1.0, 2.0]},
        match=r"^partner position: give exactly one of 'gps', 'ego', 'enu'; got 'gps' and 'ego'$",
    )
    _raises(partner_to_ego, EGO, {}, match=r"^partner position: give one of 'gps'.*got none$")
    _raises(PartnerPosition.parse, {"ego": None, "enu": None}, match=r"got none")
    _raises(PartnerPosition.parse, {"ego": [1.0]}, match=r"^partner position: ego = \[1\.0\]: .*at least 2")
    _raises(PartnerPosition.parse, {"pos": [1.0, 2.0]}, match=r"pos = .*[Ee]xtra")
    _raises(PartnerPosition.parse, [1.0, 2.0], match=r"must be a mapping")
    _raises(partner_to_ego, EGO, {"gps": {"lon": 116.31}}, match=r"gps\.lat: Field required")


def test_refusal_changes_nothing():
    ego = GeoPose(lat=39.95, lon=116.31, alt=40.0, heading_deg=10.0)
    before = ego.model_dump()
    position = {"gps": {"lat": 91.0, "lon": 0.0}}
    with pytest.raises(InputError):
        partner_to_ego(ego, position)
    assert ego.model_dump() == before
    assert position == {"gps": {"lat": 91.0, "lon": 0.0}}
    points = np.array([[39.95, 116.31, 40.0], [91.0, 0.0, 0.0]])
    copy = points.copy()
    with pytest.raises(InputError):
        gps_to_ego_many(ego, points)
    assert np.array_equal(points, copy)
    # And a good call afterwards still works the same.
    assert partner_to_ego(ego, {"ego": [1.0, 2.0]}) == (1.0, 2.0, 0.0)


def test_input_error_is_a_value_error_with_exit_code_2():
    with pytest.raises(ValueError) as info:
        gps_to_ego(EGO, 91.0, 0.0)
    assert isinstance(info.value, InputError)
    assert info.value.exit_code == 2


@pytest.mark.parametrize(
    ("a", "b", "apart"),
    [(10, 350, 20), (180, -180, 0), (0, 180, 180), (-170, 170, 20), (720, 0, 0), (90, -90, 180)],
)
def test_degrees_apart_is_the_smaller_angle_between_two_directions(a, b, apart):
    assert degrees_apart(a, b) == pytest.approx(apart)
    assert degrees_apart(b, a) == pytest.approx(apart)


def test_wrap_deg_180_keeps_180_and_never_gives_minus_180():
    assert [wrap_deg_180(a) for a in (180, -180, 540, -540, 0, -0.0, 190)] == [180, 180, 180, 180, 0, 0, -170]


@pytest.mark.parametrize(
    ("a", "b", "yaw"),
    [((0, 0), (10, 0), 0), ((0, 0), (0, 5), 90), ((10, 0), (0, 0), 180), ((3, 4), (3, -1), -90)],
)
def test_bearing_deg_points_from_one_ground_point_to_another(a, b, yaw):
    assert bearing_deg(a, b) == pytest.approx(yaw)

"""Geodesy of the ego vehicle and its partners: WGS84 <-> local ENU <-> ego frame.

Frames (the project's conventions, see ``design/ARCHITECTURE.md``):

- **WGS84**: latitude / longitude in degrees, altitude in metres above the ellipsoid.
- **ENU**: local east, north, up (metres) on the tangent plane at the ego's ``GeoPose``
  (``pymap3d.geodetic2enu`` / ``enu2geodetic``; the origin is the ego's lat/lon/alt).
- **Ego frame**: x forward, y left, z up (metres), origin at the ego reference point on the ground.
  The ego is taken as level (no pitch or roll), so the ego frame is the ENU frame turned about
  the up axis by the heading: at heading ``h`` (degrees clockwise from north) the forward vector
  is ``(east, north) = (sin h, cos h)`` and the left vector is ``(-cos h, sin h)``.
- **Yaw in the ego frame**: counter-clockwise from ego x, ``yaw = ego_heading - partner_heading``
  wrapped to (-180, 180]; headings come back wrapped to [0, 360).

Every function here is pure. Bad input raises :class:`chatstitch.errors.InputError` with a
one-line message that names the field and the value; pydantic's ``ValidationError`` from the
models is turned into ``InputError`` by the ``parse`` class methods and by every function that
accepts a plain mapping.

A partner must be within :data:`MAX_PARTNER_RANGE_M` (horizontal distance from the ego origin)
and not more than :data:`MAX_BELOW_GROUND_M` below the ego's ground plane (``z >= -10``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pymap3d
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from chatstitch.errors import InputError, _short, validation_message

MAX_PARTNER_RANGE_M = 1000.0
"""A partner farther than this (horizontal distance, metres) is refused as a likely typo."""

MAX_BELOW_GROUND_M = 10.0
"""A partner lower than ``z = -MAX_BELOW_GROUND_M`` (metres, ego frame) is refused."""

POSITION_KINDS = ("gps", "ego", "enu")


class GeoPose(BaseModel):
    """A WGS84 position with a heading in degrees clockwise from north."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    lat: float = Field(ge=-90.0, le=90.0, description="latitude, degrees")
    lon: float = Field(ge=-180.0, le=180.0, description="longitude, degrees")
    alt: float = Field(default=0.0, description="altitude above the WGS84 ellipsoid, metres")
    heading_deg: float = Field(default=0.0, description="heading, degrees clockwise from north")


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _finite(name: str, value: Any) -> float:
    """``value`` as a float, or an ``InputError`` naming ``name`` when it is not a finite number."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {_short(value)} is not a number") from None
    if not math.isfinite(number):
        raise InputError(f"{name} = {_short(number)} is not a finite number")
    return number


def _check_lat_lon(lat: Any, lon: Any, prefix: str = "") -> tuple[float, float]:
    lat_f = _finite(f"{prefix}latitude", lat)
    lon_f = _finite(f"{prefix}longitude", lon)
    if not -90.0 <= lat_f <= 90.0:
        raise InputError(f"{prefix}latitude {lat_f:g} is outside [-90, 90] degrees (lat/lon swapped?)")
    if not -180.0 <= lon_f <= 180.0:
        raise InputError(f"{prefix}longitude {lon_f:g} is outside [-180, 180] degrees")
    return lat_f, lon_f


def as_geopose(ego: GeoPose | Mapping[str, Any] | None, what: str = "ego pose") -> GeoPose:
    """``ego`` as a checked :class:`GeoPose` (a mapping is validated; errors become ``InputError``)."""
    if ego is None:
        raise InputError(
            f"{what} is missing: give the ego's GPS position and heading (lat, lon, heading_deg)"
        )
    if isinstance(ego, GeoPose):
        # Re-check: a GeoPose built with model_construct or mutated after creation skips validation.
        _check_lat_lon(ego.lat, ego.lon, prefix="ego ")
        _finite("ego alt", ego.alt)
        _finite("ego heading_deg", ego.heading_deg)
        return ego
    if not isinstance(ego, Mapping):
        raise InputError(
            f"{what} must be a GeoPose or a mapping with lat, lon, alt?, heading_deg?; got {_short(ego)}"
        )
    try:
        return GeoPose.model_validate(dict(ego))
    except ValidationError as exc:
        raise InputError(validation_message(exc, what)) from None


def check_partner_ego(x: float, y: float, z: float, name: str = "partner") -> None:
    """Refuse an ego-frame point that cannot be a partner seen by our cameras.

    Raises ``InputError`` when the horizontal distance ``hypot(x, y)`` exceeds
    :data:`MAX_PARTNER_RANGE_M` or when ``z < -MAX_BELOW_GROUND_M``.
    """
    distance = math.hypot(x, y)
    if distance > MAX_PARTNER_RANGE_M:
        raise InputError(
            f"{name} is {distance:.0f} m away; more than {MAX_PARTNER_RANGE_M:.0f} m is outside any "
            "camera's range — check the coordinates (lat/lon swapped?)"
        )
    if z < -MAX_BELOW_GROUND_M:
        raise InputError(
            f"{name} is {-z:.0f} m below the ground (z = {z:.1f} m); more than {MAX_BELOW_GROUND_M:.0f} m "
            "below is refused — check the altitude (ellipsoid height, same datum as the ego?)"
        )


# --------------------------------------------------------------------------------------------
# Headings and yaw
# --------------------------------------------------------------------------------------------


def wrap_deg_180(angle_deg: float) -> float:
    """``angle_deg`` wrapped to (-180, 180]."""
    wrapped = math.fmod(angle_deg, 360.0)
    if wrapped <= -180.0:
        wrapped += 360.0
    elif wrapped > 180.0:
        wrapped -= 360.0
    return wrapped + 0.0  # no -0.0


def degrees_apart(a_deg: float, b_deg: float) -> float:
    """How many degrees apart two directions are, 0 to 180."""
    return abs(wrap_deg_180(a_deg - b_deg))


def bearing_deg(from_xy: Sequence[float], to_xy: Sequence[float]) -> float:
    """The yaw (degrees, counter-clockwise from our heading, in the ego frame: x ahead, y left) that
    points from ground point ``from_xy`` to ``to_xy``; towards our car when ``to_xy`` is (0, 0)."""
    return math.degrees(math.atan2(to_xy[1] - from_xy[1], to_xy[0] - from_xy[0]))


def wrap_deg_360(angle_deg: float) -> float:
    """``angle_deg`` wrapped to [0, 360)."""
    wrapped = math.fmod(angle_deg, 360.0)
    if wrapped < 0.0:
        wrapped += 360.0
    if wrapped >= 360.0:  # fmod of a tiny negative number + 360 can round to 360
        wrapped = 0.0
    return wrapped + 0.0


def heading_to_ego_yaw(ego_heading_deg: float, partner_heading_deg: float) -> float:
    """A partner's heading (degrees clockwise from north) as a yaw in the ego frame.

    The yaw is counter-clockwise from ego x (forward), looking down from z, in (-180, 180]:
    ``yaw = ego_heading - partner_heading``. Same heading -> 0; a partner heading 90 degrees
    clockwise of us (it points to our right) -> -90.
    """
    ego_h = _finite("ego heading_deg", ego_heading_deg)
    partner_h = _finite("partner heading_deg", partner_heading_deg)
    return wrap_deg_180(ego_h - partner_h)


def ego_yaw_to_heading(ego_heading_deg: float, partner_yaw_deg: float) -> float:
    """Inverse of :func:`heading_to_ego_yaw`: the partner's heading in [0, 360) degrees from north."""
    ego_h = _finite("ego heading_deg", ego_heading_deg)
    yaw = _finite("partner yaw_deg", partner_yaw_deg)
    return wrap_deg_360(ego_h - yaw)


# --------------------------------------------------------------------------------------------
# ENU <-> ego
# --------------------------------------------------------------------------------------------


def _heading_rad(ego: GeoPose) -> float:
    return math.radians(ego.heading_deg)


def enu_to_ego_many(heading_deg: float, enu: np.ndarray) -> np.ndarray:
    """(N, 3) ENU offsets (metres, from the ego origin) -> (N, 3) ego-frame points.

    ``x = e sin h + n cos h``, ``y = -e cos h + n sin h``, ``z = u``.
    """
    h = math.radians(_finite("ego heading_deg", heading_deg))
    s, c = math.sin(h), math.cos(h)
    enu = np.asarray(enu, dtype=np.float64).reshape(-1, 3)
    e, n, u = enu[:, 0], enu[:, 1], enu[:, 2]
    return np.stack([e * s + n * c, -e * c + n * s, u], axis=1)


def ego_to_enu_many(heading_deg: float, xyz: np.ndarray) -> np.ndarray:
    """(N, 3) ego-frame points -> (N, 3) ENU offsets; inverse of :func:`enu_to_ego_many`.

    ``e = x sin h - y cos h``, ``n = x cos h + y sin h``, ``u = z``.
    """
    h = math.radians(_finite("ego heading_deg", heading_deg))
    s, c = math.sin(h), math.cos(h)
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    return np.stack([x * s - y * c, x * c + y * s, z], axis=1)


def enu_to_ego(
    ego: GeoPose | Mapping[str, Any], e: float, n: float, u: float = 0.0
) -> tuple[float, float, float]:
    """One ENU offset (metres east, north, up of the ego origin) -> ego-frame ``(x, y, z)``.

    Only the ego's heading matters (ENU is already centred on the ego). No range check.
    """
    ego = as_geopose(ego)
    point = [_finite("east", e), _finite("north", n), _finite("up", u)]
    x, y, z = enu_to_ego_many(ego.heading_deg, np.array([point]))[0]
    return float(x), float(y), float(z)


def ego_to_enu(
    ego: GeoPose | Mapping[str, Any], x: float, y: float, z: float = 0.0
) -> tuple[float, float, float]:
    """One ego-frame point -> ENU ``(e, n, u)`` offset from the ego origin. No range check."""
    ego = as_geopose(ego)
    point = [_finite("x", x), _finite("y", y), _finite("z", z)]
    e, n, u = ego_to_enu_many(ego.heading_deg, np.array([point]))[0]
    return float(e), float(n), float(u)


# --------------------------------------------------------------------------------------------
# WGS84 <-> ego
# --------------------------------------------------------------------------------------------


def gps_to_ego(
    ego: GeoPose | Mapping[str, Any],
    lat: float,
    lon: float,
    alt: float | None = None,
    *,
    check_range: bool = True,
) -> tuple[float, float, float]:
    """A WGS84 point -> ego frame ``(x, y, z)`` metres (x forward, y left, z up).

    ``alt`` is metres above the WGS84 ellipsoid, like ``GeoPose.alt``; ``None`` (the default) means
    "at the ego's altitude", for partners given by lat/lon only (a fixed ``0.0`` would put a partner
    of an ego at, say, 45 m altitude 45 m below the ground, and it would be refused).
    With ``check_range`` (default) a point farther than :data:`MAX_PARTNER_RANGE_M` horizontally
    or lower than ``-MAX_BELOW_GROUND_M`` raises ``InputError`` (see :func:`check_partner_ego`).
    """
    ego = as_geopose(ego)
    lat_f, lon_f = _check_lat_lon(lat, lon)
    alt_f = ego.alt if alt is None else _finite("altitude", alt)
    e, n, u = pymap3d.geodetic2enu(lat_f, lon_f, alt_f, ego.lat, ego.lon, ego.alt)
    x, y, z = enu_to_ego_many(ego.heading_deg, np.array([[e, n, u]], dtype=np.float64))[0]
    if check_range:
        check_partner_ego(float(x), float(y), float(z))
    return float(x), float(y), float(z)


def gps_to_ego_many(
    ego: GeoPose | Mapping[str, Any], latlonalt: np.ndarray, *, check_range: bool = True
) -> np.ndarray:
    """(N, 3) ``[lat, lon, alt]`` rows (or (N, 2) ``[lat, lon]``, at the ego's altitude) -> (N, 3) ego frame.

    Vectorised :func:`gps_to_ego`; the same checks apply, and an error names the row index.
    """
    ego = as_geopose(ego)
    try:
        arr = np.asarray(latlonalt, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("latlonalt must be an (N, 3) array of numbers [lat, lon, alt]") from None
    if arr.ndim == 1 and arr.shape[0] in (2, 3):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise InputError(
            f"latlonalt must be an (N, 3) array [lat, lon, alt] or (N, 2); got shape {arr.shape}"
        )
    if arr.shape[1] == 2:
        arr = np.concatenate([arr, np.full((arr.shape[0], 1), ego.alt)], axis=1)
    bad = ~np.isfinite(arr)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        name = ("latitude", "longitude", "altitude")[col]
        raise InputError(f"row {row}: {name} = {arr[row, col]:g} is not a finite number")
    for row in range(arr.shape[0]):
        if not (-90.0 <= arr[row, 0] <= 90.0 and -180.0 <= arr[row, 1] <= 180.0):
            _check_lat_lon(arr[row, 0], arr[row, 1], prefix=f"row {row}: ")
    e, n, u = pymap3d.geodetic2enu(arr[:, 0], arr[:, 1], arr[:, 2], ego.lat, ego.lon, ego.alt)
    enu = np.stack([np.asarray(e, np.float64), np.asarray(n, np.float64), np.asarray(u, np.float64)], axis=1)
    xyz = enu_to_ego_many(ego.heading_deg, enu.reshape(-1, 3))
    if check_range:
        for row, (x, y, z) in enumerate(xyz):
            check_partner_ego(float(x), float(y), float(z), name=f"partner {row}")
    return xyz


def ego_to_gps(
    ego: GeoPose | Mapping[str, Any], x: float, y: float, z: float = 0.0, *, check_range: bool = True
) -> tuple[float, float, float]:
    """An ego-frame point -> WGS84 ``(lat, lon, alt)`` (degrees, degrees, metres above the ellipsoid).

    Inverse of :func:`gps_to_ego` (exact to well under a millimetre within 1 km). With
    ``check_range`` the point must pass :func:`check_partner_ego`.
    """
    ego = as_geopose(ego)
    xf, yf, zf = _finite("x", x), _finite("y", y), _finite("z", z)
    if check_range:
        check_partner_ego(xf, yf, zf)
    e, n, u = ego_to_enu_many(ego.heading_deg, np.array([[xf, yf, zf]]))[0]
    lat, lon, alt = pymap3d.enu2geodetic(float(e), float(n), float(u), ego.lat, ego.lon, ego.alt)
    return float(lat), float(lon), float(alt)


# --------------------------------------------------------------------------------------------
# Partner position as the user (or an LLM tool call) gives it
# --------------------------------------------------------------------------------------------


class GpsPoint(BaseModel):
    """A WGS84 point; ``alt`` omitted means "at the ego's altitude"."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    lat: float = Field(ge=-90.0, le=90.0, description="latitude, degrees")
    lon: float = Field(ge=-180.0, le=180.0, description="longitude, degrees")
    alt: float | None = Field(
        default=None, description="metres above the WGS84 ellipsoid; None = ego's altitude"
    )


Vec23 = list[float]


class PartnerPosition(BaseModel):
    """Where a partner is, given in exactly one of three ways.

    - ``{"gps": {"lat": ..., "lon": ..., "alt"?: ...}}``: WGS84 (needs the ego's ``GeoPose``);
    - ``{"ego": [x, y, z?]}``: metres in the ego frame (x forward, y left, z up);
    - ``{"enu": [e, n, u?]}``: metres east / north / up of the ego origin (needs the ego's heading).

    A missing third coordinate is 0 (on the ego's ground plane). Build it from user data with
    :meth:`parse`, which raises ``InputError``; the plain constructor raises pydantic's error.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    gps: GpsPoint | None = None
    ego: Vec23 | None = Field(
        default=None, min_length=2, max_length=3, description="[x, y, z?] metres, ego frame"
    )
    enu: Vec23 | None = Field(default=None, min_length=2, max_length=3, description="[e, n, u?] metres")

    @model_validator(mode="after")
    def _exactly_one(self) -> PartnerPosition:
        given = [kind for kind in POSITION_KINDS if getattr(self, kind) is not None]
        if not given:
            raise ValueError(
                "partner position: give one of 'gps' {lat, lon, alt?}, 'ego' [x, y, z?] or "
                "'enu' [e, n, u?]; got none"
            )
        if len(given) > 1:
            raise ValueError(
                "partner position: give exactly one of 'gps', 'ego', 'enu'; got "
                + " and ".join(repr(k) for k in given)
            )
        return self

    @property
    def kind(self) -> str:
        """Which of ``"gps"``, ``"ego"``, ``"enu"`` was given."""
        return next(kind for kind in POSITION_KINDS if getattr(self, kind) is not None)

    @classmethod
    def parse(cls, data: PartnerPosition | Mapping[str, Any]) -> PartnerPosition:
        """``data`` as a ``PartnerPosition``; any validation failure is a one-line ``InputError``."""
        if isinstance(data, cls):
            return data
        if not isinstance(data, Mapping):
            raise InputError(
                "partner position must be a mapping: {'gps': {lat, lon}}, {'ego': [x, y]} or "
                f"{{'enu': [e, n]}}; got {_short(data)}"
            )
        try:
            return cls.model_validate(dict(data))
        except ValidationError as exc:
            message = validation_message(exc, "partner position")
            raise InputError(
                message.replace("partner position: partner position: ", "partner position: ")
            ) from None


def _pad3(values: Sequence[float], kind: str) -> tuple[float, float, float]:
    names = {"ego": ("x", "y", "z"), "enu": ("e", "n", "u")}[kind]
    padded = list(values) + [0.0] * (3 - len(values))
    return tuple(_finite(f"{kind}.{name}", v) for name, v in zip(names, padded, strict=True))  # type: ignore[return-value]


def partner_to_ego(
    ego: GeoPose | Mapping[str, Any] | None, position: PartnerPosition | Mapping[str, Any]
) -> tuple[float, float, float]:
    """A partner's position (any of the three kinds) -> ego-frame ``(x, y, z)`` metres.

    ``gps`` and ``enu`` need the ego's ``GeoPose`` (``ego=None`` then raises ``InputError``);
    ``ego`` does not. The result always passes :func:`check_partner_ego` (else ``InputError``).
    """
    position = PartnerPosition.parse(position)
    kind = position.kind
    if kind == "ego":
        x, y, z = _pad3(position.ego, "ego")  # type: ignore[arg-type]
    else:
        if ego is None:
            raise InputError(
                f"partner position given as '{kind}' needs the ego's GPS pose (lat, lon, heading_deg), "
                "which is not known; give the ego pose or the partner in ego metres ('ego': [x, y, z])"
            )
        pose = as_geopose(ego)
        if kind == "enu":
            x, y, z = enu_to_ego_many(pose.heading_deg, np.array([_pad3(position.enu, "enu")]))[0]  # type: ignore[arg-type]
        else:
            gps = position.gps
            assert gps is not None
            x, y, z = gps_to_ego(pose, gps.lat, gps.lon, gps.alt, check_range=False)
    x, y, z = float(x), float(y), float(z)
    check_partner_ego(x, y, z)
    return x, y, z

"""The render view of a partner's 3D asset: from where must the asset be rendered so that it looks
the way the partner is seen from our camera?

Frames:

- **Ego frame**: x forward, y left, z up, metres (see :mod:`chatstitch.tools.pose`).
- **Partner frame** ("canonical" frame of a vehicle): x = the partner's forward, y = its left,
  z = up, origin at the partner's centre (``partner_center``); it is the ego frame turned by the
  partner's ego-frame yaw ``partner_yaw_deg`` (counter-clockwise from ego x) about z. Partners
  are taken as level (no pitch or roll).
- **Asset frame**: the mesh's own axes, as the asset bank declares them in an
  :class:`AssetFrame` (which signed axis points to the vehicle's front, which one up; left is
  ``up x forward``; the frame is right-handed). The renderer must place the asset so that its
  origin is the same point of the vehicle as ``partner_center`` (normally the centre of its 3D
  box; pass the partner's ground point instead if the asset origin is on its floor).

A :class:`View` is an orbit camera around the asset origin: ``azimuth_deg`` is measured about
the asset's up axis, counter-clockwise looking down from up, starting at its forward axis;
``elevation_deg`` is the angle above the asset's horizontal plane (the plane spanned by forward
and left); ``distance_m`` is the distance from the origin. The camera centre in the asset frame is

    ``c = d * (cos(el) cos(az) * forward + cos(el) sin(az) * left + sin(el) * up)``

so azimuth 0 sees the front, 90 the left side, 180 the back, -90 the right side. The numbers of
a View do not depend on the asset's axes; :func:`view_camera_pose` uses the frame to place the camera.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from chatstitch.errors import InputError, validation_message
from chatstitch.tools.pose import wrap_deg_180

Axis = Literal["+x", "-x", "+y", "-y", "+z", "-z"]

DEFAULT_CAMERA_POSITION = (0.0, 0.0, 1.6)
"""Ego-frame centre of "our camera" when none is given: 1.6 m above the ego origin."""

CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
"""``T_gl = T_cv @ CV_TO_GL`` (and back): flips the camera's y and z axes."""

_MIN_DISTANCE_M = 1e-6


def axis_vector(axis: str) -> np.ndarray:
    """``"+x"`` ... ``"-z"`` -> the (3,) unit vector."""
    if axis not in ("+x", "-x", "+y", "-y", "+z", "-z"):
        raise InputError(f"axis {axis!r} must be one of '+x', '-x', '+y', '-y', '+z', '-z'")
    vec = np.zeros(3)
    vec["xyz".index(axis[1])] = 1.0 if axis[0] == "+" else -1.0
    return vec


class AssetFrame(BaseModel):
    """An asset's own axis convention: which signed axis is the vehicle's front and which is up.

    Default: forward ``+x``, up ``+z`` (like the ego frame). glTF cars are often forward ``-z``
    (or ``+z``), up ``+y``. The two axes must be perpendicular; left is ``up x forward``.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    forward_axis: Axis = Field(default="+x", description="asset axis pointing to the vehicle's front")
    up_axis: Axis = Field(default="+z", description="asset axis pointing up")

    @model_validator(mode="after")
    def _perpendicular(self) -> AssetFrame:
        if self.forward_axis[1] == self.up_axis[1]:
            raise ValueError(
                f"asset frame: forward_axis {self.forward_axis!r} and up_axis {self.up_axis!r} "
                "must be perpendicular (different axes)"
            )
        return self

    @property
    def forward(self) -> np.ndarray:
        """(3,) the vehicle's forward direction in asset coordinates."""
        return axis_vector(self.forward_axis)

    @property
    def up(self) -> np.ndarray:
        """(3,) the up direction in asset coordinates."""
        return axis_vector(self.up_axis)

    @property
    def left(self) -> np.ndarray:
        """(3,) the vehicle's left direction in asset coordinates (``up x forward``)."""
        return np.cross(self.up, self.forward)

    def asset_from_partner(self) -> np.ndarray:
        """(3, 3) rotation taking partner-frame vectors (x fwd, y left, z up) to asset coordinates.

        Its columns are ``forward``, ``left``, ``up``; its transpose goes the other way.
        """
        return np.stack([self.forward, self.left, self.up], axis=1)

    @classmethod
    def parse(cls, data: AssetFrame | Mapping[str, Any] | None) -> AssetFrame:
        """``data`` as an ``AssetFrame`` (``None`` -> default); failures are one-line ``InputError``."""
        if data is None:
            return cls()
        if isinstance(data, cls):
            return data
        if not isinstance(data, Mapping):
            raise InputError(f"asset frame must be a mapping with forward_axis, up_axis; got {data!r}")
        try:
            return cls.model_validate(dict(data))
        except ValidationError as exc:
            message = validation_message(exc, "asset frame")
            raise InputError(message.replace("asset frame: asset frame: ", "asset frame: ")) from None


class View(BaseModel):
    """An orbit camera around the asset origin (see the module docstring for the exact definition).

    ``azimuth_deg`` counter-clockwise about up from the asset's forward axis (0 front, 90 left side,
    180 back); ``elevation_deg`` above the asset's horizontal plane, in [-90, 90]; ``distance_m``
    from the asset origin, > 0; ``roll_deg`` turns the camera about its viewing axis (positive =
    counter-clockwise as seen from behind the camera, so the image content turns clockwise).
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    azimuth_deg: float = Field(description="degrees, CCW about the asset's up axis from its forward axis")
    elevation_deg: float = Field(ge=-90.0, le=90.0, description="degrees above the asset's horizontal plane")
    distance_m: float = Field(gt=0.0, description="camera distance from the asset origin, metres")
    roll_deg: float = Field(default=0.0, description="degrees about the viewing axis")

    @classmethod
    def parse(cls, data: View | Mapping[str, Any]) -> View:
        """``data`` as a ``View``; failures are one-line ``InputError``."""
        if isinstance(data, cls):
            return data
        if not isinstance(data, Mapping):
            raise InputError(
                f"view must be a mapping with azimuth_deg, elevation_deg, distance_m; got {data!r}"
            )
        try:
            return cls.model_validate(dict(data))
        except ValidationError as exc:
            raise InputError(validation_message(exc, "view")) from None


def _vec3(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be 3 numbers [x, y, z] (ego frame, metres); got {value!r}") from None
    if arr.shape != (3,):
        raise InputError(f"{name} must be 3 numbers [x, y, z] (ego frame, metres); got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} = {arr.tolist()} has a value that is not a finite number")
    return arr


def _finite(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(number):
        raise InputError(f"{name} = {number} is not a finite number")
    return number


def _rot_z(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def asset_pose_in_ego(
    partner_center: Any, partner_yaw_deg: float, frame: AssetFrame | Mapping[str, Any] | None = None
) -> np.ndarray:
    """(4, 4) asset -> ego transform of a partner's asset placed at its true pose.

    ``p_ego = T[:3, :3] @ p_asset + T[:3, 3]``: the asset's forward axis maps to the partner's
    forward (ego yaw ``partner_yaw_deg``, CCW from ego x), its up axis to ego z, its origin to
    ``partner_center`` ((3,) ego frame).
    """
    center = _vec3("partner_center", partner_center)
    yaw = _finite("partner_yaw_deg", partner_yaw_deg)
    asset_frame = AssetFrame.parse(frame)
    pose = np.eye(4)
    pose[:3, :3] = _rot_z(yaw) @ asset_frame.asset_from_partner().T
    pose[:3, 3] = center
    return pose


def asset_view(
    ego_camera_position: Any = None,
    partner_center: Any = (0.0, 0.0, 0.0),
    partner_yaw_deg: float = 0.0,
    frame: AssetFrame | Mapping[str, Any] | None = None,
) -> View:
    """The orbit :class:`View` of the asset that reproduces how our camera sees the partner.

    Inputs (ego frame, metres): ``ego_camera_position`` (3,) our camera centre (default
    :data:`DEFAULT_CAMERA_POSITION`, 1.6 m above the ego origin); ``partner_center`` (3,) the
    partner's point that the asset origin stands for; ``partner_yaw_deg`` the partner's yaw, CCW
    from ego x (:func:`chatstitch.tools.pose.heading_to_ego_yaw`).

    With ``d`` the vector from the partner's centre to our camera, expressed in the partner
    frame (x its forward, y its left, z up):
    ``azimuth = atan2(d_y, d_x)`` in (-180, 180] (0: our camera is in front of it, we see its
    front; 90: we see its left side; 180: we see its back);
    ``elevation = atan2(d_z, hypot(d_x, d_y))`` (positive when our camera is above its centre);
    ``distance = |d|``; ``roll = 0`` (partners and our camera are taken as level). The angles are
    the same in any asset frame; ``frame`` is only validated here and used by
    :func:`view_camera_pose`.
    """
    camera = _vec3(
        "ego_camera_position", DEFAULT_CAMERA_POSITION if ego_camera_position is None else ego_camera_position
    )
    center = _vec3("partner_center", partner_center)
    yaw = _finite("partner_yaw_deg", partner_yaw_deg)
    AssetFrame.parse(frame)
    d = _rot_z(-yaw) @ (camera - center)
    distance = float(np.linalg.norm(d))
    if distance < _MIN_DISTANCE_M:
        raise InputError(
            f"partner_center {center.tolist()} is at our camera's centre {camera.tolist()}; "
            "a partner must be some distance away from the camera"
        )
    azimuth = wrap_deg_180(math.degrees(math.atan2(d[1], d[0])))
    elevation = math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
    return View(azimuth_deg=azimuth, elevation_deg=elevation, distance_m=distance, roll_deg=0.0)


def camera_position_in_asset(
    view: View | Mapping[str, Any], frame: AssetFrame | Mapping[str, Any] | None = None
) -> np.ndarray:
    """(3,) the view's camera centre in asset coordinates (formula in the module docstring)."""
    v = View.parse(view)
    asset_frame = AssetFrame.parse(frame)
    az, el = math.radians(v.azimuth_deg), math.radians(v.elevation_deg)
    direction = (
        math.cos(el) * math.cos(az) * asset_frame.forward
        + math.cos(el) * math.sin(az) * asset_frame.left
        + math.sin(el) * asset_frame.up
    )
    return v.distance_m * direction


def view_camera_pose(
    view: View | Mapping[str, Any], frame: AssetFrame | Mapping[str, Any] | None = None
) -> np.ndarray:
    """(4, 4) OpenGL camera -> asset pose (camera x right, y up, looking down -z), as pyrender wants.

    The camera sits at :func:`camera_position_in_asset`, looks at the asset origin and keeps the
    asset's up axis up: columns of the rotation are, in asset coordinates,
    ``right = cos(az) * left - sin(az) * forward`` (horizontal; also defined straight above or
    below), ``back = c / |c|`` (camera +z, away from the origin) and ``up = back x right``; then
    ``roll_deg`` turns the camera about its own z axis: ``pose[:3, :3] = R_lookat @ Rz(roll)``.
    ``p_asset = pose[:3, :3] @ p_cam + pose[:3, 3]``.
    """
    v = View.parse(view)
    if not v.distance_m > 0.0:  # a View built with model_construct skips its own check
        raise InputError(f"view distance_m = {v.distance_m} must be greater than 0")
    asset_frame = AssetFrame.parse(frame)
    position = camera_position_in_asset(v, asset_frame)
    az = math.radians(v.azimuth_deg)
    right = math.cos(az) * asset_frame.left - math.sin(az) * asset_frame.forward
    back = position / np.linalg.norm(position)
    up = np.cross(back, right)
    rotation = np.stack([right, up, back], axis=1) @ _rot_z(v.roll_deg)
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = position
    return pose


def view_camera_pose_cv(
    view: View | Mapping[str, Any], frame: AssetFrame | Mapping[str, Any] | None = None
) -> np.ndarray:
    """(4, 4) OpenCV camera -> asset pose (x right, y down, z forward).

    Equal to ``view_camera_pose(view, frame) @ CV_TO_GL``.
    """
    return view_camera_pose(view, frame) @ CV_TO_GL

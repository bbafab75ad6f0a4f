"""A synthetic surround world: a textured street rendered offscreen from a ring of cameras on an ego car.

``generate(SynthConfig(...), out_dir)`` builds a street (ground with lane markings, sidewalks,
photo-textured buildings 10..95 m away, parked and moving box cars, one partner car hidden behind a
building), renders it with pyrender from N cameras on the ego's body perimeter, and writes a rig with
exact intrinsics and extrinsics plus the ground truth:

```
out_dir/
  rig.json                    Rig (stitching/rig.py): K, cam2ego, order, closed, ego GeoPose
  images/NN_<name>.png        RGB render (cv2.imread gives the right colours)
  depth/NN_<name>.npy         float32 (H, W): metres along the camera z axis; 0 where nothing was hit (sky)
  seg/NN_<name>.png           uint16 (H, W) instance codes: 0 sky, 1 ground, 100 + car id, 1000 + building id
  scene.json                  ego, cameras, cars (size, pose, GPS, visibility), buildings, config
  sequence/sequence.json      when n_frames > 0: per frame timestamp, ego GeoPose, partner GPS + visibility
  sequence/frames/FFFF/       per frame: rig.json and NN_<name>.png
```

Frames: ego frame x forward, y left, z up (metres), ground at z = 0, origin at the middle of the ego's
body on the ground. The world frame is the ego frame at frame 0 (the street runs along x). Yaw is
counter-clockwise from x; heading is clockwise from north. Camera frame is OpenCV's. NN is the camera's
index left to right (yaw decreasing).

Everything random comes from one ``numpy.random.Generator(seed)``: the same config gives byte-identical
PNGs on the same machine.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pymap3d
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from chatstitch.errors import InputError
from chatstitch.rendering.offscreen import cv_pose_to_gl, get_renderer, intrinsics_camera, pyrender_module
from chatstitch.stitching.rig import IMAGE_SUFFIXES, Camera, Rig, write_rig
from chatstitch.tools.pose import GeoPose

pyrender = pyrender_module()

# ---------------------------------------------------------------------------------------------------------
# Defaults and world layout constants (metres, degrees)
# ---------------------------------------------------------------------------------------------------------
DEFAULT_EGO_LAT = 39.9571
DEFAULT_EGO_LON = 116.3107
BODY_LENGTH_M = 4.6
BODY_WIDTH_M = 1.9
MOUNT_HEIGHT_M = 1.6
ZNEAR_M = 0.1  # nothing is nearer than ~1 m to a camera; a larger near plane buys depth precision
ZFAR_M = 600.0
MAX_PHOTO_SIDE = 512
MAX_SEQUENCE_S = 6.0  # long enough for demos; beyond it moving cars would leave the street
SCENE_FORMAT = "chatstitch-synthetic-scene/1"
SEQUENCE_FORMAT = "chatstitch-synthetic-sequence/1"

SKY_RGBA = (0.62, 0.76, 0.92, 1.0)
AMBIENT_RGB = (0.42, 0.42, 0.45)
SUN_INTENSITY = 3.2
SUN_AZIMUTH_DEG, SUN_ELEVATION_DEG = 35.0, 50.0  # in the world frame, fixed so shading never changes

ROAD_HALF_WIDTH_M = 8.0  # lanes at y = -3.5, 0, +3.5 and parking at |y| = 6.5
SIDEWALK_OUTER_M = 11.0
LANE_Y = (-3.5, 0.0, 3.5)
PARKING_Y = 6.5
STREET_HALF_LENGTH_M = 52.0  # the main street meets cross streets at |x| = 52..58
BACK_STREET_Y = 36.0  # behind the inner building rows: where the hidden partner drives
BEHIND_END_X = 78.0  # cross street behind the end blocks
PARTNER_SPEED_MPS = 8.0  # faster than the ego, so it moves past the buildings in a sequence

ASPHALT_TILE_M = 4.0
PAVING_TILE_M = 2.0
FACADE_TILE_W_M, FACADE_TILE_H_M = 12.0, 9.0  # 4 bays x 3 floors per texture tile

SEG_SKY, SEG_GROUND, SEG_CAR_BASE, SEG_BUILDING_BASE = 0, 1, 100, 1000  # car ids stay below 900

DEFAULT_SKIMAGE_PHOTOS = (
    "astronaut",
    "coffee",
    "chelsea",
    "rocket",
    "immunohistochemistry",
    "hubble_deep_field",
    "camera",
    "brick",
    "coins",
    "colorwheel",
    "retina",
    "text",
)

# (category, length, width, height, cabin length fraction, cabin offset fraction, cabin is cargo box)
CAR_TYPES = (
    ("sedan", 4.7, 1.82, 1.45, 0.50, -0.05, False),
    ("SUV", 4.75, 1.92, 1.75, 0.58, -0.08, False),
    ("hatchback", 4.05, 1.76, 1.50, 0.55, -0.12, False),
    ("van", 5.0, 1.96, 2.05, 0.78, -0.08, False),
    ("pickup", 5.35, 1.92, 1.85, 0.30, 0.05, False),
    ("truck", 7.2, 2.40, 3.20, 0.72, -0.13, True),
)
CAR_COLOURS = (
    ("red", (196, 28, 32)),
    ("blue", (28, 70, 180)),
    ("white", (232, 232, 228)),
    ("black", (28, 28, 30)),
    ("silver", (178, 180, 184)),
    ("yellow", (236, 196, 24)),
    ("green", (30, 132, 60)),
    ("orange", (236, 110, 20)),
    ("grey", (110, 112, 116)),
)
SECTOR_NAMES = ("front", "front_left", "left", "rear_left", "rear", "rear_right", "right", "front_right")


# ---------------------------------------------------------------------------------------------------------
# Configuration and result
# ---------------------------------------------------------------------------------------------------------
class SynthConfig(BaseModel):
    """What to generate. Pydantic validates every field; errors name the field."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str = Field(default="synthetic", min_length=1, max_length=100)
    n_cameras: int = Field(default=6, ge=2, le=8)
    fov_deg: float = Field(default=70.0, ge=30.0, le=150.0, description="horizontal FOV of every camera")
    overlap: float = Field(default=0.15, ge=0.05, le=0.4, description="fraction of FOV shared by neighbours")
    closed: bool | None = Field(
        default=None,
        description="ring (True) or arc (False); None: a ring when n * fov * (1 - overlap) >= 360. "
        "A ring spaces "
        "its cameras 360/n apart, so its real overlap is 1 - 360 / (n * fov)",
    )
    first_yaw_deg: float | None = Field(
        default=None,
        ge=-360.0,
        le=360.0,
        description="yaw of the leftmost camera; None centres the rig on forward",
    )
    baseline_scale: float = Field(
        default=1.0, ge=0.1, le=3.0, description="scales the 4.6 x 1.9 m body the cameras sit on (parallax)"
    )
    mount_height_m: float = Field(default=MOUNT_HEIGHT_M, ge=0.3, le=4.0)
    pitch_deg: float = Field(default=0.0, ge=-10.0, le=30.0, description="downward tilt of every camera")
    width: int = Field(default=640, ge=32, le=4096)
    height: int = Field(default=360, ge=32, le=4096)
    seed: int = Field(default=0, ge=0)
    n_frames: int = Field(default=0, ge=0, le=200, description="time sequence length; 0 = a single frame")
    frame_dt_s: float = Field(default=0.1, gt=0.0, le=1.0)
    ego_speed_mps: float = Field(default=5.0, ge=0.0, le=8.0)
    n_parked_cars: int = Field(default=10, ge=0, le=24, description="at most as many as the kerbs hold (~14)")
    n_moving_cars: int = Field(default=4, ge=0, le=4)
    photos_dir: Path | None = Field(
        default=None, description="folder of photos for facades; None: scikit-image's"
    )
    ego_lat: float = Field(default=DEFAULT_EGO_LAT, ge=-89.0, le=89.0)
    ego_lon: float = Field(default=DEFAULT_EGO_LON, ge=-180.0, le=180.0)
    ego_alt: float = 0.0
    ego_heading_deg: float | None = Field(
        default=None, ge=0.0, lt=360.0, description="None: drawn from the seed"
    )

    @field_validator("photos_dir")
    @classmethod
    def _photos_exist(cls, value: Path | None) -> Path | None:
        if value is None:
            return None
        value = Path(value)
        if not value.is_dir():
            raise ValueError(f"{value} is not a folder")
        if not _photo_files(value):
            raise ValueError(f"{value} holds no photos ({', '.join(IMAGE_SUFFIXES)})")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> SynthConfig:
        arc = self.n_cameras * self.fov_deg * (1.0 - self.overlap)
        if self.closed is True and self.n_cameras * self.fov_deg * (1.0 - 0.05) < 360.0:
            raise ValueError(
                f"closed: {self.n_cameras} cameras of {self.fov_deg:g} deg cannot close a ring "
                "with >= 5% overlap; "
                "use more cameras or a wider fov_deg"
            )
        if self.closed is False and arc >= 360.0:
            raise ValueError(
                f"closed: n_cameras * fov_deg * (1 - overlap) = {arc:.0f} deg wraps around; "
                "set closed to true or leave it unset"
            )
        duration = self.n_frames * self.frame_dt_s
        if duration > MAX_SEQUENCE_S + 1e-9:
            raise ValueError(
                f"n_frames: n_frames * frame_dt_s = {duration:g} s, at most {MAX_SEQUENCE_S:g} s"
            )
        return self

    @property
    def is_closed(self) -> bool:
        if self.closed is not None:
            return self.closed
        return self.n_cameras * self.fov_deg * (1.0 - self.overlap) >= 360.0


class SynthResult(BaseModel):
    """Where ``generate`` put things (final paths)."""

    out_dir: Path
    rig: Path
    scene: Path
    sequence: Path | None = None
    frame_rigs: list[Path] = Field(default_factory=list)
    render_seconds: float = Field(description="wall time spent in the renderer")
    n_renders: int


# ---------------------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------------------
def rotation_z(yaw_deg: float) -> np.ndarray:
    """(3, 3) rotation by ``yaw_deg`` counter-clockwise about z."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rigid(rotation: np.ndarray, translation: Sequence[float]) -> np.ndarray:
    """(4, 4) transform from a (3, 3) rotation and a (3,) translation."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def ego_to_gps(ego: GeoPose, xyz: np.ndarray | Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ego-frame points (x forward, y left, z up; (3,) or (N, 3) metres) to WGS84 (lat, lon, alt).

    The ego's forward vector at heading h is (east, north) = (sin h, cos h) and its left vector is
    (-cos h, sin h); ENU is then converted with pymap3d on the WGS84 ellipsoid. Returns arrays of
    shape () or (N,).
    """
    p = np.asarray(xyz, dtype=np.float64)
    h = math.radians(ego.heading_deg)
    east = p[..., 0] * math.sin(h) - p[..., 1] * math.cos(h)
    north = p[..., 0] * math.cos(h) + p[..., 1] * math.sin(h)
    lat, lon, alt = pymap3d.enu2geodetic(east, north, p[..., 2], ego.lat, ego.lon, ego.alt)
    return np.asarray(lat), np.asarray(lon), np.asarray(alt)


def yaw_to_heading(ego: GeoPose, yaw_deg: float) -> float:
    """Ego-frame yaw (counter-clockwise from x) to a heading (degrees clockwise from north, [0, 360))."""
    return float((ego.heading_deg - yaw_deg) % 360.0)


@dataclass(frozen=True)
class CameraSpec:
    """One rig camera: name, yaw/pitch and its (4, 4) OpenCV camera -> ego transform."""

    index: int
    name: str
    yaw_deg: float
    pitch_deg: float
    cam2ego: np.ndarray
    K: np.ndarray

    @property
    def file_stem(self) -> str:
        return f"{self.index:02d}_{self.name}"


def camera_spacing(config: SynthConfig) -> float:
    """Yaw step between neighbours (degrees): fov * (1 - overlap) on an arc, 360 / n on a ring."""
    return 360.0 / config.n_cameras if config.is_closed else config.fov_deg * (1.0 - config.overlap)


def camera_yaws(config: SynthConfig) -> list[float]:
    """Yaws (degrees, in (-180, 180]) of the cameras left to right: yaw decreases to the right."""
    n = config.n_cameras
    spacing = camera_spacing(config)
    first = config.first_yaw_deg if config.first_yaw_deg is not None else (n - 1) * spacing / 2.0
    return [_wrap_deg(first - i * spacing) for i in range(n)]


def _wrap_deg(angle: float) -> float:
    wrapped = (angle + 180.0) % 360.0 - 180.0
    return 180.0 if wrapped == -180.0 else wrapped


def mount_position(yaw_deg: float, config: SynthConfig) -> np.ndarray:
    """(3,) where the ray from the body centre at ``yaw_deg`` leaves the (scaled) body rectangle."""
    half_l = BODY_LENGTH_M * config.baseline_scale / 2.0
    half_w = BODY_WIDTH_M * config.baseline_scale / 2.0
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    t = min(half_l / abs(c) if abs(c) > 1e-12 else math.inf, half_w / abs(s) if abs(s) > 1e-12 else math.inf)
    return np.array([t * c, t * s, config.mount_height_m])


def camera_rotation(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """(3, 3) OpenCV camera axes in the ego frame (columns x right, y down, z forward)."""
    psi, theta = math.radians(yaw_deg), math.radians(pitch_deg)
    forward = np.array([math.cos(psi) * math.cos(theta), math.sin(psi) * math.cos(theta), -math.sin(theta)])
    right = np.array([math.sin(psi), -math.cos(psi), 0.0])
    down = np.cross(forward, right)
    return np.stack([right, down, forward], axis=1)


def intrinsics(config: SynthConfig) -> np.ndarray:
    """(3, 3) K: fx = fy from the horizontal FOV, principal point at the image centre ((w-1)/2, (h-1)/2)."""
    focal = (config.width / 2.0) / math.tan(math.radians(config.fov_deg) / 2.0)
    return np.array(
        [[focal, 0.0, (config.width - 1) / 2.0], [0.0, focal, (config.height - 1) / 2.0], [0.0, 0.0, 1.0]]
    )


def camera_specs(config: SynthConfig) -> list[CameraSpec]:
    """The rig's cameras, left to right."""
    yaws = camera_yaws(config)
    names = _camera_names(yaws)
    k = intrinsics(config)
    specs = []
    for i, (yaw, name) in enumerate(zip(yaws, names)):
        cam2ego = rigid(camera_rotation(yaw, config.pitch_deg), mount_position(yaw, config))
        specs.append(
            CameraSpec(index=i, name=name, yaw_deg=yaw, pitch_deg=config.pitch_deg, cam2ego=cam2ego, K=k)
        )
    return specs


def _camera_names(yaws: Sequence[float]) -> list[str]:
    """Direction names (front, front_left, ...); repeated ones get a running number."""
    labels = [SECTOR_NAMES[round((yaw % 360.0) / 45.0) % 8] for yaw in yaws]
    names = []
    for i, label in enumerate(labels):
        if labels.count(label) > 1:
            label = f"{label}{labels[: i + 1].count(label)}"
        names.append(label)
    return names


def project(K: np.ndarray, ego2cam: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) ego points -> (N, 2) OpenCV pixels and (N,) camera-frame depths z."""
    cam = points @ ego2cam[:3, :3].T + ego2cam[:3, 3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (cam[:, :2] / z[:, None]) * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    return uv, z


# ---------------------------------------------------------------------------------------------------------
# Textures
# ---------------------------------------------------------------------------------------------------------
def _photo_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def _fit_photo(image: np.ndarray) -> np.ndarray:
    """Any photo (gray, RGB or RGBA, any dtype) as (H, W, 3) uint8 RGB with its longer side <= 512."""
    if image.dtype != np.uint8:
        image = cv2.normalize(image.astype(np.float64), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    image = image[:, :, :3]
    scale = MAX_PHOTO_SIDE / max(image.shape[:2])
    if scale < 1.0:
        size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(image)


def load_photos(photos_dir: Path | None) -> list[tuple[str, np.ndarray]]:
    """(name, (H, W, 3) uint8 RGB) facade photos: a folder's (sorted by name) or scikit-image's."""
    photos: list[tuple[str, np.ndarray]] = []
    if photos_dir is None:
        import skimage.data

        for name in DEFAULT_SKIMAGE_PHOTOS:
            loader = getattr(skimage.data, name, None)
            if loader is None:
                continue
            # A photo this scikit-image would have to download (no network here) is simply skipped.
            with contextlib.suppress(Exception):
                photos.append((f"skimage:{name}", _fit_photo(loader())))
        if not photos:
            raise InputError("scikit-image's bundled photos are missing; pass photos_dir=FOLDER of JPEGs")
        return photos
    folder = Path(photos_dir)
    if not folder.is_dir():
        raise InputError(f"photos_dir {folder}: not a folder")
    for path in _photo_files(folder):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is not None:
            photos.append((path.name, _fit_photo(image[:, :, ::-1])))
    if not photos:
        raise InputError(f"photos_dir {folder}: no readable photos ({', '.join(IMAGE_SUFFIXES)})")
    return photos


def _smooth_noise(rng: np.random.Generator, size: int, sigma_px: float) -> np.ndarray:
    """(size, size) tileable noise with zero mean and unit std: white noise low-passed in Fourier space."""
    white = rng.standard_normal((size, size))
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.rfftfreq(size)[None, :]
    spectrum = np.fft.rfft2(white) * np.exp(-2.0 * (math.pi * sigma_px) ** 2 * (fx**2 + fy**2))
    noise = np.fft.irfft2(spectrum, s=(size, size))
    return (noise - noise.mean()) / (noise.std() + 1e-12)


def asphalt_texture(rng: np.random.Generator, size: int = 512) -> np.ndarray:
    """(size, size, 3) uint8 tileable asphalt: multi-scale noise plus bright and dark aggregate specks."""
    value = 0.34 + 0.05 * _smooth_noise(rng, size, 24.0) + 0.04 * _smooth_noise(rng, size, 4.0)
    value += 0.05 * _smooth_noise(rng, size, 1.0)
    specks = rng.random((size, size))
    value = np.where(specks > 0.985, value + 0.22, value)
    value = np.where(specks < 0.01, value - 0.12, value)
    return _gray_to_rgb(value, tint=(1.0, 1.0, 1.03))


def paving_texture(rng: np.random.Generator, size: int = 512, slabs: int = 4) -> np.ndarray:
    """(size, size, 3) uint8 tileable paving: ``slabs`` x ``slabs`` slabs of random shade with dark joints."""
    cell = size // slabs
    shades = 0.58 + 0.08 * rng.standard_normal((slabs, slabs))
    value = np.kron(shades, np.ones((cell, cell)))
    value += 0.035 * _smooth_noise(rng, size, 2.0) + 0.03 * _smooth_noise(rng, size, 12.0)
    joints = (np.arange(size) % cell) < 3
    value[joints, :] *= 0.55
    value[:, joints] *= 0.55
    return _gray_to_rgb(value, tint=(1.03, 1.0, 0.95))


def _gray_to_rgb(value: np.ndarray, tint: Sequence[float]) -> np.ndarray:
    rgb = np.clip(value[:, :, None] * np.asarray(tint)[None, None, :], 0.0, 1.0)
    return np.ascontiguousarray((rgb * 255.0 + 0.5).astype(np.uint8))


def facade_texture(
    photo: np.ndarray, rng: np.random.Generator, width: int = 512, height: int = 384
) -> np.ndarray:
    """(height, width, 3) uint8 facade tile (12 x 9 m: 4 bays x 3 floors) made of a photo with windows.

    The photo keeps its detail (features to align on) on the wall and, dimmed, in the glass.
    """
    ph, pw = photo.shape[:2]
    aspect = width / height
    if pw / ph > aspect:  # crop the photo to the tile's aspect, then resize
        crop_w = round(ph * aspect)
        x0 = int(rng.integers(0, pw - crop_w + 1))
        photo = photo[:, x0 : x0 + crop_w]
    else:
        crop_h = round(pw / aspect)
        y0 = int(rng.integers(0, ph - crop_h + 1))
        photo = photo[y0 : y0 + crop_h]
    base = cv2.resize(photo, (width, height), interpolation=cv2.INTER_AREA).astype(np.float64) / 255.0
    wall = rng.uniform(0.45, 0.85, size=3)
    glass = np.array([0.16, 0.22, 0.30])
    out = 0.7 * base + 0.3 * wall
    bay_w, floor_h = width / 4.0, height / 3.0
    xs, ys = np.arange(width), np.arange(height)
    in_x = np.abs((xs % bay_w) - bay_w / 2.0) < bay_w * (1.6 / 3.0) / 2.0
    row_in_floor = floor_h - (ys % floor_h)  # distance above the floor line, in pixels
    in_y = (row_in_floor > floor_h * 0.3) & (row_in_floor < floor_h * 0.8)
    window = in_y[:, None] & in_x[None, :]
    out[window] = 0.35 * base[window] + 0.65 * glass
    frame = np.zeros_like(window)
    frame[:-2] |= window[2:] != window[:-2]
    frame[:, :-2] |= window[:, 2:] != window[:, :-2]
    out[frame] = 0.92
    return np.ascontiguousarray((np.clip(out, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8))


# ---------------------------------------------------------------------------------------------------------
# The world
# ---------------------------------------------------------------------------------------------------------
@dataclass
class Building:
    """A box: centre (x, y, h/2) in the world frame, size (length along its x, width, height), yaw."""

    id: int
    centre: np.ndarray
    size: np.ndarray
    yaw_deg: float
    texture: int
    tint: np.ndarray
    uv_offset: np.ndarray

    @property
    def seg_code(self) -> int:
        return SEG_BUILDING_BASE + self.id


@dataclass
class Car:
    """A box-ish car: centre (x, y, h/2) in the world frame at t = 0, yaw, speed along its heading."""

    id: int
    category: str
    colour: str
    rgb: tuple[int, int, int]
    length: float
    width: float
    height: float
    centre: np.ndarray
    yaw_deg: float
    speed_mps: float = 0.0
    role: str = "parked"  # parked | moving | hidden_partner
    shape: tuple[float, float, bool] = (0.5, 0.0, False)

    @property
    def seg_code(self) -> int:
        return SEG_CAR_BASE + self.id

    @property
    def partner(self) -> bool:
        """Partners broadcast their GPS: every moving car and the hidden one."""
        return self.role != "parked"

    def centre_at(self, t: float) -> np.ndarray:
        """(3,) world position at time ``t`` seconds."""
        heading = np.array([math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg)), 0.0])
        return self.centre + self.speed_mps * t * heading

    @property
    def size(self) -> np.ndarray:
        return np.array([self.length, self.width, self.height])


@dataclass
class World:
    buildings: list[Building]
    cars: list[Car]
    photos: list[tuple[str, np.ndarray]]
    facades: list[np.ndarray]
    asphalt: np.ndarray
    paving: np.ndarray
    notes: list[str] = field(default_factory=list)


def _intervals(
    rng: np.random.Generator, start: float, stop: float, length: tuple[float, float], gap: tuple[float, float]
) -> list[tuple[float, float]]:
    """Random [a, b] intervals along [start, stop] with lengths and gaps drawn from the ranges."""
    out, a = [], start + rng.uniform(0.0, gap[1])
    while a < stop - length[0]:
        b = min(a + rng.uniform(*length), stop)
        out.append((a, b))
        a = b + rng.uniform(*gap)
    return out


def build_buildings(rng: np.random.Generator, n_textures: int) -> list[Building]:
    """Inner rows along the street, outer rows behind the back streets, blocks at both street ends."""
    boxes: list[tuple[float, float, float, float, float]] = []  # x0, x1, y0, y1, height
    for side in (1.0, -1.0):
        for a, b in _intervals(rng, -STREET_HALF_LENGTH_M, STREET_HALF_LENGTH_M, (8.0, 20.0), (2.0, 6.0)):
            face = SIDEWALK_OUTER_M + rng.uniform(0.0, 1.5)
            depth = rng.uniform(10.0, 16.0)
            boxes.append((a, b, *sorted((side * face, side * (face + depth))), rng.uniform(6.0, 24.0)))
        for a, b in _intervals(
            rng, -72.0, 72.0, (12.0, 26.0), (2.0, 5.0)
        ):  # stop short of the far cross street
            face = 43.0 + rng.uniform(0.0, 2.0)
            boxes.append(
                (
                    a,
                    b,
                    *sorted((side * face, side * (face + rng.uniform(10.0, 15.0)))),
                    rng.uniform(10.0, 30.0),
                )
            )
        for a, b in _intervals(rng, -28.0, 28.0, (14.0, 30.0), (2.0, 4.0)):  # end blocks across the street
            x0 = 58.0 + rng.uniform(0.0, 1.5)
            boxes.append(
                (*sorted((side * x0, side * (x0 + rng.uniform(12.0, 16.0)))), a, b, rng.uniform(8.0, 25.0))
            )
        for a, b in _intervals(rng, -62.0, 62.0, (20.0, 40.0), (2.0, 5.0)):  # beyond the cross street behind
            x0 = 83.0 + rng.uniform(0.0, 2.0)  # the cross street behind the end blocks is |x| = 74..83
            boxes.append((*sorted((side * x0, side * (x0 + 12.0))), a, b, rng.uniform(12.0, 30.0)))
    buildings = []
    for i, (x0, x1, y0, y1, h) in enumerate(boxes):
        buildings.append(
            Building(
                id=i,
                centre=np.array([(x0 + x1) / 2, (y0 + y1) / 2, h / 2]),
                size=np.array([x1 - x0, y1 - y0, h]),
                yaw_deg=0.0,
                texture=int(rng.integers(n_textures)),
                tint=rng.uniform(0.8, 1.0, size=3),
                uv_offset=rng.uniform(0.0, 1.0, size=2),
            )
        )
    return buildings


def _new_car(
    rng: np.random.Generator,
    car_id: int,
    centre_xy: Sequence[float],
    yaw_deg: float,
    role: str,
    speed: float,
    type_index: int | None = None,
) -> Car:
    kind = CAR_TYPES[int(rng.integers(len(CAR_TYPES))) if type_index is None else type_index]
    category, length, width, height, cabin_frac, cabin_offset, cargo = kind
    colour, rgb = CAR_COLOURS[int(rng.integers(len(CAR_COLOURS)))]
    length *= rng.uniform(0.97, 1.03)  # same model, slightly different trims: sizes are not all equal
    return Car(
        id=car_id,
        category=category,
        colour=colour,
        rgb=rgb,
        length=round(length, 3),
        width=width,
        height=height,
        centre=np.array([centre_xy[0], centre_xy[1], height / 2.0]),
        yaw_deg=yaw_deg,
        speed_mps=speed,
        role=role,
        shape=(cabin_frac, cabin_offset, cargo),
    )


def build_cars(
    rng: np.random.Generator, config: SynthConfig, buildings: list[Building], cameras: list[CameraSpec]
) -> tuple[list[Car], list[str]]:
    """Moving cars in the lanes, parked cars along both kerbs, the hidden partner on a back street.

    Ids: moving cars first, then the hidden partner, then the parked cars.
    """
    v = config.ego_speed_mps
    lanes = [  # (x range, lane y, yaw, speed): ahead, behind, oncoming, overtaking on the right
        ((14.0, 22.0), LANE_Y[1], 0.0, v),
        ((-20.0, -12.0), LANE_Y[1], 0.0, v),
        ((10.0, 35.0), LANE_Y[2], 180.0, 7.0),
        ((-5.0, 10.0), LANE_Y[0], 0.0, min(v + 1.0, 8.0)),
    ]
    moving = [
        _new_car(rng, 0, (rng.uniform(*x_range), y), yaw, "moving", speed)
        for x_range, y, yaw, speed in lanes[: config.n_moving_cars]
    ]
    parked = _parked_cars(rng, config.n_parked_cars)
    partner = _new_car(rng, 0, (0.0, 0.0), 0.0, "hidden_partner", PARTNER_SPEED_MPS, type_index=1)
    note = _place_hidden(rng, partner, buildings, moving + parked, cameras, config)
    cars = [*moving, partner, *parked]
    for i, car in enumerate(cars):
        car.id = i + 1
    return cars, [note] if note else []


def _parked_cars(rng: np.random.Generator, count: int) -> list[Car]:
    """Up to ``count`` cars in the parking lanes, not on the zebra crossing (x 27..33)."""
    slots = []
    for side, yaw in ((-1.0, 0.0), (1.0, 180.0)):
        x = -45.0 + rng.uniform(0.0, 4.0)
        while x < 45.0:
            slots.append((x, side, yaw))
            x += 7.5 + rng.uniform(0.5, 6.0)
    slots = [s for s in slots if not 25.0 < s[0] < 35.0]
    chosen = sorted(rng.choice(len(slots), size=min(count, len(slots)), replace=False).tolist())
    cars = []
    for index in chosen:
        x, side, yaw = slots[index]
        cars.append(
            _new_car(
                rng,
                0,
                (x, side * PARKING_Y),
                yaw + rng.uniform(-3.0, 3.0),
                "parked",
                0.0,
                type_index=int(rng.choice([0, 0, 1, 1, 2, 3, 4])),
            )
        )
    return cars


def box_samples(centre: np.ndarray, size: np.ndarray, yaw_deg: float, per_side: int = 3) -> np.ndarray:
    """(M, 3) points on the top and the four sides of a box (shrunk 10%: on the car, not in the air)."""
    g = np.linspace(-0.45, 0.45, per_side)
    a, b = np.meshgrid(g, g, indexing="ij")
    a, b = a.ravel(), b.ravel()
    half = np.full_like(a, 0.5)
    faces = [
        np.stack(f, axis=1) for f in ((a, b, half), (half, a, b), (-half, a, b), (a, half, b), (a, -half, b))
    ]
    local = np.concatenate(faces) * size
    return local @ rotation_z(yaw_deg).T + centre


def _segment_hits_boxes(
    origin: np.ndarray, points: np.ndarray, boxes: Sequence[tuple[np.ndarray, np.ndarray, float]]
) -> np.ndarray:
    """(M,) bool: does the segment from the (3,) origin to each of the (M, 3) points cross any box?

    Boxes are (centre (3,), size (3,), yaw_deg); slab test in each box's own frame.
    """
    hit = np.zeros(len(points), dtype=bool)
    for centre, size, yaw_deg in boxes:
        rot = rotation_z(yaw_deg)
        o = (origin - centre) @ rot
        d = (points - origin) @ rot
        d = np.where(np.abs(d) < 1e-12, 1e-12, d)
        t1, t2 = (-size / 2 - o) / d, (size / 2 - o) / d
        t_near = np.minimum(t1, t2).max(axis=1)
        t_far = np.maximum(t1, t2).min(axis=1)
        hit |= (t_near <= t_far) & (t_far > 0.0) & (t_near < 1.0)
    return hit


def _in_frustum(camera: CameraSpec, points: np.ndarray, width: int, height: int, margin: float) -> np.ndarray:
    """(M,) bool: points in front of the camera and inside its image shrunk by ``margin`` (fraction)."""
    uv, z = project(camera.K, np.linalg.inv(camera.cam2ego), points)
    mx, my = margin * width, margin * height
    with np.errstate(invalid="ignore"):
        return (
            (z > ZNEAR_M)
            & (uv[:, 0] >= mx)
            & (uv[:, 0] <= width - 1 - mx)
            & (uv[:, 1] >= my)
            & (uv[:, 1] <= height - 1 - my)
        )


def _place_hidden(
    rng: np.random.Generator,
    car: Car,
    buildings: list[Building],
    others: list[Car],
    cameras: list[CameraSpec],
    config: SynthConfig,
) -> str:
    """Put the partner where some camera looks at it but buildings block every line of sight.

    Candidates lie on the back streets behind the inner rows and on the cross streets behind the end
    blocks. A candidate qualifies when its centre is well inside a camera's image, every box sample seen
    by a camera is behind a building, and no other car stands in a line of sight (so the building, not a
    car, is what hides it). Ray-box tests decide here; the renders check it again (``car_visibility``).
    Returns a note when no candidate qualifies (the best one is used).
    """
    candidates = []
    for side in (1.0, -1.0):
        # Right-hand traffic: eastbound (+x) on the left back street, westbound on the right one. Start
        # where the longest sequence still ends on the back street (it runs to |x| = 83).
        reach = PARTNER_SPEED_MPS * MAX_SEQUENCE_S
        for x in np.arange(-40.0, 80.0 - reach + 0.1, 2.0):
            candidates.append((side * x, side * (BACK_STREET_Y - 2.0), 0.0 if side > 0 else 180.0))
        for y in np.arange(-24.0, 24.1, 2.0):
            candidates.append((side * BEHIND_END_X, y, 90.0 if side > 0 else -90.0))
    building_boxes = [(b.centre, b.size, b.yaw_deg) for b in buildings]
    car_boxes = [(c.centre, c.size, c.yaw_deg) for c in others]
    good, best, best_score = [], None, -1.0
    for x, y, yaw in candidates:
        centre = np.array([x, y, car.height / 2.0])
        if not any(_in_frustum(c, centre[None], config.width, config.height, 0.08)[0] for c in cameras):
            continue
        samples = box_samples(centre, car.size, yaw)
        seen = blocked = crossed = 0
        for camera in cameras:
            in_view = _in_frustum(camera, samples, config.width, config.height, 0.0)
            if in_view.any():
                origin = camera.cam2ego[:3, 3]
                seen += int(in_view.sum())
                blocked += int(_segment_hits_boxes(origin, samples[in_view], building_boxes).sum())
                crossed += int(_segment_hits_boxes(origin, samples[in_view], car_boxes).sum())
        score = (blocked - crossed) / max(seen, 1)
        if blocked == seen and crossed == 0:
            good.append((x, y, yaw))
        elif score > best_score:
            best, best_score = (x, y, yaw), score
    note = ""
    if good:
        x, y, yaw = good[int(rng.integers(len(good)))]
    elif best is not None:
        x, y, yaw = best
        note = f"no place hides the partner behind buildings alone; the best scores {best_score:.0%}"
    else:
        x, y, yaw = 30.0, BACK_STREET_Y - 2.0, 0.0
        note = "no camera looks at a back street: the partner is out of view"
    car.centre = np.array([x, y, car.height / 2.0])
    car.yaw_deg = yaw
    return note


def build_world(config: SynthConfig, cameras: list[CameraSpec]) -> World:
    """Everything in the scene, drawn from ``Generator(config.seed)`` in a fixed order."""
    rng = np.random.default_rng(config.seed)
    photos = load_photos(config.photos_dir)
    facades = [facade_texture(photo, rng) for _, photo in photos]
    asphalt, paving = asphalt_texture(rng), paving_texture(rng)
    buildings = build_buildings(rng, len(facades))
    cars, notes = build_cars(rng, config, buildings, cameras)
    return World(
        buildings=buildings,
        cars=cars,
        photos=photos,
        facades=facades,
        asphalt=asphalt,
        paving=paving,
        notes=notes,
    )


# ---------------------------------------------------------------------------------------------------------
# Meshes
# ---------------------------------------------------------------------------------------------------------
def _box_faces(
    size: np.ndarray, tile: tuple[float, float] | None, uv_offset: Sequence[float] = (0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A box centred at the origin with one quad per face (no bottom: it stands on the ground),
    counter-clockwise seen from outside.

    Returns positions (V, 3), normals (V, 3), uvs (V, 2; metres / tile + offset, v up) and indices (F, 3).
    """
    half = np.asarray(size, dtype=np.float64) / 2.0
    normals = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1)]
    positions, face_normals, uvs, indices = [], [], [], []
    for n in np.asarray(normals, dtype=np.float64):
        up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.5 else np.array([1.0, 0.0, 0.0])
        across = np.cross(up, n)  # across x up = n: a counter-clockwise quad seen from outside
        extent_a, extent_b = np.abs(across) @ half, np.abs(up) @ half
        centre = n * half
        corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
        base = len(positions)
        for sa, sb in corners:
            positions.append(centre + sa * extent_a * across + sb * extent_b * up)
            face_normals.append(n)
            if tile is None:
                uvs.append((0.0, 0.0))
            elif abs(n[2]) < 0.5:
                # Walls: u along the face, v up from the box bottom, so floors stay level on every side.
                uvs.append(
                    (
                        (sa + 1) * extent_a / tile[0] + uv_offset[0],
                        (sb * extent_b + half[2]) / tile[1] + uv_offset[1],
                    )
                )
            else:
                uvs.append(((sa + 1) * extent_a / tile[0], (sb + 1) * extent_b / tile[1]))
        indices += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return (
        np.asarray(positions, np.float32),
        np.asarray(face_normals, np.float32),
        np.asarray(uvs, np.float32),
        np.asarray(indices, np.uint32),
    )


def _material(
    rgb: Sequence[float], texture: object | None = None, roughness: float = 0.85, metallic: float = 0.0
) -> object:
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[*map(float, rgb), 1.0],
        baseColorTexture=texture,
        metallicFactor=metallic,
        roughnessFactor=roughness,
    )


def _texture(image: np.ndarray) -> object:
    return pyrender.Texture(source=image, source_channels="RGB")


def _quad_primitive(
    x0: float, x1: float, y0: float, y1: float, z: float, tile: float, material: object
) -> object:
    """A horizontal quad facing up, UVs in metres / tile."""
    positions = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], np.float32)
    uvs = positions[:, :2] / tile
    normals = np.tile(np.array([0.0, 0.0, 1.0], np.float32), (4, 1))
    return pyrender.Primitive(
        positions=positions,
        normals=normals,
        texcoord_0=uvs,
        indices=np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
        material=material,
    )


def _box_primitive(
    size: Sequence[float],
    offset: Sequence[float],
    material: object,
    tile: tuple[float, float] | None = None,
    uv_offset: Sequence[float] = (0.0, 0.0),
) -> object:
    return _boxes_primitive([(size, offset)], material, tile, uv_offset)


def _boxes_primitive(
    boxes: Sequence[tuple[Sequence[float], Sequence[float]]],
    material: object,
    tile: tuple[float, float] | None = None,
    uv_offset: Sequence[float] = (0.0, 0.0),
) -> object:
    """One primitive (one draw call) for several (size, offset) boxes sharing a material."""
    positions, normals, uvs, indices = [], [], [], []
    for size, offset in boxes:
        p, n, uv, idx = _box_faces(np.asarray(size), tile, uv_offset)
        indices.append(idx + sum(len(q) for q in positions))
        positions.append(p + np.asarray(offset, np.float32))
        normals.append(n)
        uvs.append(uv)
    return pyrender.Primitive(
        positions=np.concatenate(positions),
        normals=np.concatenate(normals),
        texcoord_0=np.concatenate(uvs) if tile else None,
        indices=np.concatenate(indices),
        material=material,
    )


def ground_mesh(world: World) -> object:
    """Ground (asphalt everywhere), raised sidewalks with kerbs and white lane markings, as one mesh."""
    asphalt = _material((1.0, 1.0, 1.0), _texture(world.asphalt), roughness=0.95)
    paving = _material((1.0, 1.0, 1.0), _texture(world.paving), roughness=0.9)
    paint = _material((0.95, 0.95, 0.92), roughness=0.7)
    primitives = [_quad_primitive(-130.0, 130.0, -130.0, 130.0, 0.0, ASPHALT_TILE_M, asphalt)]
    kerb_h, walk_w = 0.15, SIDEWALK_OUTER_M - ROAD_HALF_WIDTH_M
    for side in (1.0, -1.0):
        centre_y = side * (ROAD_HALF_WIDTH_M + walk_w / 2.0)
        primitives.append(
            _box_primitive(
                (2 * STREET_HALF_LENGTH_M, walk_w, kerb_h),
                (0.0, centre_y, kerb_h / 2),
                paving,
                tile=(PAVING_TILE_M, PAVING_TILE_M),
            )
        )
    stripes = []  # (x0, x1, y0, y1)
    for y in (-1.75, 1.75):  # dashed lane lines: 3 m paint, 6 m gap
        stripes += [(x, x + 3.0, y - 0.075, y + 0.075) for x in np.arange(-STREET_HALF_LENGTH_M, 50.0, 9.0)]
    for y in (-5.25, 5.25):  # solid lines between the lanes and the parking
        stripes.append((-STREET_HALF_LENGTH_M, STREET_HALF_LENGTH_M, y - 0.075, y + 0.075))
    stripes += [(28.0, 32.0, y - 0.25, y + 0.25) for y in np.arange(-7.0, 7.01, 1.0)]  # zebra crossing
    positions, indices = [], []
    for x0, x1, y0, y1 in stripes:
        base = len(positions)
        positions += [[x0, y0, 0.02], [x1, y0, 0.02], [x1, y1, 0.02], [x0, y1, 0.02]]
        indices += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    positions = np.asarray(positions, np.float32)
    normals = np.tile(np.array([0.0, 0.0, 1.0], np.float32), (len(positions), 1))
    primitives.append(
        pyrender.Primitive(
            positions=positions, normals=normals, indices=np.asarray(indices, np.uint32), material=paint
        )
    )
    return pyrender.Mesh(primitives=primitives)


def building_mesh(building: Building, texture: object) -> object:
    """A photo-textured box in its own frame (origin at the box centre)."""
    material = _material(building.tint, texture, roughness=0.9)
    return pyrender.Mesh(
        primitives=[
            _box_primitive(
                building.size,
                (0.0, 0.0, 0.0),
                material,
                tile=(FACADE_TILE_W_M, FACADE_TILE_H_M),
                uv_offset=building.uv_offset,
            )
        ]
    )


def car_mesh(car: Car) -> object:
    """Body, cabin (glass, or a cargo box for trucks) and four wheels; car frame, origin at the box centre."""
    length, width, height = car.length, car.width, car.height
    cabin_frac, cabin_offset, cargo = car.shape
    clearance = 0.18 * min(height, 1.6)
    body_h = (0.55 if not cargo else 0.42) * height
    paint = _material(np.asarray(car.rgb) / 255.0, roughness=0.45)
    glass = _material((0.10, 0.13, 0.17), roughness=0.25)
    tyre = _material((0.04, 0.04, 0.04), roughness=0.9)
    z0 = -height / 2.0
    cabin_h = height - clearance - body_h
    body = ((length, width, body_h), (0.0, 0.0, z0 + clearance + body_h / 2))
    cabin = (
        (cabin_frac * length, width * (1.0 if cargo else 0.86), cabin_h),
        (cabin_offset * length, 0.0, height / 2 - cabin_h / 2),
    )
    wheel_d = 2.0 * clearance + 0.25 * body_h
    wheels = [
        ((wheel_d, 0.24, wheel_d), (sx * length, sy * (width / 2 - 0.1), z0 + wheel_d / 2))
        for sx in (-0.32, 0.32)
        for sy in (-1.0, 1.0)
    ]
    parts = [_boxes_primitive([body, cabin] if cargo else [body], paint), _boxes_primitive(wheels, tyre)]
    if not cargo:
        parts.append(_boxes_primitive([cabin], glass))
    return pyrender.Mesh(primitives=parts)


@dataclass
class RenderScene:
    scene: object
    camera_node: object
    car_nodes: dict[int, object]
    seg_map: dict[object, tuple[int, int, int]]


def _seg_colour(code: int) -> tuple[int, int, int]:
    return (code >> 16) & 255, (code >> 8) & 255, code & 255


def build_render_scene(world: World, config: SynthConfig) -> RenderScene:
    """The pyrender scene in the world frame, with a camera node and a code per mesh node for segmentation."""
    scene = pyrender.Scene(bg_color=SKY_RGBA, ambient_light=AMBIENT_RGB)
    seg_map: dict[object, tuple[int, int, int]] = {}
    seg_map[scene.add(ground_mesh(world))] = _seg_colour(SEG_GROUND)
    textures = [_texture(f) for f in world.facades]
    for building in world.buildings:
        node = scene.add(
            building_mesh(building, textures[building.texture]),
            pose=rigid(rotation_z(building.yaw_deg), building.centre),
        )
        seg_map[node] = _seg_colour(building.seg_code)
    car_nodes = {}
    for car in world.cars:
        node = scene.add(car_mesh(car), pose=rigid(rotation_z(car.yaw_deg), car.centre))
        car_nodes[car.id] = node
        seg_map[node] = _seg_colour(car.seg_code)
    sun = pyrender.DirectionalLight(color=np.ones(3), intensity=SUN_INTENSITY)
    scene.add(sun, pose=_look_pose(_sun_direction()))
    camera_node = scene.add(intrinsics_camera(intrinsics(config), ZNEAR_M, ZFAR_M), pose=np.eye(4))
    return RenderScene(scene=scene, camera_node=camera_node, car_nodes=car_nodes, seg_map=seg_map)


def _look_pose(z_axis: np.ndarray) -> np.ndarray:
    """(4, 4) rotation whose z axis is ``z_axis`` (a directional light shines along its -z)."""
    z = z_axis / np.linalg.norm(z_axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return rigid(np.stack([x, np.cross(z, x), z], axis=1), (0.0, 0.0, 0.0))


# ---------------------------------------------------------------------------------------------------------
# Rendering and visibility
# ---------------------------------------------------------------------------------------------------------
@dataclass
class View:
    """One camera's render: rgb (H, W, 3) uint8, depth (H, W) float32 metres (0 = sky), seg (H, W) uint16."""

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray


def render_view(rs: RenderScene, config: SynthConfig, cam2world: np.ndarray) -> View:
    """Colour (antialiased) and segmentation (exact, not multisampled) renders from one camera pose.

    The depth comes from the segmentation pass: without multisampling it is sampled at pixel centres,
    exactly where K projects.
    """
    renderer = get_renderer(config.width, config.height)
    rs.scene.set_pose(rs.camera_node, cv_pose_to_gl(cam2world))
    rgb, _ = renderer.render(rs.scene)
    seg_rgb, depth = renderer.render(rs.scene, flags=pyrender.RenderFlags.SEG, seg_node_map=rs.seg_map)
    seg = (
        (seg_rgb[..., 0].astype(np.uint32) << 16) | (seg_rgb[..., 1].astype(np.uint32) << 8) | seg_rgb[..., 2]
    )
    return View(
        rgb=np.ascontiguousarray(rgb[..., :3]), depth=depth.astype(np.float32), seg=seg.astype(np.uint16)
    )


def car_visibility(
    car: Car, centre: np.ndarray, ego2world: np.ndarray, cameras: list[CameraSpec], views: list[View]
) -> dict:
    """Honest visibility of a car from the renders.

    ``visible_pixels`` counts its segmentation pixels per camera. Box samples inside a camera's image are
    checked against the depth map: a sample is occluded when the surface drawn there is nearer (by more than
    2% or 0.3 m) and belongs to a building (or another car). The car is ``hidden_behind_building`` when some
    camera looks at it, no pixel of it is drawn, and at least half its in-view samples are behind buildings.
    """
    samples = box_samples(centre, car.size, car.yaw_deg)
    visible_pixels, in_view, by_building, by_car = {}, 0, 0, 0
    for camera, view in zip(cameras, views):
        visible_pixels[camera.name] = int(np.count_nonzero(view.seg == car.seg_code))
        world2cam = np.linalg.inv(ego2world @ camera.cam2ego)
        uv, z = project(camera.K, world2cam, samples)
        height, width = view.depth.shape
        with np.errstate(invalid="ignore"):
            inside = (
                (z > ZNEAR_M)
                & (uv[:, 0] > -0.5)
                & (uv[:, 0] < width - 0.5)
                & (uv[:, 1] > -0.5)
                & (uv[:, 1] < height - 0.5)
            )
        if not inside.any():
            continue
        cols = np.clip(np.rint(uv[inside, 0]).astype(int), 0, width - 1)
        rows = np.clip(np.rint(uv[inside, 1]).astype(int), 0, height - 1)
        drawn = view.depth[rows, cols]
        code = view.seg[rows, cols].astype(int)
        nearer = (drawn > 0) & (drawn < z[inside] - np.maximum(0.3, 0.02 * z[inside]))
        in_view += int(inside.sum())
        by_building += int(np.count_nonzero(nearer & (code >= SEG_BUILDING_BASE)))
        by_car += int(
            np.count_nonzero(
                nearer & (code >= SEG_CAR_BASE) & (code < SEG_BUILDING_BASE) & (code != car.seg_code)
            )
        )
    fraction = by_building / in_view if in_view else 0.0
    hidden = bool(in_view > 0 and sum(visible_pixels.values()) == 0 and fraction >= 0.5)
    return {
        "visible_pixels": visible_pixels,
        "in_view": in_view > 0,
        "occluded_by_building_fraction": round(fraction, 4),
        "occluded_by_car_fraction": round(by_car / in_view, 4) if in_view else 0.0,
        "hidden_behind_building": hidden,
    }


# ---------------------------------------------------------------------------------------------------------
# Outputs
# ---------------------------------------------------------------------------------------------------------
def _round(values: Iterable[float], digits: int = 6) -> list[float]:
    return [round(float(v), digits) for v in values]


def make_rig(config: SynthConfig, cameras: list[CameraSpec], ego: GeoPose, image_dir: str) -> Rig:
    """The rig model; image paths ``{image_dir}NN_<name>.png`` relative to the rig file."""
    return Rig(
        name=config.name,
        cameras=[
            Camera(
                name=c.name, image=f"{image_dir}{c.file_stem}.png", K=c.K.tolist(), cam2ego=c.cam2ego.tolist()
            )
            for c in cameras
        ],
        order=[c.name for c in cameras],
        closed=config.is_closed,
        ego=ego,
    )


def _write_png(path: Path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1])):
        raise OSError(f"{path}: could not write the image")


def _car_record(car: Car, ego: GeoPose, visibility: dict) -> dict:
    lat, lon, alt = ego_to_gps(ego, car.centre)
    return {
        "id": car.id,
        "category": car.category,
        "colour": car.colour,
        "rgb": list(car.rgb),
        "length": car.length,
        "width": car.width,
        "height": car.height,
        "centre_ego": _round(car.centre),
        "yaw_deg": round(car.yaw_deg, 6),
        "heading_deg": round(yaw_to_heading(ego, car.yaw_deg), 6),
        "lat": float(lat),
        "lon": float(lon),
        "alt": round(float(alt), 6),
        "role": car.role,
        "partner": car.partner,
        "speed_mps": car.speed_mps,
        **visibility,
    }


def _scene_record(
    config: SynthConfig, ego: GeoPose, cameras: list[CameraSpec], world: World, visibility: dict[int, dict]
) -> dict:
    positions = [c.cam2ego[:3, 3] for c in cameras]
    pairs = list(zip(range(len(cameras)), list(range(1, len(cameras))) + ([0] if config.is_closed else [])))
    return {
        "format": SCENE_FORMAT,
        "conventions": {
            "ego_frame": "x forward, y left, z up, metres; origin: middle of the ego body, on the ground",
            "world_frame": "the ego frame at frame 0; the street runs along x",
            "camera_frame": "OpenCV: x right, y down, z forward; cam2ego maps camera to ego coordinates",
            "yaw_deg": "counter-clockwise from ego x",
            "heading_deg": "clockwise from north",
            "depth": "depth/NN_<name>.npy float32 metres along the camera z axis; 0 where nothing was hit",
            "seg": "seg/NN_<name>.png uint16: 0 sky, 1 ground, 100 + car id, 1000 + building id",
            "gps": "lat/lon/alt of each car's box centre (z = height / 2) on WGS84",
        },
        "ego": ego.model_dump(),
        "rig": {
            "closed": config.is_closed,
            "spacing_deg": round(camera_spacing(config), 6),
            "overlap": round(1.0 - camera_spacing(config) / config.fov_deg, 6),
        },
        "cameras": [
            {
                "index": c.index,
                "name": c.name,
                "yaw_deg": round(c.yaw_deg, 6),
                "pitch_deg": c.pitch_deg,
                "position_ego": _round(c.cam2ego[:3, 3]),
            }
            for c in cameras
        ],
        "baselines_m": [
            {
                "pair": [cameras[i].name, cameras[j].name],
                "distance": round(float(np.linalg.norm(positions[i] - positions[j])), 4),
            }
            for i, j in pairs
        ],
        "cars": [_car_record(car, ego, visibility[car.id]) for car in world.cars],
        "hidden_partner_ids": [
            c.id
            for c in world.cars
            if visibility[c.id]["hidden_behind_building"] and c.role == "hidden_partner"
        ],
        "buildings": [
            {
                "id": b.id,
                "centre_ego": _round(b.centre),
                "size": _round(b.size),
                "yaw_deg": b.yaw_deg,
                "photo": world.photos[b.texture][0],
            }
            for b in world.buildings
        ],
        "seg_codes": {
            "sky": SEG_SKY,
            "ground": SEG_GROUND,
            "car": f"{SEG_CAR_BASE} + id",
            "building": f"{SEG_BUILDING_BASE} + id",
        },
        "sun_direction_to_sun_ego": _round(_sun_direction()),
        "notes": world.notes,
        "config": config.model_dump(mode="json"),
    }


def _sun_direction() -> np.ndarray:
    """(3,) unit vector from the scene towards the sun, world frame."""
    az, el = math.radians(SUN_AZIMUTH_DEG), math.radians(SUN_ELEVATION_DEG)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def _prepare_out_dir(out_dir: Path, overwrite: bool) -> Path:
    """A fresh temp folder beside ``out_dir``; refuse a non-empty ``out_dir`` unless ``overwrite``."""
    if out_dir.exists():
        if not out_dir.is_dir():
            raise InputError(f"{out_dir}: exists and is not a folder")
        if any(out_dir.iterdir()) and not overwrite:
            raise InputError(f"{out_dir}: folder is not empty; pass overwrite=True or choose another folder")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    return tmp


def _finish_out_dir(tmp: Path, out_dir: Path) -> None:
    """Swap the finished temp folder into place (the old ``out_dir``, if any, is removed only now)."""
    if out_dir.exists():
        old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
        out_dir.rename(old)
        tmp.rename(out_dir)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(out_dir)


class _Progress:
    """A tqdm bar over renders when asked for, else nothing."""

    def __init__(self, total: int, enabled: bool) -> None:
        self._bar = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc="render", unit="view")

    def step(self) -> None:
        if self._bar is not None:
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _render_frame(
    rs: RenderScene,
    world: World,
    config: SynthConfig,
    cameras: list[CameraSpec],
    t: float,
    progress: _Progress,
) -> tuple[list[View], np.ndarray, float]:
    """Move the cars to time ``t`` and render every camera; returns views, ego -> world and render seconds."""
    for car in world.cars:
        rs.scene.set_pose(rs.car_nodes[car.id], rigid(rotation_z(car.yaw_deg), car.centre_at(t)))
    ego2world = rigid(np.eye(3), (config.ego_speed_mps * t, 0.0, 0.0))
    views, seconds = [], 0.0
    for camera in cameras:
        start = time.perf_counter()
        views.append(render_view(rs, config, ego2world @ camera.cam2ego))
        seconds += time.perf_counter() - start
        progress.step()
    return views, ego2world, seconds


def _write_views(folder: Path, cameras: list[CameraSpec], views: list[View], extras: bool) -> None:
    for camera, view in zip(cameras, views):
        _write_png(folder / ("images" if extras else "") / f"{camera.file_stem}.png", view.rgb)
        if extras:
            np.save(folder / "depth" / f"{camera.file_stem}.npy", view.depth)
            cv2.imwrite(str(folder / "seg" / f"{camera.file_stem}.png"), view.seg)


def generate(
    config: SynthConfig, out_dir: str | Path, progress: bool = False, overwrite: bool = False
) -> SynthResult:
    """Build the world, render every camera (and frame); write rig, images, depth, seg and ground truth."""
    out_dir = Path(out_dir)
    tmp = _prepare_out_dir(out_dir, overwrite)  # first: a refused out_dir costs no work
    try:
        return _generate_into(config, out_dir, tmp, progress)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _generate_into(config: SynthConfig, out_dir: Path, tmp: Path, progress: bool) -> SynthResult:
    cameras = camera_specs(config)
    world = build_world(config, cameras)
    rs = build_render_scene(world, config)
    ego = GeoPose(
        lat=config.ego_lat,
        lon=config.ego_lon,
        alt=config.ego_alt,
        heading_deg=config.ego_heading_deg
        if config.ego_heading_deg is not None
        else float(np.random.default_rng([config.seed, 1]).uniform(0.0, 360.0)),
    )
    bar = _Progress(len(cameras) * max(1, config.n_frames), progress)
    try:
        for sub in ("images", "depth", "seg"):
            (tmp / sub).mkdir()
        views, ego2world, seconds = _render_frame(rs, world, config, cameras, 0.0, bar)
        n_renders = len(cameras)
        _write_views(tmp, cameras, views, extras=True)
        write_rig(make_rig(config, cameras, ego, "images/"), tmp / "rig.json")
        visibility = {
            car.id: car_visibility(car, car.centre, ego2world, cameras, views) for car in world.cars
        }
        scene = _scene_record(config, ego, cameras, world, visibility)
        (tmp / "scene.json").write_text(json.dumps(scene, indent=2) + "\n", encoding="utf-8")
        frame_rigs: list[Path] = []
        if config.n_frames > 0:
            frame_rigs, extra_seconds, extra_renders = _write_sequence(
                tmp, rs, world, config, cameras, ego, views, bar
            )
            seconds += extra_seconds
            n_renders += extra_renders
    finally:
        bar.close()
    _finish_out_dir(tmp, out_dir)
    return SynthResult(
        out_dir=out_dir,
        rig=out_dir / "rig.json",
        scene=out_dir / "scene.json",
        sequence=out_dir / "sequence" / "sequence.json" if config.n_frames > 0 else None,
        frame_rigs=[out_dir / p.relative_to(tmp) for p in frame_rigs],
        render_seconds=round(seconds, 3),
        n_renders=n_renders,
    )


def _write_sequence(
    tmp: Path,
    rs: RenderScene,
    world: World,
    config: SynthConfig,
    cameras: list[CameraSpec],
    ego0: GeoPose,
    first_views: list[View],
    bar: _Progress,
) -> tuple[list[Path], float, int]:
    """Frames 0..n-1: the ego drives along x; frame 0 re-uses the single-frame renders."""
    seq_dir = tmp / "sequence"
    (seq_dir / "frames").mkdir(parents=True)
    partners = [car for car in world.cars if car.partner]
    frames, rigs, seconds, renders = [], [], 0.0, 0
    for k in range(config.n_frames):
        t = round(k * config.frame_dt_s, 9)
        if k == 0:
            views, ego2world = first_views, np.eye(4)  # already counted on the progress bar
        else:
            views, ego2world, spent = _render_frame(rs, world, config, cameras, t, bar)
            seconds += spent
            renders += len(cameras)
        folder = seq_dir / "frames" / f"{k:04d}"
        folder.mkdir()
        _write_views(folder, cameras, views, extras=False)
        lat, lon, alt = ego_to_gps(ego0, ego2world[:3, 3])
        ego = GeoPose(lat=float(lat), lon=float(lon), alt=float(alt), heading_deg=ego0.heading_deg)
        write_rig(make_rig(config, cameras, ego, ""), folder / "rig.json")
        rigs.append(folder / "rig.json")
        records = []
        for car in partners:
            world_centre = car.centre_at(t)
            glat, glon, galt = ego_to_gps(ego0, world_centre)
            vis = car_visibility(car, world_centre, ego2world, cameras, views)
            records.append(
                {
                    "id": car.id,
                    "lat": float(glat),
                    "lon": float(glon),
                    "alt": round(float(galt), 6),
                    "heading_deg": round(yaw_to_heading(ego0, car.yaw_deg), 6),
                    "centre_world": _round(world_centre),
                    "centre_ego": _round(world_centre - ego2world[:3, 3]),
                    "yaw_deg": round(car.yaw_deg, 6),
                    "visible_pixels": vis["visible_pixels"],
                    "hidden_behind_building": vis["hidden_behind_building"],
                }
            )
        frames.append(
            {
                "index": k,
                "timestamp_s": t,
                "rig": f"frames/{k:04d}/rig.json",
                "ego": ego.model_dump(),
                "ego_position_world": _round(ego2world[:3, 3]),
                "partners": records,
            }
        )
    sequence = {
        "format": SEQUENCE_FORMAT,
        "n_frames": config.n_frames,
        "frame_dt_s": config.frame_dt_s,
        "ego_speed_mps": config.ego_speed_mps,
        "world_frame": "the ego frame at frame 0",
        "partner_ids": [c.id for c in partners],
        "hidden_partner_ids": [c.id for c in partners if c.role == "hidden_partner"],
        "frames": frames,
    }
    (seq_dir / "sequence.json").write_text(json.dumps(sequence, indent=2) + "\n", encoding="utf-8")
    return rigs, seconds, renders

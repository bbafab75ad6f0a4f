"""The camera rig: N images with intrinsics (and optionally extrinsics) in a known left-to-right order.

A rig comes from a JSON file (the architecture's contract) or from a folder of images with one
horizontal field of view. Everything is validated at this edge so the stitcher can trust it:
each problem is an ``InputError`` that names the file and the field.

Conventions: camera frame is OpenCV's (x right, y down, z forward); ego frame is x forward,
y left, z up, metres; ``cam2ego`` maps camera coordinates to ego coordinates.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from chatstitch.errors import InputError, validation_message
from chatstitch.tools.pose import GeoPose

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
MIN_CAMERAS = 2
MAX_CAMERAS = 32
MIN_FOV_DEG, MAX_FOV_DEG = 1.0, 179.0
ROTATION_TOLERANCE = 1e-3

Matrix = list[list[float]]
NonEmptyName = Annotated[str, Field(min_length=1, max_length=200)]


def _check_matrix(value: Matrix, rows: int, cols: int, what: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (rows, cols):
        raise ValueError(f"{what} must be {rows}x{cols}, got shape {list(array.shape)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{what} has non-finite numbers")
    return array


class Camera(BaseModel):
    """One camera of the rig."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: NonEmptyName
    image: NonEmptyName = Field(description="image path, relative to the rig file")
    K: Matrix = Field(description="3x3 pinhole intrinsics in pixels, OpenCV convention")
    dist: list[float] | None = Field(default=None, description="OpenCV distortion [k1, k2, p1, p2, (k3)]")
    cam2ego: Matrix | None = Field(default=None, description="4x4 rigid transform camera -> ego frame")

    @field_validator("K")
    @classmethod
    def _valid_intrinsics(cls, value: Matrix) -> Matrix:
        k = _check_matrix(value, 3, 3, "K")
        if k[0, 0] <= 0 or k[1, 1] <= 0:
            raise ValueError(f"K has a non-positive focal length (fx={k[0, 0]:g}, fy={k[1, 1]:g})")
        if not np.allclose(k[2], [0.0, 0.0, 1.0]) or k[1, 0] != 0.0:
            raise ValueError("K must be upper triangular with last row [0, 0, 1]")
        return k.tolist()

    @field_validator("dist")
    @classmethod
    def _valid_distortion(cls, value: list[float] | None) -> list[float] | None:
        if value is not None and len(value) not in (4, 5):
            raise ValueError(f"dist must have 4 or 5 coefficients [k1, k2, p1, p2, (k3)], got {len(value)}")
        return value

    @field_validator("cam2ego")
    @classmethod
    def _valid_extrinsics(cls, value: Matrix | None) -> Matrix | None:
        if value is None:
            return None
        t = _check_matrix(value, 4, 4, "cam2ego")
        if not np.allclose(t[3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError("cam2ego must have last row [0, 0, 0, 1]")
        r = t[:3, :3]
        if not np.allclose(r @ r.T, np.eye(3), atol=ROTATION_TOLERANCE) or np.linalg.det(r) < 0:
            raise ValueError("cam2ego's 3x3 block is not a rotation (orthonormal, determinant +1)")
        return t.tolist()

    @property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) float64."""
        return np.asarray(self.K, dtype=np.float64)

    @property
    def extrinsics(self) -> np.ndarray | None:
        """(4, 4) float64 camera -> ego, or None when the rig has no calibration."""
        return None if self.cam2ego is None else np.asarray(self.cam2ego, dtype=np.float64)

    @property
    def distortion(self) -> np.ndarray | None:
        return None if not self.dist or not any(self.dist) else np.asarray(self.dist, dtype=np.float64)


class Rig(BaseModel):
    """N cameras in left-to-right order (``order``, or the order of ``cameras``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: NonEmptyName = "rig"
    cameras: list[Camera] = Field(min_length=MIN_CAMERAS, max_length=MAX_CAMERAS)
    order: list[str] | None = None
    closed: bool = Field(default=False, description="a 360-degree ring: the last camera overlaps the first")
    ego: GeoPose | None = None

    _root: Path = PrivateAttr(default_factory=Path.cwd)

    @model_validator(mode="after")
    def _consistent_names(self) -> Rig:
        names = [c.name for c in self.cameras]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"duplicate camera names: {', '.join(duplicates)}")
        if self.order is not None:
            if sorted(self.order) != sorted(names):
                missing = sorted(set(names) - set(self.order))
                unknown = sorted(set(self.order) - set(names))
                repeated = sorted({n for n in self.order if self.order.count(n) > 1})
                raise ValueError(
                    "order must list every camera name exactly once"
                    + (f"; missing {missing}" if missing else "")
                    + (f"; unknown {unknown}" if unknown else "")
                    + (f"; repeated {repeated}" if repeated else "")
                )
        calibrated = [c.cam2ego is not None for c in self.cameras]
        if any(calibrated) and not all(calibrated):
            raise ValueError("cam2ego must be given for every camera or for none")
        return self

    @property
    def root(self) -> Path:
        """Folder that image paths are relative to."""
        return self._root

    def with_root(self, root: Path) -> Rig:
        self._root = Path(root)
        return self

    @property
    def ordered(self) -> list[Camera]:
        """Cameras left to right."""
        if self.order is None:
            return list(self.cameras)
        by_name = {c.name: c for c in self.cameras}
        return [by_name[n] for n in self.order]

    @property
    def has_extrinsics(self) -> bool:
        return all(c.cam2ego is not None for c in self.cameras)

    def image_path(self, camera: Camera) -> Path:
        return (self._root / camera.image).resolve()

    def to_json(self) -> str:
        return self.model_dump_json(indent=2, exclude_none=True)


def parse_rig(data: object, source: str, root: Path) -> Rig:
    """Validate a rig already read from JSON; ``source`` names it in error messages."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: a rig must be a JSON object with 'cameras', got {type(data).__name__}")
    try:
        rig = Rig.model_validate(data)
    except ValidationError as error:
        raise InputError(validation_message(error, source)) from None
    return rig.with_root(root)


def load_rig(path: str | Path) -> Rig:
    """Read and validate a rig JSON file (image paths relative to it)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: rig file not found; pass --rig PATH/rig.json or --images DIR --fov DEG")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: not valid JSON ({error})") from None
    return parse_rig(data, str(path), path.parent.resolve())


def intrinsics_from_fov(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """(3, 3) pinhole K with square pixels and the principal point at the image centre."""
    if not (math.isfinite(hfov_deg) and MIN_FOV_DEG <= hfov_deg <= MAX_FOV_DEG):
        raise InputError(
            f"--fov {hfov_deg}: horizontal field of view must be in [{MIN_FOV_DEG}, {MAX_FOV_DEG}] degrees"
        )
    focal = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return np.array([[focal, 0.0, (width - 1) / 2.0], [0.0, focal, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def rig_from_folder(folder: str | Path, hfov_deg: float, closed: bool = False) -> Rig:
    """A rig from a folder of images ordered by file name, all with the same horizontal FOV."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder of images")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
    if len(files) < MIN_CAMERAS:
        raise InputError(
            f"{folder}: found {len(files)} image(s) ({', '.join(IMAGE_SUFFIXES)}); "
            f"a rig needs at least {MIN_CAMERAS}"
        )
    cameras = []
    for file in files:
        height, width = _image_size(file)
        k = intrinsics_from_fov(width, height, hfov_deg)
        cameras.append({"name": file.stem, "image": file.name, "K": k.tolist()})
    return parse_rig(
        {"name": folder.name, "cameras": cameras, "closed": closed}, str(folder), folder.resolve()
    )


def _image_size(path: Path) -> tuple[int, int]:
    image = _read(path)
    return image.shape[0], image.shape[1]


def _read(path: Path) -> np.ndarray:
    if not path.is_file():
        raise InputError(f"{path}: image not found")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"{path}: not a readable image (is it a JPEG or PNG?)")
    return image


def load_images(rig: Rig) -> tuple[list[np.ndarray], list[str]]:
    """The rig's images left to right as (H, W, 3) uint8 BGR, and warnings worth telling the user."""
    images = [_read(rig.image_path(c)) for c in rig.ordered]
    warnings = []
    sizes = {(im.shape[1], im.shape[0]) for im in images}
    if len(sizes) > 1:
        listing = ", ".join(f"{c.name} {im.shape[1]}x{im.shape[0]}" for c, im in zip(rig.ordered, images))
        warnings.append(f"images have different sizes ({listing}); each is stitched with its own K")
    for camera, image in zip(rig.ordered, images):
        k = camera.intrinsics
        height, width = image.shape[:2]
        if not (0 <= k[0, 2] < width and 0 <= k[1, 2] < height):
            warnings.append(
                f"camera {camera.name}: principal point ({k[0, 2]:.0f}, {k[1, 2]:.0f}) lies outside its "
                f"{width}x{height} image; is K for another resolution?"
            )
    return images, warnings


def write_rig(rig: Rig, path: str | Path) -> None:
    """Write the rig JSON atomically (temp file then rename)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(rig.to_json() + "\n", encoding="utf-8")
    tmp.replace(path)

"""The asset manifest: one JSON file per bank folder, ``manifest.json``, validated by pydantic.

```json
{"version": 1,
 "assets": [{"id": "suv", "name": "Procedural SUV", "category": "suv",
             "aliases": ["sport utility vehicle", ...], "keywords": ["family", ...],
             "stand_in_for": ["range rover", ...],
             "default_colour": {"name": "black", "rgb": [30, 30, 34]},
             "recolourable": true, "paint_material": "paint",
             "length_m": 4.7, "width_m": 1.9, "height_m": 1.75,
             "mesh": "meshes/suv.glb", "frame": {"forward_axis": "+z", "up_axis": "+y"},
             "credit": "...", "licence": "...", "source": "...", "field": null}]}
```

- ``id`` is a slug (``[a-z0-9_]+``, at most 64 characters), never a file path.
- ``length_m``/``width_m``/``height_m`` are the vehicle's overall real size in metres, its
  bounding box along its forward, left and up axes (wheels and mirrors included), so a renderer
  may scale the mesh's bounding box to them.
- ``mesh`` (and ``field``, a radiance-field checkpoint, ``null`` until one exists) are paths
  relative to the bank folder, in ``/`` form, that stay inside it: no ``..``, no absolute path, no
  drive, no backslash. The bank resolves symlinks at load time and refuses any that lead out.
- ``frame`` is the mesh file's own axis convention (:class:`chatstitch.tools.view.AssetFrame`).
- ``aliases`` are phrases that name this asset (``"milk truck"``); ``keywords`` are weaker hints
  (``"delivery"``); ``stand_in_for`` are real make/model names this generic asset stands in for
  (``"e300"``), which selection reports as a stand-in, not as an exact model.
- ``recolourable`` assets have a ``paint_material``: the name of the glTF material (and mesh)
  whose base colour is the body colour.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path, PurePosixPath
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from chatstitch.errors import InputError, validation_message
from chatstitch.tools.view import AssetFrame

MANIFEST_NAME = "manifest.json"
MANIFEST_VERSION = 1
ID_PATTERN = re.compile(r"^[a-z0-9_]{1,64}$")

Category = Literal[
    "sedan", "hatchback", "coupe", "wagon", "suv", "jeep", "van", "pickup", "truck", "bus", "other"
]
CATEGORIES: tuple[str, ...] = Category.__args__  # type: ignore[attr-defined]

COLOURS: dict[str, tuple[int, int, int]] = {
    "red": (200, 30, 30),
    "blue": (30, 70, 200),
    "green": (30, 140, 60),
    "yellow": (240, 200, 30),
    "orange": (240, 120, 20),
    "white": (245, 245, 245),
    "black": (25, 25, 28),
    "silver": (192, 192, 196),
    "grey": (128, 128, 132),
    "brown": (110, 70, 40),
    "purple": (110, 40, 150),
    "pink": (240, 120, 170),
    "gold": (212, 175, 55),
    "beige": (220, 205, 170),
    "navy": (20, 30, 90),
    "maroon": (120, 20, 30),
    "teal": (20, 128, 128),
    "cyan": (40, 200, 220),
}
"""Colour names the bank knows, as RGB 0..255 (selection also reads synonyms, see selection.py)."""


def looks_like_path(text: str) -> bool:
    """True for text that reads as a file path rather than a slug (separators, dots, ``~``)."""
    return any(c in text for c in "/\\:~") or ".." in text or text.startswith(".") or "." in text


def check_asset_id(asset_id: object, what: str = "asset id") -> str:
    """``asset_id`` if it is a valid slug; otherwise a one-line ``InputError`` saying why."""
    if not isinstance(asset_id, str):
        raise InputError(f"{what} must be a string slug like 'red_suv'; got {asset_id!r}")
    if ID_PATTERN.match(asset_id):
        return asset_id
    if looks_like_path(asset_id):
        raise InputError(
            f"{what} {asset_id!r} looks like a file path; asset ids are slugs of a-z, 0-9 and _ "
            "(e.g. 'red_suv'), never paths"
        )
    raise InputError(f"{what} {asset_id!r} must be 1-64 characters of a-z, 0-9 and _ (e.g. 'red_suv')")


def check_relative_path(value: str, what: str) -> str:
    """``value`` if it is a relative ``/`` path that cannot leave its folder; else ``ValueError``."""
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what} must be a non-empty path relative to the bank folder")
    if "\\" in value or "\x00" in value:
        raise ValueError(f"{what} {value!r} must use '/' separators (no backslash or NUL)")
    path = PurePosixPath(value)
    if path.is_absolute() or re.match(r"^[A-Za-z]:", value):
        raise ValueError(f"{what} {value!r} is absolute; give a path relative to the bank folder")
    if any(part == ".." for part in path.parts):
        raise ValueError(f"{what} {value!r} escapes the bank folder ('..' is not allowed)")
    if value.startswith("~"):
        raise ValueError(f"{what} {value!r} must be relative to the bank folder, not to a home folder")
    return str(path)


class NamedColour(BaseModel):
    """A colour with a name; ``rgb`` 0..255 (``bgr`` for OpenCV)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1, max_length=40)
    rgb: tuple[int, int, int]

    @field_validator("rgb")
    @classmethod
    def _channels(cls, rgb: tuple[int, int, int]) -> tuple[int, int, int]:
        if not all(0 <= c <= 255 for c in rgb):
            raise ValueError(f"each channel must be in 0..255, got {list(rgb)}")
        return rgb

    @property
    def bgr(self) -> tuple[int, int, int]:
        return (self.rgb[2], self.rgb[1], self.rgb[0])


def _phrase(text: str) -> str:
    return " ".join(re.findall(r"[a-z0-9]+", text.lower()))


class AssetEntry(BaseModel):
    """One asset of a bank (see the module docstring for every field)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    id: str = Field(description="slug [a-z0-9_]+, never a path")
    name: str = Field(min_length=1, max_length=120)
    category: Category
    aliases: list[str] = Field(default_factory=list, description="phrases that name this asset")
    keywords: list[str] = Field(default_factory=list, description="weaker description words")
    stand_in_for: list[str] = Field(default_factory=list, description="real models this stands in for")
    default_colour: NamedColour
    recolourable: bool
    paint_material: str | None = Field(default=None, description="material holding the body colour")
    length_m: float = Field(ge=1.0, le=25.0, description="overall length, metres")
    width_m: float = Field(ge=1.0, le=5.0, description="overall width, metres")
    height_m: float = Field(ge=1.0, le=6.0, description="overall height, metres")
    mesh: str = Field(description="mesh file relative to the bank folder, e.g. meshes/sedan.glb")
    frame: AssetFrame = Field(default_factory=AssetFrame)
    credit: str = Field(min_length=1)
    licence: str = Field(min_length=1)
    source: str | None = None
    field: str | None = Field(default=None, description="radiance-field checkpoint, relative; None if none")

    @field_validator("id", mode="before")
    @classmethod
    def _id(cls, value: object) -> str:
        try:
            return check_asset_id(value)
        except InputError as error:
            raise ValueError(str(error)) from None

    @field_validator("aliases", "keywords", "stand_in_for")
    @classmethod
    def _phrases(cls, values: list[str]) -> list[str]:
        out = []
        for value in values:
            phrase = _phrase(value)
            if not phrase:
                raise ValueError(f"{value!r} has no letters or digits")
            out.append(phrase)
        return out

    @field_validator("mesh")
    @classmethod
    def _mesh(cls, value: str) -> str:
        return check_relative_path(value, "mesh")

    @field_validator("field")
    @classmethod
    def _field(cls, value: str | None) -> str | None:
        return None if value is None else check_relative_path(value, "field")

    @model_validator(mode="after")
    def _paint(self) -> AssetEntry:
        if self.recolourable and not self.paint_material:
            raise ValueError(
                f"asset {self.id!r}: recolourable is true, so paint_material must name a material"
            )
        return self

    @property
    def dims(self) -> tuple[float, float, float]:
        """(length, width, height) in metres."""
        return (self.length_m, self.width_m, self.height_m)


class Manifest(BaseModel):
    """A bank's ``manifest.json``: a version and the list of assets (unique ids)."""

    model_config = ConfigDict(extra="forbid")

    version: Literal[1] = MANIFEST_VERSION
    assets: list[AssetEntry] = Field(default_factory=list)

    @model_validator(mode="after")
    def _unique(self) -> Manifest:
        seen: set[str] = set()
        for entry in self.assets:
            if entry.id in seen:
                raise ValueError(f"asset id {entry.id!r} appears more than once")
            seen.add(entry.id)
        return self

    def ids(self) -> list[str]:
        return [entry.id for entry in self.assets]


def parse_manifest(data: object, where: str = "manifest") -> Manifest:
    """``data`` (a decoded JSON object) as a :class:`Manifest`; failures name the field."""
    try:
        return Manifest.model_validate(data)
    except ValidationError as exc:
        raise InputError(validation_message(exc, where)) from None


def load_manifest(path: str | Path) -> Manifest:
    """Read and validate a ``manifest.json``; every failure is a one-line ``InputError``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"asset manifest {path} does not exist") from None
    except OSError as error:
        raise InputError(f"asset manifest {path} cannot be read: {error.strerror or error}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise InputError(
            f"asset manifest {path} is not valid JSON: {error.msg} at line {error.lineno}"
        ) from None
    return parse_manifest(data, f"asset manifest {path}")


def manifest_json(manifest: Manifest) -> str:
    """The manifest as the JSON text the bank writes (2-space indent, trailing newline)."""
    return json.dumps(manifest.model_dump(mode="json"), indent=2, ensure_ascii=False) + "\n"


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_manifest(manifest: Manifest, path: str | Path) -> None:
    """Write ``manifest`` to ``path`` atomically (readers see the old or the new file, never half)."""
    write_atomic(Path(path), manifest_json(manifest).encode("utf-8"))

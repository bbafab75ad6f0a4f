"""The Panorama: a stitched image plus, per camera, the exact maps that built it.

Saved as the architecture's contract (``chatstitch stitch --out DIR``)::

    DIR/panorama.png                 the composite
    DIR/panorama.npz                 map_x_i, map_y_i (float32, NaN where camera i has no sample),
                                     mask_i (uint8 composition mask), i in rig order
    DIR/warped/NN_image.png          camera NN's raw input sampled through its maps (no photometric change)
    DIR/warped/NN_mask.png           camera NN's warp mask (255 where its map samples the image)
    DIR/report.json                  method, cameras, timings, per-seam scores
    DIR/rig.json                     the rig that was stitched, image paths made absolute

Saving is atomic: everything is written to a temporary sibling folder that replaces DIR at the end.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from chatstitch.errors import InputError
from chatstitch.stitching.canvas import mask_box
from chatstitch.stitching.composition import BlendWeights, blend_weights
from chatstitch.stitching.ego_projection import MapInverse, Projection, project_points
from chatstitch.stitching.restitch import Restitcher
from chatstitch.stitching.rig import Rig, load_rig

NO_SAMPLE = -10.0  # where a map is NaN, cv2.remap is sent far outside the image (black)


def remap(
    image: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, interpolation: int = cv2.INTER_LINEAR
) -> np.ndarray:
    """Sample an (h, w[, c]) image through (H, W) maps with NaN holes -> (H, W[, c]), zero in holes.

    Only the block where the maps are defined is sampled (a camera covers a fraction of the
    canvas); the rest is what remap's constant border would give there anyway: zero.
    """
    out = np.zeros(map_x.shape + image.shape[2:], image.dtype)
    box = mask_box(np.isfinite(map_x))
    if box is None:
        return out
    map_x, map_y = (np.nan_to_num(m[box], nan=NO_SAMPLE) for m in (map_x, map_y))
    if image.ndim == 3 and image.shape[2] == 3:
        # OpenCV's vectorised remap is about three times faster on four channels, with the same values.
        sampled = cv2.remap(cv2.cvtColor(image, cv2.COLOR_BGR2BGRA), map_x, map_y, interpolation)
        cv2.cvtColor(sampled, cv2.COLOR_BGRA2BGR, dst=out[box])
    else:
        cv2.remap(image, map_x, map_y, interpolation, dst=out[box], borderMode=cv2.BORDER_CONSTANT)
    return out


@dataclass
class Panorama:
    image: np.ndarray
    maps: list[tuple[np.ndarray, np.ndarray]]
    masks: list[np.ndarray]
    names: list[str]
    source_sizes: list[tuple[int, int]]
    method: str
    closed: bool = False
    warped: list[np.ndarray] = field(default_factory=list)
    report: dict = field(default_factory=dict)
    rig: Rig | None = None
    gains: np.ndarray | None = None  # (N, 3) exposure gains of the composite; None: all ones
    wraps: bool = False  # the canvas is exactly one turn wide and its columns wrap around
    _weights: BlendWeights | None = field(default=None, repr=False)
    _inverses: list[MapInverse] | None = field(default=None, repr=False)
    _restitcher: Restitcher | None = field(default=None, repr=False)

    @property
    def size(self) -> tuple[int, int]:
        """(height, width) of the canvas."""
        return self.image.shape[0], self.image.shape[1]

    @property
    def warp_masks(self) -> list[np.ndarray]:
        """Per camera (H, W) bool: True where its map samples its image."""
        return [np.isfinite(mx) & np.isfinite(my) for mx, my in self.maps]

    @property
    def exposure_gains(self) -> np.ndarray:
        """(N, 3) per-camera, per-channel gains the composite applies (ones when none were fitted)."""
        return np.ones((len(self.maps), 3)) if self.gains is None else np.asarray(self.gains)

    @property
    def weights(self) -> BlendWeights:
        """The blend weights (per camera, on its block; ``.full()``: (N, H, W)), derived from the
        composition masks once and cached."""
        if self._weights is None:
            self._weights = blend_weights(self.masks, self.warp_masks)
        return self._weights

    def project(self, points_ego: np.ndarray, snap_to_shown: bool = False) -> Projection:
        """(N, 3) ego-frame points -> panorama pixels through this panorama's own maps.

        Returns ``.pixels`` (N, 2) [u, v] (NaN where not visible), ``.camera`` (N,) (-1 where not
        visible), ``.visible`` (N,), ``.shown`` (N,) (the panorama shows the point at that pixel),
        ``.shift_px`` and ``.approximate`` (True when the rig has no extrinsics). With
        ``snap_to_shown`` a point that parallax hides in a seam moves to the nearest pixel where a
        camera that sees it is shown (for marks; see ``ego_projection``).
        """
        if self.rig is None:
            raise InputError("this panorama was saved without its rig.json; re-run `chatstitch stitch`")
        return project_points(
            self.rig,
            self.maps,
            self.masks,
            self.source_sizes,
            points_ego,
            wrap=self.wraps,
            inverses=self.inverses,
            snap_to_shown=snap_to_shown,
        )

    @property
    def inverses(self) -> list[MapInverse]:
        """Per camera, the inverse of its map (source pixel -> panorama pixel), built once."""
        if self._inverses is None:
            self._inverses = [MapInverse(mx, my, wrap=self.wraps) for mx, my in self.maps]
        return self._inverses

    def camera_to_panorama(self, camera: int | str, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Source pixels [x, y] (M, 2) of one camera (index or name) -> (M, 2) panorama pixels, (M,) found.

        Inverts that camera's own map, so it holds for any warp; NaN and False where the camera's
        pixel does not appear on the panorama.
        """
        index = self.names.index(camera) if isinstance(camera, str) and camera in self.names else camera
        if not isinstance(index, int) or not 0 <= index < len(self.maps):
            raise InputError(f"camera {camera!r}: not one of {', '.join(self.names)}")
        points = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(points)):
            raise InputError("camera_to_panorama: pixel coordinates must be finite")
        return self.inverses[index](points)

    def compose_labels(self, labels: list[np.ndarray]) -> np.ndarray:
        """Per-camera (h, w) integer label images -> (H, W) labels as the panorama shows them.

        Each pixel takes the label its owning camera sees there (nearest sample, no blending), 0
        where no camera owns it: ground-truth segmentation in panorama coordinates.
        """
        out = np.zeros(self.size, labels[0].dtype)
        for (map_x, map_y), owned, image in zip(self.maps, self.masks, labels):
            warped = remap(image, map_x, map_y, cv2.INTER_NEAREST)
            out[owned > 0] = warped[owned > 0]
        return out

    def restitch(self, images: list[np.ndarray]) -> np.ndarray:
        """Composite new frames of the same rig through the cached maps -> (H, W, 3) uint8."""
        if len(images) != len(self.maps):
            raise InputError(f"restitch needs {len(self.maps)} images (one per camera), got {len(images)}")
        for name, image, (height, width) in zip(self.names, images, self.source_sizes):
            if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape[2:] != (3,):
                got = (
                    f"{image.dtype} of shape {image.shape}"
                    if isinstance(image, np.ndarray)
                    else type(image).__name__
                )
                raise InputError(f"restitch: camera {name} image must be (h, w, 3) uint8 BGR, got {got}")
            if image.shape[:2] != (height, width):
                raise InputError(
                    f"restitch: camera {name} image is {image.shape[1]}x{image.shape[0]}, "
                    f"the panorama was built for {width}x{height}"
                )
        if self._restitcher is None:
            self._restitcher = Restitcher.build(self.maps, self.weights, self.source_sizes)
        return self._restitcher(images, self.exposure_gains)

    def save(self, out_dir: str | Path) -> Path:
        out_dir = Path(out_dir).resolve()
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
        try:
            self._write(staging)
            _replace_dir(staging, out_dir)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
        return out_dir

    def _write(self, folder: Path) -> None:
        (folder / "warped").mkdir()
        _write_png(folder / "panorama.png", self.image)
        arrays = {}
        for i, ((mx, my), mask) in enumerate(zip(self.maps, self.masks)):
            arrays[f"map_x_{i}"] = mx.astype(np.float32)
            arrays[f"map_y_{i}"] = my.astype(np.float32)
            arrays[f"mask_{i}"] = mask.astype(np.uint8)
        np.savez_compressed(folder / "panorama.npz", **arrays)
        for i, (image, valid) in enumerate(zip(self.warped, self.warp_masks)):
            _write_png(folder / "warped" / f"{i:02d}_image.png", image)
            _write_png(folder / "warped" / f"{i:02d}_mask.png", valid.astype(np.uint8) * 255)
        report = {
            **self.report,
            "method": self.method,
            "closed": self.closed,
            "wraps": self.wraps,
            "cameras": self.names,
            "source_sizes": [list(s) for s in self.source_sizes],
            "canvas": list(self.size),
        }
        (folder / "report.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        if self.rig is not None:
            absolute = self.rig.model_copy(deep=True)
            for camera in absolute.cameras:
                camera.image = str(self.rig.image_path(camera))
            (folder / "rig.json").write_text(absolute.to_json() + "\n", encoding="utf-8")

    @classmethod
    def load(cls, out_dir: str | Path) -> Panorama:
        out_dir = Path(out_dir)
        report_path = out_dir / "report.json"
        if not report_path.is_file():
            raise InputError(
                f"{out_dir}: not a stitch result (no report.json); run `chatstitch stitch` first"
            )
        report = json.loads(report_path.read_text(encoding="utf-8"))
        image = cv2.imread(str(out_dir / "panorama.png"), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{out_dir / 'panorama.png'}: missing or unreadable")
        with np.load(out_dir / "panorama.npz") as data:
            count = len(report["cameras"])
            maps = [(data[f"map_x_{i}"], data[f"map_y_{i}"]) for i in range(count)]
            masks = [data[f"mask_{i}"] for i in range(count)]
        warped = [
            cv2.imread(str(out_dir / "warped" / f"{i:02d}_image.png"), cv2.IMREAD_COLOR) for i in range(count)
        ]
        return cls(
            image=image,
            maps=maps,
            masks=masks,
            names=list(report["cameras"]),
            source_sizes=[tuple(s) for s in report["source_sizes"]],
            method=report["method"],
            closed=bool(report.get("closed", False)),
            wraps=bool(report.get("wraps", False)),
            gains=np.asarray(report["exposure_gains"]) if "exposure_gains" in report else None,
            warped=[w for w in warped if w is not None],
            report=report,
            rig=load_rig(out_dir / "rig.json") if (out_dir / "rig.json").is_file() else None,
        )


def _write_png(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"{path}: could not write the image (disk full or no permission?)")


def _replace_dir(staging: Path, target: Path) -> None:
    """Move a finished folder into place; the previous result is removed only after the swap."""
    if target.exists():
        if not target.is_dir():
            raise InputError(f"{target}: exists and is not a folder; choose another --out")
        if any(target.iterdir()) and not (target / "report.json").is_file():
            raise InputError(
                f"{target}: folder has other files and is not a previous stitch result; "
                "refusing to replace it, choose an empty or new --out"
            )
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        target.rename(old)
        staging.rename(target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        staging.rename(target)

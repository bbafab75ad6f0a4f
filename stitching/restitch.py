"""Fast re-stitching of new frames through cached maps (video).

Most panorama pixels have one camera with all the weight; only the feather bands along the seams
blend two. So the cameras' images are packed into one atlas (each tile padded with black, which is
exactly what ``cv2.remap``'s constant border samples), one combined map sends every pixel to its
owning camera's tile, and a single ``cv2.remap`` makes the whole panorama; the few band pixels are
then blended from per-camera samples. The cost is one remap to the output size plus the bands.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import cv2
import numpy as np

NO_SAMPLE = -10.0  # atlas coordinates far outside every tile: black, like a NaN map

TILE_PAD = 2  # black rows/columns around each atlas tile: what remap's constant border would sample
FULL_WEIGHT = 0.999
MAX_REMAP_SIDE = 32000  # cv2.remap refuses images and maps with a side of SHRT_MAX (32767) or more
BAND_COLUMNS = 1024  # band pixels are sampled as a (rows, BAND_COLUMNS) map for the same reason


@dataclass
class Restitcher:
    """Built once from a panorama's maps and blend weights; ``__call__`` composites a new frame."""

    map_x: np.ndarray  # (H, W) float32 into the atlas
    map_y: np.ndarray
    tile_origins: list[tuple[int, int]]  # (row, col) of each camera's image inside the atlas
    atlas_shape: tuple[int, int]
    band_rows: np.ndarray  # (B,) canvas rows of the blended pixels
    band_cols: np.ndarray
    band_maps: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]  # per camera: band indices,
    # (R, C) x and y of those band pixels, and their (b,) weights; only pixels the camera weighs
    _atlas: np.ndarray | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @classmethod
    def build(
        cls, maps: list[tuple[np.ndarray, np.ndarray]], weights: np.ndarray, sizes: list[tuple[int, int]]
    ) -> Restitcher:
        """maps: per camera (H, W) float32 with NaN holes; weights: (N, H, W); sizes: (h, w) per camera."""
        origins, row, column, column_width, rows_used = [], 0, 0, 0, 0
        for height, width in sizes:
            if row + height + 2 * TILE_PAD > MAX_REMAP_SIDE:  # start a new column of tiles
                row, column, column_width = 0, column + column_width, 0
            origins.append((row + TILE_PAD, column + TILE_PAD))
            row += height + 2 * TILE_PAD
            rows_used = max(rows_used, row)
            column_width = max(column_width, width + 2 * TILE_PAD)
        atlas_shape = (rows_used, column + column_width)
        owner = np.argmax(weights, axis=0)
        covered = weights.max(axis=0) > 0
        map_x = np.full(owner.shape, NO_SAMPLE, np.float32)
        map_y = np.full(owner.shape, NO_SAMPLE, np.float32)
        for index, ((mx, my), (top, left)) in enumerate(zip(maps, origins)):
            mine = (owner == index) & covered & np.isfinite(mx)
            map_x[mine] = mx[mine] + left
            map_y[mine] = my[mine] + top
        band = covered & (weights.max(axis=0) < FULL_WEIGHT)
        rows, cols = np.nonzero(band)
        band_maps = []
        for index, ((mx, my), (top, left)) in enumerate(zip(maps, origins)):
            weight = weights[index, rows, cols]
            used = np.nonzero(weight > 0)[0]
            x = np.nan_to_num(mx[rows[used], cols[used]] + left, nan=NO_SAMPLE).astype(np.float32)
            y = np.nan_to_num(my[rows[used], cols[used]] + top, nan=NO_SAMPLE).astype(np.float32)
            band_maps.append((used, _as_block(x), _as_block(y), weight[used].astype(np.float32)))
        # Float maps, not cv2.convertMaps' fixed point: that would be faster but moves edges by up
        # to 1/32 pixel, and the restitched frame must equal the stitched composite.
        return cls(map_x, map_y, origins, atlas_shape, rows, cols, band_maps)

    def __call__(self, images: list[np.ndarray]) -> np.ndarray:
        """(h, w, 3) uint8 frames, one per camera -> (H, W, 3) uint8 panorama."""
        with self._lock:  # one atlas buffer, reused: its black padding never changes
            if self._atlas is None:
                self._atlas = np.zeros((*self.atlas_shape, 3), np.uint8)
            atlas = self._atlas
            for image, (top, left) in zip(images, self.tile_origins):
                atlas[top : top + image.shape[0], left : left + image.shape[1]] = image
            out = cv2.remap(atlas, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
            if self.band_rows.size:
                blended = np.zeros((self.band_rows.size, 3), np.float32)
                for used, x, y, weight in self.band_maps:
                    if used.size == 0:
                        continue
                    samples = cv2.remap(atlas, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
                    blended[used] += samples.reshape(-1, 3)[: used.size].astype(np.float32) * weight[:, None]
                out[self.band_rows, self.band_cols] = np.clip(blended + 0.5, 0, 255).astype(np.uint8)
        return out


def _as_block(values: np.ndarray) -> np.ndarray:
    """(B,) float32 coordinates -> (ceil(B / BAND_COLUMNS), BAND_COLUMNS), padded with NO_SAMPLE."""
    rows = -(-values.size // BAND_COLUMNS)
    block = np.full(rows * BAND_COLUMNS, NO_SAMPLE, np.float32)
    block[: values.size] = values
    return block.reshape(rows, BAND_COLUMNS)

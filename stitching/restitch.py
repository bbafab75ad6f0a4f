"""Fast re-stitching of new frames through cached maps (video).

Most panorama pixels have one camera with all the weight; only the feather bands along the seams
blend two. So the cameras' images are packed into one atlas (each tile padded with black, which is
exactly what ``cv2.remap``'s constant border samples), one combined map sends every such pixel to
its camera's tile, and a single ``cv2.remap`` makes the whole panorama; the few band pixels are
then blended from per-camera samples. The cost is one remap to the output size plus the bands.

The atlas has four channels (BGR and an unused fourth): OpenCV's vectorised remap handles four
channels about three times faster than three, and gives the same BGR values. The exposure gains
are applied by lookup table while each frame is copied into its tile, on the small source images
and never on the panorama.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import cv2
import numpy as np

from chatstitch.stitching.canvas import true_runs
from chatstitch.stitching.composition import BlendWeights, gain_table

NO_SAMPLE = -10.0  # atlas coordinates far outside every tile: black, like a NaN map

TILE_PAD = 2  # black rows/columns around each atlas tile: what remap's constant border would sample
FULL_WEIGHT = 0.999
MAX_REMAP_SIDE = 32000  # cv2.remap refuses images and maps with a side of SHRT_MAX (32767) or more
BAND_COLUMNS = 1024  # band pixels are sampled as a (rows, BAND_COLUMNS) map for the same reason
ATLAS_CHANNELS = 4


@dataclass
class BandSamples:
    """One camera's share of the band: which band pixels it weighs, where it samples them, how much."""

    runs: list[tuple[int, int]]  # [start, stop) ranges of the band this camera weighs, in order
    x: np.ndarray  # (R, BAND_COLUMNS) float32 atlas coordinates of those b pixels, NO_SAMPLE after
    y: np.ndarray
    weight: np.ndarray  # (b,) float32

    @property
    def size(self) -> int:
        return self.weight.size


@dataclass
class Restitcher:
    """Built once from a panorama's maps and blend weights; ``__call__`` composites a new frame."""

    map_x: np.ndarray  # (H, W) float32 into the atlas; NO_SAMPLE in holes and on band pixels
    map_y: np.ndarray
    tile_origins: list[tuple[int, int]]  # (row, col) of each camera's image inside the atlas
    atlas_shape: tuple[int, int]
    band: np.ndarray  # (B,) flat canvas indices of the blended pixels
    band_samples: list[BandSamples]  # per camera
    _atlas: np.ndarray | None = None
    _frame: np.ndarray | None = None  # the atlas remapped to the canvas, four channels
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @classmethod
    def build(
        cls, maps: list[tuple[np.ndarray, np.ndarray]], weights: BlendWeights, sizes: list[tuple[int, int]]
    ) -> Restitcher:
        """maps: per camera (H, W) float32 with NaN holes; weights: the blend's; sizes: (h, w) per camera."""
        origins, atlas_shape = _atlas_layout(sizes)
        map_x = np.full(weights.shape, NO_SAMPLE, np.float32)
        map_y = np.full_like(map_x, NO_SAMPLE)
        sole = np.zeros(weights.shape, bool)  # one camera has (almost) all the weight
        shared = np.zeros_like(sole)  # some camera has part of the weight
        for box, weight, (mx, my), (top, left) in zip(weights.boxes, weights.blocks, maps, origins):
            if box is None:
                continue
            mine = weight >= FULL_WEIGHT
            map_x[box][mine] = mx[box][mine] + left
            map_y[box][mine] = my[box][mine] + top
            sole[box] |= mine
            shared[box] |= (weight > 0) & ~mine
        band = np.flatnonzero(shared & ~sole)
        # Band pixels sorted by the set of cameras that weigh them (stable, so row-major within a
        # set): the sets of a chain are its seams, so each camera weighs a run or two of the band
        # and the blend adds slices instead of scattering.
        contributes = np.stack([weights.at(camera, band) > 0 for camera in range(len(maps))])
        order = np.lexsort(~contributes[::-1])
        band, contributes = band[order], contributes[:, order]
        band_samples = []
        for camera, ((mx, my), (top, left), mine) in enumerate(zip(maps, origins, contributes)):
            used = band[mine]
            x = np.nan_to_num(mx.ravel()[used] + left, nan=NO_SAMPLE).astype(np.float32)
            y = np.nan_to_num(my.ravel()[used] + top, nan=NO_SAMPLE).astype(np.float32)
            samples = BandSamples(true_runs(mine), _as_block(x), _as_block(y), weights.at(camera, used))
            band_samples.append(samples)
        # Float maps, not cv2.convertMaps' fixed point: with OpenCV 5 the float path is the faster
        # one, and fixed point moves edges by up to 1/32 pixel (the restitched frame must equal the
        # stitched composite).
        return cls(map_x, map_y, origins, atlas_shape, band, band_samples)

    def __call__(self, images: list[np.ndarray], gains: np.ndarray | None = None) -> np.ndarray:
        """(h, w, 3) uint8 frames, one per camera, and optional (N, 3) exposure gains applied to
        them -> (H, W, 3) uint8 panorama."""
        with self._lock:  # one atlas buffer, reused: its black padding never changes
            if self._atlas is None:
                self._atlas = np.zeros((*self.atlas_shape, ATLAS_CHANNELS), np.uint8)
            atlas = self._atlas
            for index, (image, (top, left)) in enumerate(zip(images, self.tile_origins)):
                if gains is not None:
                    image = cv2.LUT(image, gain_table(gains[index]))  # faster on 3 channels than 4
                tile = atlas[top : top + image.shape[0], left : left + image.shape[1]]
                cv2.cvtColor(image, cv2.COLOR_BGR2BGRA, dst=tile)
            self._frame = cv2.remap(
                atlas, self.map_x, self.map_y, cv2.INTER_LINEAR, self._frame, cv2.BORDER_CONSTANT
            )
            out = cv2.cvtColor(self._frame, cv2.COLOR_BGRA2BGR)
            if self.band.size:
                out.reshape(-1, 3)[self.band] = self._blend_band(atlas)
        return out

    def _blend_band(self, atlas: np.ndarray) -> np.ndarray:
        """(B, 3) uint8 band pixels: the weighted sum of every camera's sample, as ``blend`` rounds it."""
        blended = np.zeros((self.band.size, 3), np.float32)
        for samples in self.band_samples:
            if samples.size == 0:
                continue
            values = cv2.remap(atlas, samples.x, samples.y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
            values = values.reshape(-1, ATLAS_CHANNELS)[: samples.size, :3]
            weighted = values.astype(np.float32) * samples.weight[:, None]
            done = 0
            for start, stop in samples.runs:
                blended[start:stop] += weighted[done : done + stop - start]
                done += stop - start
        return np.clip(blended + 0.5, 0, 255).astype(np.uint8)


def _atlas_layout(sizes: list[tuple[int, int]]) -> tuple[list[tuple[int, int]], tuple[int, int]]:
    """Tile origins (row, col) of each camera's image, stacked in columns of remap's side limit,
    and the atlas (rows, cols)."""
    origins, row, column, column_width, rows_used = [], 0, 0, 0, 0
    for height, width in sizes:
        if row + height + 2 * TILE_PAD > MAX_REMAP_SIDE:  # start a new column of tiles
            row, column, column_width = 0, column + column_width, 0
        origins.append((row + TILE_PAD, column + TILE_PAD))
        row += height + 2 * TILE_PAD
        rows_used = max(rows_used, row)
        column_width = max(column_width, width + 2 * TILE_PAD)
    return origins, (rows_used, column + column_width)


def _as_block(values: np.ndarray) -> np.ndarray:
    """(B,) float32 coordinates -> (ceil(B / BAND_COLUMNS), BAND_COLUMNS), padded with NO_SAMPLE."""
    rows = -(-values.size // BAND_COLUMNS)
    block = np.full(rows * BAND_COLUMNS, NO_SAMPLE, np.float32)
    block[: values.size] = values
    return block.reshape(rows, BAND_COLUMNS)

"""Fast re-stitching of new frames through cached maps (video).

Most panorama pixels have one camera with all the weight; only the feather bands along the seams
blend two. So the cameras' images are packed into one atlas (each tile padded with black, which is
exactly what ``cv2.remap``'s constant border samples), one combined map sends every such pixel to
its camera's tile, and a single ``cv2.remap`` makes the whole panorama; the few band pixels are
then blended from per-camera samples, on a worker thread while the main remap runs (NumPy and
OpenCV release the GIL, and the band's element-wise work would otherwise leave a core idle; the
same thread fills half of the atlas). The cost is one remap to the output size, plus the bands
where that remap leaves time.

The atlas has four channels (BGR and an unused fourth): OpenCV's vectorised remap handles four
channels faster than three and gives the same BGR values, and a band pixel is then one 32-bit
word to write. The exposure gains are applied to the source images as they are copied into their
tiles, never on the panorama, and only to the block of each image that the maps sample (the rest
of a tile is never read).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass, field

import cv2
import numpy as np

from chatstitch.stitching.canvas import Box, true_runs
from chatstitch.stitching.composition import BlendWeights, apply_gain

NO_SAMPLE = -10.0  # atlas coordinates far outside every tile: black, like a NaN map

TILE_PAD = 2  # black rows/columns around each atlas tile: what remap's constant border would sample
FULL_WEIGHT = 0.999
MAX_REMAP_SIDE = 32000  # cv2.remap refuses images and maps with a side of SHRT_MAX (32767) or more
BAND_COLUMNS = 1024  # band pixels are sampled as a (rows, BAND_COLUMNS) map for the same reason
ATLAS_CHANNELS = 4  # one uint32 word per atlas or frame pixel

_helper: ThreadPoolExecutor | None = None  # one thread shared by every Restitcher, started on first use
_helper_lock = threading.Lock()


def _worker() -> ThreadPoolExecutor:
    global _helper
    with _helper_lock:
        if _helper is None:
            _helper = ThreadPoolExecutor(max_workers=1, thread_name_prefix="chatstitch-restitch")
        return _helper


def _forget_worker() -> None:
    global _helper, _helper_lock
    _helper, _helper_lock = None, threading.Lock()  # a forked child has the executor but not its thread


os.register_at_fork(after_in_child=_forget_worker)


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
    sampled: list[Box | None]  # per camera, the block of its image the maps read; None: nothing
    _atlas: np.ndarray | None = None
    _frame: np.ndarray | None = None  # the atlas remapped to the canvas, four channels
    _scratch: tuple[np.ndarray, np.ndarray] | None = None  # a block times its gains, for each thread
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
        spans: list[list[Span]] = [[] for _ in maps]  # per camera, the source coordinates it samples
        for camera, (box, weight, (mx, my), (top, left)) in enumerate(
            zip(weights.boxes, weights.blocks, maps, origins)
        ):
            if box is None:
                continue
            mine = weight >= FULL_WEIGHT
            x, y = mx[box][mine], my[box][mine]
            map_x[box][mine] = x + left
            map_y[box][mine] = y + top
            spans[camera].append(_span(x, y))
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
            x, y = mx.ravel()[used], my.ravel()[used]
            spans[camera].append(_span(x, y))
            x = np.nan_to_num(x + left, nan=NO_SAMPLE).astype(np.float32)
            y = np.nan_to_num(y + top, nan=NO_SAMPLE).astype(np.float32)
            samples = BandSamples(true_runs(mine), _as_block(x), _as_block(y), weights.at(camera, used))
            band_samples.append(samples)
        sampled = [_sampled_block(camera_spans, size) for camera_spans, size in zip(spans, sizes)]
        # Float maps, not cv2.convertMaps' fixed point: with OpenCV 5 the float path is the faster
        # one, and fixed point moves edges by up to 1/32 pixel (the restitched frame must equal the
        # stitched composite).
        return cls(map_x, map_y, origins, atlas_shape, band, band_samples, sampled)

    def __call__(self, images: list[np.ndarray], gains: np.ndarray | None = None) -> np.ndarray:
        """(h, w, 3) uint8 frames, one per camera, and optional (N, 3) exposure gains applied to
        them -> (H, W, 3) uint8 panorama."""
        with self._lock:  # one atlas buffer, reused: its black padding never changes
            atlas = self._fill_atlas(images, gains)
            band = _worker().submit(self._blend_band, atlas) if self.band.size else None
            self._frame = cv2.remap(
                atlas, self.map_x, self.map_y, cv2.INTER_LINEAR, self._frame, cv2.BORDER_CONSTANT
            )
            if band is not None:
                self._frame.view(np.uint32).reshape(-1)[self.band] = band.result()
            return cv2.cvtColor(self._frame, cv2.COLOR_BGRA2BGR)

    def _fill_atlas(self, images: list[np.ndarray], gains: np.ndarray | None) -> np.ndarray:
        """Copy the sampled block of each frame, times its gains, into its tile of the atlas; every
        other camera on the worker thread (``cv2.transform`` runs on one core)."""
        if self._atlas is None:
            self._atlas = np.zeros((*self.atlas_shape, ATLAS_CHANNELS), np.uint8)
            largest = max((_area(block) for block in self.sampled if block is not None), default=0)
            self._scratch = (np.empty(largest * 3, np.uint8), np.empty(largest * 3, np.uint8))
        cameras = [camera for camera, block in enumerate(self.sampled) if block is not None]
        helper = _worker().submit(self._fill_tiles, images, gains, cameras[1::2], self._scratch[1])
        try:
            self._fill_tiles(images, gains, cameras[::2], self._scratch[0])
        finally:
            wait([helper])  # never leave the helper writing into the atlas after the lock is released
        helper.result()
        return self._atlas

    def _fill_tiles(
        self, images: list[np.ndarray], gains: np.ndarray | None, cameras: list[int], scratch: np.ndarray
    ) -> None:
        for camera in cameras:
            (top, left), (rows, cols) = self.tile_origins[camera], self.sampled[camera]
            source = images[camera][rows, cols]
            if gains is not None:
                source = apply_gain(source, gains[camera], out=scratch[: source.size].reshape(source.shape))
            tile = self._atlas[top + rows.start : top + rows.stop, left + cols.start : left + cols.stop]
            cv2.cvtColor(source, cv2.COLOR_BGR2BGRA, dst=tile)

    def _blend_band(self, atlas: np.ndarray) -> np.ndarray:
        """(B,) uint32 band pixels, each a BGRA word: the weighted sum of every camera's sample,
        rounded as ``blend`` rounds it."""
        blended = np.zeros((self.band.size, ATLAS_CHANNELS), np.float32)
        for samples in self.band_samples:
            if samples.size == 0:
                continue
            values = cv2.remap(atlas, samples.x, samples.y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
            values = values.reshape(-1, ATLAS_CHANNELS)[: samples.size]
            weighted = values.astype(np.float32) * samples.weight[:, None]
            done = 0
            for start, stop in samples.runs:
                blended[start:stop] += weighted[done : done + stop - start]
                done += stop - start
        return np.clip(blended + 0.5, 0, 255).astype(np.uint8).view(np.uint32).reshape(-1)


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


Span = tuple[float, float, float, float] | None  # x min, x max, y min, y max of finite samples


def _span(x: np.ndarray, y: np.ndarray) -> Span:
    if x.size == 0:
        return None
    # fmin and fmax skip NaNs (holes) and give NaN only when there is nothing else
    span = (np.fmin.reduce(x), np.fmax.reduce(x), np.fmin.reduce(y), np.fmax.reduce(y))
    return None if np.isnan(span).any() else tuple(float(v) for v in span)


def _sampled_block(spans: list[Span], size: tuple[int, int]) -> Box | None:
    """The block of an (h, w) image that bilinear samples within these spans read: each sample
    reads its pixel and the next one right and down. None when there is no sample."""
    spans = [span for span in spans if span is not None]
    if not spans:
        return None
    height, width = size
    x_min, x_max, y_min, y_max = (f(span[i] for span in spans) for i, f in enumerate((min, max, min, max)))
    rows = slice(max(int(np.floor(y_min)), 0), min(int(np.floor(y_max)) + 2, height))
    cols = slice(max(int(np.floor(x_min)), 0), min(int(np.floor(x_max)) + 2, width))
    return (rows, cols) if rows.start < rows.stop and cols.start < cols.stop else None


def _area(block: Box) -> int:
    return (block[0].stop - block[0].start) * (block[1].stop - block[1].start)


def _as_block(values: np.ndarray) -> np.ndarray:
    """(B,) float32 coordinates -> (ceil(B / BAND_COLUMNS), BAND_COLUMNS), padded with NO_SAMPLE."""
    rows = -(-values.size // BAND_COLUMNS)
    block = np.full(rows * BAND_COLUMNS, NO_SAMPLE, np.float32)
    block[: values.size] = values
    return block.reshape(rows, BAND_COLUMNS)

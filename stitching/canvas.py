"""The panorama canvas: its extent, and the per-camera ``cv2.remap`` maps sampled on it.

Canvas pixel (col, row) is the continuous panorama point (col + origin_u, row + origin_v). A
closed 360-degree ring has a ``period``: the canvas is exactly one turn wide and its columns wrap.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from chatstitch.errors import StitchingError
from chatstitch.stitching.cylinder import inside_image
from chatstitch.stitching.warps import Warp, border_points

# The benchmark's sanity rule: a canvas more than this many times the inputs' total area has failed.
MAX_CANVAS_FACTOR = 3.0
# Maps are sampled in row chunks of about this many pixels: the float64 temporaries of a warp then
# stay in cache instead of costing page faults and memory traffic at full block size.
CHUNK_PX = 1 << 16


@dataclass(frozen=True)
class Canvas:
    width: int
    height: int
    origin_u: float
    origin_v: float
    period: float | None = None

    def grid(self, rows: slice, cols: slice) -> tuple[np.ndarray, np.ndarray]:
        """Panorama coordinates of a block of canvas pixels: u (1, cols) and v (rows, 1), float64.

        They broadcast to the block; warps keep them apart as long as they can (see ``Warp``).
        """
        u = np.arange(cols.start, cols.stop, dtype=np.float64) + self.origin_u
        v = np.arange(rows.start, rows.stop, dtype=np.float64) + self.origin_v
        return u[None, :], v[:, None]


Box = tuple[slice, slice]  # rows, columns of a block of the canvas


def mask_box(mask: np.ndarray, margin: int = 0) -> Box | None:
    """Smallest block holding every non-zero pixel of an (H, W) bool or uint8 mask, grown by
    ``margin`` pixels and clipped to the mask; None when the mask is empty.

    Most per-camera work touches only such a block: a camera covers a fraction of the canvas.
    """
    x, y, width, height = cv2.boundingRect(mask.view(np.uint8))
    if width == 0:
        return None
    return grown_box((slice(y, y + height), slice(x, x + width)), margin, mask.shape)


def grown_box(box: Box, margin: int, shape: tuple[int, ...]) -> Box:
    """A block grown by ``margin`` pixels on every side, clipped to an (H, W, ...) canvas."""
    rows, cols = box
    return (
        slice(max(0, rows.start - margin), min(shape[0], rows.stop + margin)),
        slice(max(0, cols.start - margin), min(shape[1], cols.stop + margin)),
    )


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) ranges of the True entries of a (B,) bool mask, in order."""
    edges = np.flatnonzero(np.diff(np.concatenate([[False], mask, [False]]).astype(np.int8)))
    return [(int(start), int(stop)) for start, stop in zip(edges[::2], edges[1::2])]


def box_overlap(a: Box | None, b: Box | None) -> Box | None:
    """The block two blocks share; None when they are disjoint (or either is None)."""
    if a is None or b is None:
        return None
    rows = slice(max(a[0].start, b[0].start), min(a[0].stop, b[0].stop))
    cols = slice(max(a[1].start, b[1].start), min(a[1].stop, b[1].stop))
    return (rows, cols) if rows.start < rows.stop and cols.start < cols.stop else None


def footprint(warp: Warp, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Panorama coordinates of a camera's image border; size = (height, width)."""
    u, v = warp.forward(*border_points(size[1], size[0]))
    keep = np.isfinite(u) & np.isfinite(v)
    return u[keep], v[keep]


def fit_canvas(
    warps: Sequence[Warp], sizes: Sequence[tuple[int, int]], period: float | None = None
) -> Canvas:
    """Smallest canvas holding every camera's footprint; refuses one that is absurdly large."""
    prints = [footprint(w, s) for w, s in zip(warps, sizes)]
    for index, (u, _) in enumerate(prints):
        if u.size == 0:
            raise StitchingError(f"camera {index} lands nowhere on the panorama (its warp is degenerate)")
    v_all = np.concatenate([v for _, v in prints])
    origin_v = float(np.floor(v_all.min()))
    height = int(np.ceil(v_all.max())) - int(origin_v) + 1
    if period is not None:
        origin_u, width = 0.0, int(round(period))
    else:
        u_all = np.concatenate([u for u, _ in prints])
        origin_u = float(np.floor(u_all.min()))
        width = int(np.ceil(u_all.max())) - int(origin_u) + 1
    input_area = sum(h * w for h, w in sizes)
    if width * height > MAX_CANVAS_FACTOR * input_area:
        raise StitchingError(
            f"the panorama would be {width}x{height} pixels, more than {MAX_CANVAS_FACTOR:g}x the inputs' "
            "area: the estimated warps diverge (too little overlap or wrong matches)"
        )
    return Canvas(width, height, origin_u, origin_v, period)


def camera_block(canvas: Canvas, warp: Warp, size: tuple[int, int]) -> tuple[slice, slice]:
    """Rows and columns of the canvas a camera can touch (all columns on a wrapping canvas)."""
    u, v = footprint(warp, size)
    rows = slice(
        max(0, int(np.floor(v.min() - canvas.origin_v)) - 1),
        min(canvas.height, int(np.ceil(v.max() - canvas.origin_v)) + 2),
    )
    if canvas.period is not None:
        return rows, slice(0, canvas.width)
    cols = slice(
        max(0, int(np.floor(u.min() - canvas.origin_u)) - 1),
        min(canvas.width, int(np.ceil(u.max() - canvas.origin_u)) + 2),
    )
    return rows, cols


def build_maps(
    canvas: Canvas, warps: Sequence[Warp], sizes: Sequence[tuple[int, int]]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per camera (map_x, map_y), each (canvas.height, canvas.width) float32, NaN where it has no sample."""
    maps = []
    for warp, (height, width) in zip(warps, sizes):
        map_x = np.full((canvas.height, canvas.width), np.nan, np.float32)
        map_y = np.full_like(map_x, np.nan)
        rows, cols = camera_block(canvas, warp, (height, width))
        step = max(1, CHUNK_PX // max(1, cols.stop - cols.start))
        for top in range(rows.start, rows.stop, step):
            chunk = slice(top, min(top + step, rows.stop))
            x, y = warp.backward(*canvas.grid(chunk, cols))
            inside = inside_image(x, y, width, height)
            np.copyto(map_x[chunk, cols], x, casting="same_kind", where=inside)
            np.copyto(map_y[chunk, cols], y, casting="same_kind", where=inside)
        maps.append((map_x, map_y))
    return maps

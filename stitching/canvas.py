"""The panorama canvas: its extent, and the per-camera ``cv2.remap`` maps sampled on it.

Canvas pixel (col, row) is the continuous panorama point (col + origin_u, row + origin_v). A
closed 360-degree ring has a ``period``: the canvas is exactly one turn wide and its columns wrap.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from chatstitch.errors import StitchingError
from chatstitch.stitching.cylinder import inside_image
from chatstitch.stitching.warps import Warp, border_points

# The benchmark's sanity rule: a canvas more than this many times the inputs' total area has failed.
MAX_CANVAS_FACTOR = 3.0


@dataclass(frozen=True)
class Canvas:
    width: int
    height: int
    origin_u: float
    origin_v: float
    period: float | None = None

    def grid(self, rows: slice, cols: slice) -> tuple[np.ndarray, np.ndarray]:
        """Panorama coordinates (u, v) of a block of canvas pixels, each (rows, cols) float64."""
        u = np.arange(cols.start, cols.stop, dtype=np.float64) + self.origin_u
        v = np.arange(rows.start, rows.stop, dtype=np.float64) + self.origin_v
        return np.meshgrid(u, v)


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
        x, y = warp.backward(*canvas.grid(rows, cols))
        outside = ~inside_image(x, y, width, height)
        x[outside] = np.nan
        y[outside] = np.nan
        map_x[rows, cols] = x
        map_y[rows, cols] = y
        maps.append((map_x, map_y))
    return maps

"""Re-use between the frames of a video: what did not change is not computed again.

:func:`chatstitch.rendering.composite.composite_scene` takes a :class:`FrameCache` (a video makes
one for all its frames) and then keeps, least recently used beyond :data:`CACHE_SIZE` each:

- **projections** by the partner's box on a 1 mm grid (:func:`quantise_box`: a car that keeps
  pace with the ego, or a parked car seen from a parked ego, projects alike in every frame);
- **renders** by their *quantised* plan (``RenderPlan.key``): with a cache every partner is
  rendered from its view snapped to a grid (azimuth, elevation and roll in :data:`VIEW_STEP_DEG`
  steps, distance and focal in relative :data:`LOG_STEP` steps, ambient light in
  :data:`LIGHT_STEP`, the sun in :data:`SUN_STEP_DEG`), so a car that moves a little between
  frames keeps its render. The dense warp places a render through the render's own camera, so a
  render from a viewpoint up to half a step away still lands exactly; only the car's depth relief
  sees the change (about ``f * 0.009 rad * relief / distance``: under a pixel for a car at 5 m
  in a 1280-px panorama). Each render covers the window the frame needs grown by
  :data:`WINDOW_PAD`, and serves any later frame whose window lies inside it;
- **placements** (the render resampled into the panorama, ``prepare_placement``) by the snapped
  box and the render they came from: such a car costs only its blend.

A hit returns exactly what a miss would have computed for that frame, up to the window a render
was cropped to (a crop of the same image). ``stats`` counts hits and misses per level.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

from chatstitch.rendering.mesh_renderer import Lighting, Render
from chatstitch.stitching.panorama import Panorama
from chatstitch.tools.perspective import BoxProjection, PartnerBox, project_box
from chatstitch.tools.view import View

VIEW_STEP_DEG = 1.0
LOG_STEP = 0.02
LIGHT_STEP = 1.0 / 32.0
SUN_STEP_DEG = 2.0
BOX_STEP_M = 0.001
WINDOW_PAD = 0.15
"""A cached render's window is the needed one grown by this share of its size (at least 8 px) per side."""
CACHE_SIZE = 64

T = TypeVar("T")
Window = tuple[int, int, int, int]


def _snap(value: float, step: float) -> float:
    return round(round(value / step) * step, 9)


def _snap_log(value: float) -> float:
    return round(math.exp(round(math.log(value) / LOG_STEP) * LOG_STEP), 9)


def quantise_view(view: View) -> View:
    """``view`` on the cache's grid: angles in :data:`VIEW_STEP_DEG`, distance in :data:`LOG_STEP` steps."""
    return View(
        azimuth_deg=_snap(view.azimuth_deg, VIEW_STEP_DEG),
        elevation_deg=max(-90.0, min(90.0, _snap(view.elevation_deg, VIEW_STEP_DEG))),
        distance_m=_snap_log(view.distance_m),
        roll_deg=_snap(view.roll_deg, VIEW_STEP_DEG),
    )


def quantise_focal(focal: float) -> float:
    """``focal`` (px) snapped to relative :data:`LOG_STEP` steps."""
    return _snap_log(focal)


def quantise_lighting(light: Lighting) -> Lighting:
    """``light`` with its colours on :data:`LIGHT_STEP` and its sun azimuth on :data:`SUN_STEP_DEG`."""
    azimuth = light.sun_azimuth_deg
    return light.model_copy(
        update={
            "ambient_rgb": tuple(_snap(c, LIGHT_STEP) for c in light.ambient_rgb),
            "sun_rgb": tuple(_snap(c, LIGHT_STEP) for c in light.sun_rgb),
            "sun_intensity": _snap(light.sun_intensity, 0.1),
            "sun_azimuth_deg": None if azimuth is None else _snap(azimuth % 360.0, SUN_STEP_DEG),
        }
    )


def quantise_box(box: PartnerBox) -> PartnerBox:
    """``box`` on a 1 mm / 0.01 degree grid: a car that keeps pace with the ego comes out of the
    GPS interpolation with float noise, and this makes its frames equal."""
    centre = tuple(_snap(c, BOX_STEP_M) for c in box.center)
    return box.model_copy(update={"center": centre, "yaw_deg": _snap(box.yaw_deg, 0.01)})


def box_key(box: PartnerBox) -> tuple:
    return (box.center, box.length_m, box.width_m, box.height_m, box.yaw_deg)


def _inside(inner: Window, outer: Window) -> bool:
    return outer[0] <= inner[0] and outer[1] <= inner[1] and inner[2] <= outer[2] and inner[3] <= outer[3]


def grow_window(window: Window, size: tuple[int, int]) -> Window:
    """``window`` grown by :data:`WINDOW_PAD` per side, within an image of ``size`` (w, h)."""
    x0, y0, x1, y1 = window
    pad_x = max(8, math.ceil(WINDOW_PAD * (x1 - x0)))
    pad_y = max(8, math.ceil(WINDOW_PAD * (y1 - y0)))
    return max(0, x0 - pad_x), max(0, y0 - pad_y), min(size[0], x1 + pad_x), min(size[1], y1 + pad_y)


class _Lru(OrderedDict):
    """Least recently used beyond ``limit``; a video's reader thread fills projections meanwhile."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.limit = limit
        self.lock = threading.Lock()

    def keep(self, key: Hashable, value: Any) -> Any:
        with self.lock:
            self[key] = value
            self.move_to_end(key)
            while len(self) > self.limit:
                self.popitem(last=False)
        return value

    def find(self, key: Hashable) -> Any:
        with self.lock:
            value = self.get(key)
            if value is not None:
                self.move_to_end(key)
        return value


class FrameCache:
    """Projections, renders and placements kept between frames (see the module docstring)."""

    def __init__(self, limit: int = CACHE_SIZE) -> None:
        self._projections = _Lru(limit)
        self._renders = _Lru(limit)
        self._placements = _Lru(limit)
        self._panorama: int | None = None
        levels = ("project", "render", "place")
        self.stats = {f"{level}_{kind}": 0 for level in levels for kind in ("hit", "miss")}

    def _count(self, level: str, hit: bool) -> None:
        self.stats[f"{level}_{'hit' if hit else 'miss'}"] += 1

    def check_panorama(self, panorama: Panorama) -> None:
        """Forget everything when another panorama (other maps) is used."""
        if self._panorama != id(panorama):
            for table in (self._projections, self._renders, self._placements):
                with table.lock:
                    table.clear()
            self._panorama = id(panorama)

    def project(self, panorama: Panorama, box: PartnerBox) -> BoxProjection:
        """``project_box`` of ``box`` (already on the grid of :func:`quantise_box`), kept."""
        key = box_key(box)
        found = self._projections.find(key)
        self._count("project", found is not None)
        return found if found is not None else self._projections.keep(key, project_box(panorama, box))

    def render(
        self, key: tuple, window: Window, size: tuple[int, int], draw: Callable[[Window], Render]
    ) -> Render:
        """A render of plan ``key`` that covers ``window``: a cached one, else ``draw`` of it grown."""
        found = self._renders.find(key)
        hit = found is not None and _inside(window, found[0])
        self._count("render", hit)
        if hit:
            return found[1]
        grown = grow_window(window, size)
        return self._renders.keep(key, (grown, draw(grown)))[1]

    def placement(self, key: tuple, compute: Callable[[], T]) -> T:
        found = self._placements.find(key)
        self._count("place", found is not None)
        return found if found is not None else self._placements.keep(key, compute())

"""Drawing on the panorama: markers, labels, 2D boxes and projected 3D wireframes.

Every function is pure: it validates its inputs, copies the image and returns the drawn copy; the
input array is never written. Images are ``(H, W, 3)`` uint8 BGR. Pixel coordinates are ``(x, y)``
with OpenCV's convention (the top-left pixel's centre is ``(0, 0)``); they may be fractional: lines
and circles are drawn anti-aliased (``cv2.LINE_AA``) in fixed point (``shift``), so sub-pixel
positions are kept instead of being rounded to whole pixels.

Sizes scale with the image height (:class:`Style`), so an overlay reads the same on a 200 px strip
and on a 2000 px panorama. The overlay must not hide the car it points at: shapes are outlines,
fills are at most 25 % opaque, the marker has a hole in its middle and a label never covers its
anchor.

Wrapping (``wraps=True``, a 360-degree panorama): x is periodic with period W. A polyline whose
consecutive points jump by more than W/2 is taken to cross the seam and is unwrapped, and every
shape that crosses the left or right edge is drawn again shifted by W, so it comes out whole on
both sides. A wrapping 2D box may be given as ``x0 > x1`` (it starts near the right edge and ends
near the left one) or with ``x1 > W``. Labels are not split across the seam (split text is
unreadable): they are moved inside the image instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from chatstitch.errors import InputError

SHIFT = 4  # fixed-point fractional bits for cv2 drawing: 1/16 px resolution
_ONE = 1 << SHIFT
MAX_COORD_PX = 1e6  # far outside any panorama; beyond it fixed point overflows int32
FONT = cv2.FONT_HERSHEY_SIMPLEX

Channel = Annotated[int, Field(ge=0, le=255)]


class Style(BaseModel):
    """How overlays look. ``None`` sizes are derived from the image height (see the methods)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    color: tuple[Channel, Channel, Channel] = Field(default=(0, 215, 255), description="BGR (amber)")
    thickness: int | None = Field(default=None, ge=1, le=64, description="line width, px; None: H / 300")
    font_scale: float | None = Field(
        default=None, gt=0.0, le=10.0, description="cv2 font scale; None: H / 700 in [0.4, 3]"
    )
    fill_opacity: float = Field(
        default=0.0, ge=0.0, le=0.25, description="box fill; at most 0.25 so the car stays visible"
    )
    label_opacity: float = Field(
        default=0.6, ge=0.0, le=0.85, description="label background; the text needs contrast"
    )

    @classmethod
    def parse(cls, data: Style | dict | None = None) -> Style:
        """``data`` as a ``Style`` (``None`` -> default); failures are one-line ``InputError``."""
        if data is None:
            return cls()
        if isinstance(data, cls):
            return data
        if not isinstance(data, dict):
            raise InputError(f"overlay style must be a Style or a mapping; got {type(data).__name__}")
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            problems = "; ".join(
                f"{'.'.join(str(p) for p in err['loc']) or 'style'}: {err['msg']}" for err in exc.errors()
            )
            raise InputError(f"overlay style: {problems}") from None

    def line_thickness(self, height: int) -> int:
        """Line width in px for an image ``height`` px tall: ``max(1, round(H / 300))`` by default."""
        if self.thickness is not None:
            return self.thickness
        return max(1, int(height / 300 + 0.5))

    def text_scale(self, height: int) -> float:
        """cv2 font scale for an image ``height`` px tall: ``H / 700`` clamped to [0.4, 3] by default.

        0.4 (about 9 px capitals) is the smallest Hershey text that stays readable.
        """
        if self.font_scale is not None:
            return self.font_scale
        return min(3.0, max(0.4, height / 700))

    def text_color(self) -> tuple[int, int, int]:
        """Black or white, whichever contrasts with ``color`` (the label background)."""
        b, g, r = self.color
        luma = 0.114 * b + 0.587 * g + 0.299 * r
        return (0, 0, 0) if luma > 140 else (255, 255, 255)


# --- validation ---------------------------------------------------------------------------------


def _copy_image(image: object) -> np.ndarray:
    """A C-contiguous copy of ``image`` after checking it is ``(H, W, 3)`` uint8."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"overlay image must be a numpy array (H, W, 3) uint8; got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise InputError(f"overlay image must have shape (H, W, 3); got {image.shape}")
    if image.dtype != np.uint8:
        raise InputError(f"overlay image must be uint8 BGR; got dtype {image.dtype} (convert it first)")
    return image.copy(order="C")


def _check_style(style: object) -> Style:
    if not isinstance(style, Style):
        raise InputError(f"overlay style must be a Style; got {type(style).__name__} (see Style.parse)")
    return style


def _as_point(value: object, what: str) -> np.ndarray:
    """``value`` as a finite ``(2,)`` float array (x, y)."""
    try:
        point = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be 2 numbers (x, y); got {value!r}") from None
    if point.shape != (2,):
        raise InputError(f"{what} must have shape (2,) (x, y); got shape {point.shape}")
    if not np.all(np.isfinite(point)):
        raise InputError(f"{what} must be finite; got {point.tolist()}")
    if np.any(np.abs(point) > MAX_COORD_PX):
        raise InputError(f"{what} {point.tolist()} is more than {MAX_COORD_PX:g} px from the image")
    return point


def _as_box(value: object) -> tuple[float, float, float, float]:
    try:
        box = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"box must be 4 numbers (x0, y0, x1, y1); got {value!r}") from None
    if box.shape != (4,):
        raise InputError(f"box must have shape (4,) (x0, y0, x1, y1); got shape {box.shape}")
    if not np.all(np.isfinite(box)) or np.any(np.abs(box) > MAX_COORD_PX):
        raise InputError(f"box coordinates must be finite and within {MAX_COORD_PX:g} px; got {box.tolist()}")
    x0, y0, x1, y1 = (float(v) for v in box)
    if y1 < y0:
        raise InputError(f"box y1 ({y1:g}) is above y0 ({y0:g}); boxes are (x0, y0, x1, y1), top-left first")
    return x0, y0, x1, y1


def _as_polyline(value: object, index: int) -> np.ndarray:
    """Polyline ``index`` as a ``(K, 2)`` float array; NaN rows (not visible) are allowed, inf is not."""
    try:
        poly = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"polyline {index} must be a (K, 2) array of numbers") from None
    if poly.ndim != 2 or poly.shape[1] != 2:
        raise InputError(f"polyline {index} must have shape (K, 2); got {poly.shape}")
    if np.any(np.isinf(poly)):
        raise InputError(f"polyline {index} contains inf; mark points that are not visible with NaN")
    if np.nanmax(np.abs(poly), initial=0.0) > MAX_COORD_PX:
        raise InputError(f"polyline {index} has points more than {MAX_COORD_PX:g} px from the image")
    return poly


def _as_lines(lines: object) -> list[str]:
    if isinstance(lines, str) or not isinstance(lines, Sequence):
        raise InputError(f"label lines must be a list of strings; got {type(lines).__name__}")
    if not all(isinstance(line, str) for line in lines):
        raise InputError("label lines must all be strings")
    # Hershey fonts are ASCII only: cv2 would draw each other character as '?', say so explicitly.
    return [line.encode("ascii", "replace").decode("ascii") for line in lines]


# --- geometry helpers ---------------------------------------------------------------------------


def _fx(points: np.ndarray) -> np.ndarray:
    """Float pixel coordinates -> int32 fixed point for cv2's ``shift`` argument (same shape)."""
    return np.round(np.asarray(points) * _ONE).astype(np.int32)


def _fx_point(point: np.ndarray) -> tuple[int, int]:
    x, y = _fx(point)
    return int(x), int(y)


def _wrap_offsets(x_min: float, x_max: float, width: int, margin: float, wraps: bool) -> list[float]:
    """The shifts ``k * W`` that bring the x range ``[x_min, x_max]`` (padded by ``margin``) on screen.

    Without wrapping only the shape itself (shift 0) is drawn; cv2 clips what falls outside.
    """
    if not wraps:
        return [0.0]
    k_min = math.ceil((-margin - x_max) / width)
    k_max = math.floor((width - 1 + margin - x_min) / width)
    return [float(k * width) for k in range(k_min, k_max + 1)]


def _split_nan(poly: np.ndarray) -> list[np.ndarray]:
    """``(K, 2)`` -> the runs of consecutive visible (non-NaN) rows with at least 2 points."""
    visible = ~np.any(np.isnan(poly), axis=1)
    # Run boundaries are where visibility flips; pad so runs touching either end are closed.
    edges = np.flatnonzero(np.diff(np.concatenate([[False], visible, [False]]).astype(np.int8)))
    return [poly[start:stop] for start, stop in zip(edges[::2], edges[1::2]) if stop - start >= 2]


def _unwrap_x(run: np.ndarray, width: int) -> np.ndarray:
    """``(K, 2)`` with x made continuous: a step of more than W/2 is a seam crossing, undone by +-W."""
    out = run.copy()
    steps = np.diff(run[:, 0])
    out[1:, 0] -= width * np.cumsum(np.round(steps / width))
    return out


def _dashes(run: np.ndarray, dash: float, gap: float) -> list[np.ndarray]:
    """``(K, 2)`` polyline -> its dashes (each ``(M, 2)``), ``dash`` px on and ``gap`` px off along it.

    Dashing by arc length (not per segment) keeps the pattern even on densely sampled curves.
    """
    seg = np.linalg.norm(np.diff(run, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])  # repeated points would stall np.interp
    run, arc = run[keep], np.concatenate([[0.0], np.cumsum(seg[seg > 1e-9])])
    total = arc[-1]
    pieces = []
    for start in np.arange(0.0, total, dash + gap):
        stop = min(start + dash, total)
        inner = (arc > start) & (arc < stop)
        s = np.concatenate([[start], arc[inner], [stop]])
        pieces.append(np.stack([np.interp(s, arc, run[:, 0]), np.interp(s, arc, run[:, 1])], axis=1))
    return pieces


def _blend_rect(out: np.ndarray, rect: tuple[float, float, float, float], color, alpha: float) -> None:
    """Blend ``color`` over ``rect`` (x0, y0, x1, y1 inclusive, clipped) of ``out`` in place."""
    h, w = out.shape[:2]
    x0, y0 = max(0, math.ceil(rect[0])), max(0, math.ceil(rect[1]))
    x1, y1 = min(w - 1, math.floor(rect[2])), min(h - 1, math.floor(rect[3]))
    if alpha <= 0 or x1 < x0 or y1 < y0:
        return
    roi = out[y0 : y1 + 1, x0 : x1 + 1]
    blended = roi * (1.0 - alpha) + np.asarray(color, dtype=np.float64) * alpha
    roi[...] = np.clip(np.round(blended), 0, 255).astype(np.uint8)


# --- labels -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _LabelLayout:
    box: tuple[int, int, int, int]  # x0, y0, x1, y1, exclusive ends
    scale: float
    font_thickness: int
    line_height: int  # baseline-to-baseline distance
    ascent: int
    pad: int


def _text_block(lines: list[str], scale: float) -> tuple[int, int, int, int, int, int]:
    """(box width, box height, font thickness, line height, ascent, padding) for ``lines`` at ``scale``."""
    font_thickness = max(1, int(scale * 1.2 + 0.5))
    (_, ascent), descent = cv2.getTextSize("Ag", FONT, scale, font_thickness)
    pad = max(2, int(0.4 * ascent + 0.5))
    line_height = ascent + descent + max(1, int(0.35 * ascent + 0.5))
    text_w = max(cv2.getTextSize(line, FONT, scale, font_thickness)[0][0] for line in lines)
    box_w = text_w + 2 * pad
    box_h = ascent + descent + (len(lines) - 1) * line_height + 2 * pad
    return box_w, box_h, font_thickness, line_height, ascent, pad


def _clamp(value: float, low: float, high: float) -> int:
    return int(round(min(max(value, low), high)))


def _label_layout(
    shape: tuple[int, ...], anchor: np.ndarray, keepout: tuple[float, float, float, float], lines, style
) -> _LabelLayout:
    """Where the label goes: above ``keepout`` (x0, y0, x1, y1) if it fits, else below, right, left.

    The box is clamped inside the image along the free direction; if no side has room the text
    shrinks (down to 0.5x), and only then is the box clamped over the keep-out area.
    """
    h, w = shape[:2]
    ax, ay = float(anchor[0]), float(anchor[1])
    kx0, ky0, kx1, ky1 = keepout
    for shrink in (1.0, 0.8, 0.64, 0.5):
        scale = style.text_scale(h) * shrink
        bw, bh, ft, lh, asc, pad = _text_block(lines, scale)
        cx = _clamp(ax - bw / 2, 0, w - bw)  # centred on the anchor, slid inside the image
        cy = _clamp(ay - bh / 2, 0, h - bh)
        candidates = [
            (cx, math.floor(ky0) - bh),  # above
            (cx, math.floor(ky1) + 1),  # below
            (math.floor(kx1) + 1, cy),  # right
            (math.floor(kx0) - bw, cy),  # left
        ]
        for x0, y0 in candidates:
            if bw <= w and bh <= h and 0 <= x0 <= w - bw and 0 <= y0 <= h - bh:
                return _LabelLayout((x0, y0, x0 + bw, y0 + bh), scale, ft, lh, asc, pad)
    x0, y0 = _clamp(ax - bw / 2, 0, max(0, w - bw)), _clamp(ky0 - bh, 0, max(0, h - bh))
    return _LabelLayout((x0, y0, min(w, x0 + bw), min(h, y0 + bh)), scale, ft, lh, asc, pad)


def _keepout_around(anchor: np.ndarray, clearance: float) -> tuple[float, float, float, float]:
    x, y = float(anchor[0]), float(anchor[1])
    return (x - clearance, y - clearance, x + clearance, y + clearance)


def _draw_label_at(out: np.ndarray, layout: _LabelLayout, lines: list[str], style: Style) -> np.ndarray:
    """Draw the background and text of ``layout`` into ``out`` (modified and returned)."""
    x0, y0, x1, y1 = layout.box
    if x1 <= x0 or y1 <= y0:
        return out
    roi = out[y0:y1, x0:x1]
    # Work on a copy of the box region only: blending the full panorama per label would be slow,
    # and drawing inside the region keeps every anti-aliased fringe inside the box.
    overlay = roi.copy()
    bw, bh = x1 - x0, y1 - y0
    radius = max(1, min(layout.pad, bw // 2, bh // 2))
    color = tuple(int(c) for c in style.color)
    cv2.rectangle(overlay, (radius, 0), (bw - 1 - radius, bh - 1), color, cv2.FILLED)
    cv2.rectangle(overlay, (0, radius), (bw - 1, bh - 1 - radius), color, cv2.FILLED)
    for cx, cy in ((radius, radius), (bw - 1 - radius, radius), (radius, bh - 1 - radius)):
        cv2.circle(overlay, (cx, cy), radius, color, cv2.FILLED, cv2.LINE_AA)
    cv2.circle(overlay, (bw - 1 - radius, bh - 1 - radius), radius, color, cv2.FILLED, cv2.LINE_AA)
    alpha = style.label_opacity
    patch = cv2.addWeighted(overlay, alpha, roi, 1.0 - alpha, 0.0)
    for i, line in enumerate(lines):
        origin = (layout.pad, layout.pad + layout.ascent + i * layout.line_height)
        cv2.putText(
            patch, line, origin, FONT, layout.scale, style.text_color(), layout.font_thickness, cv2.LINE_AA
        )
    out[y0:y1, x0:x1] = patch
    return out


def label_box(
    shape: tuple[int, ...], anchor: object, lines: list[str], style: Style, *, clearance: float | None = None
) -> tuple[int, int, int, int]:
    """The ``(x0, y0, x1, y1)`` pixel box (exclusive ends) that :func:`draw_label` fills.

    ``shape``: the image's ``(H, W, ...)``. Useful to lay several labels out without overlaps.
    """
    h = int(shape[0])
    lines = _as_lines(lines)
    if not lines:
        return (0, 0, 0, 0)
    point = _as_point(anchor, "label anchor")
    gap = _default_clearance(style, h) if clearance is None else float(clearance)
    return _label_layout(shape, point, _keepout_around(point, gap), lines, _check_style(style)).box


def _default_clearance(style: Style, height: int) -> float:
    return 2.0 * style.line_thickness(height) + 2.0


def draw_label(
    image: np.ndarray, anchor: object, lines: list[str], style: Style, *, clearance: float | None = None
) -> np.ndarray:
    """Text lines (id, distance, category, ...) on a semi-transparent rounded box near ``anchor``.

    image: ``(H, W, 3)`` uint8. anchor: ``(2,)`` (x, y), the point the label belongs to. The box
    goes above the anchor, ``clearance`` px clear of it (default ``2 * thickness + 2``), is slid
    horizontally to stay inside the image, and flips below (then right, left) when there is no room
    above; it never covers the anchor unless the image is too small for the text even at half size.
    Returns the drawn copy; an empty ``lines`` returns an unchanged copy.
    """
    out = _copy_image(image)
    style = _check_style(style)
    text = _as_lines(lines)
    point = _as_point(anchor, "label anchor")
    if not text:
        return out
    h = out.shape[0]
    gap = _default_clearance(style, h) if clearance is None else float(clearance)
    if not math.isfinite(gap) or gap < 0:
        raise InputError(f"label clearance must be a finite number >= 0; got {clearance!r}")
    layout = _label_layout(out.shape, point, _keepout_around(point, gap), text, style)
    return _draw_label_at(out, layout, text, style)


# --- shapes -------------------------------------------------------------------------------------


def marker_radius(style: Style, height: int) -> float:
    """Radius in px of :func:`draw_marker`'s ring on an image ``height`` px tall."""
    # A fixed fraction of H keeps the marker findable on tall panoramas; 6 x thickness keeps the
    # hole in the middle open when the lines are thick.
    return max(8.0, 6.0 * style.line_thickness(height), height / 50)


def draw_marker(
    image: np.ndarray, pixel: object, style: Style, label: str | None = None, *, wraps: bool = False
) -> np.ndarray:
    """A ring with crosshair arms at ``pixel``, hollow in the middle so the car there stays visible.

    image: ``(H, W, 3)`` uint8. pixel: ``(2,)`` finite (x, y), may be fractional. The arms run from
    0.5 to 1.5 ring radii (:func:`marker_radius`), so nothing is drawn within about 0.5 radii
    minus half a line width of the centre. ``label`` (``\\n`` separates lines) is drawn clear of
    the whole marker. With ``wraps`` a marker near the seam is drawn on both sides. Returns the
    drawn copy.
    """
    out = _copy_image(image)
    style = _check_style(style)
    point = _as_point(pixel, "marker pixel")
    h, w = out.shape[:2]
    thickness = style.line_thickness(h)
    radius = marker_radius(style, h)
    inner, outer = 0.5 * radius, 1.5 * radius
    color = tuple(int(c) for c in style.color)
    if wraps:
        point = np.array([point[0] % w, point[1]])
    for dx in _wrap_offsets(point[0] - outer, point[0] + outer, w, thickness, wraps):
        centre = point + (dx, 0.0)
        cv2.circle(out, _fx_point(centre), int(round(radius * _ONE)), color, thickness, cv2.LINE_AA, SHIFT)
        for direction in ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)):
            d = np.asarray(direction)
            start, stop = _fx_point(centre + inner * d), _fx_point(centre + outer * d)
            cv2.line(out, start, stop, color, thickness, cv2.LINE_AA, SHIFT)
    if label:
        text = _as_lines(label.splitlines())
        reach = outer + thickness
        layout = _label_layout(out.shape, point, _keepout_around(point, reach), text, style)
        out = _draw_label_at(out, layout, text, style)
    return out


def draw_box_2d(
    image: np.ndarray,
    box: object,
    style: Style,
    label: str | None = None,
    *,
    wraps: bool = False,
) -> np.ndarray:
    """A rectangle outline (plus ``style.fill_opacity`` fill, 0 by default) and an optional label.

    image: ``(H, W, 3)`` uint8. box: ``(x0, y0, x1, y1)`` pixels, top-left then bottom-right, edges
    drawn through those coordinates. With ``wraps``, ``x0 > x1`` (or ``x1 > W``) means the box
    crosses the seam; it is drawn in two parts, open at the image edges. Without ``wraps``,
    ``x0 > x1`` is an error. The label (``\\n`` separates lines) goes above the box, else below
    it, never inside unless the box fills the image. Returns the drawn copy.
    """
    out = _copy_image(image)
    style = _check_style(style)
    x0, y0, x1, y1 = _as_box(box)
    h, w = out.shape[:2]
    if wraps:
        span = x1 - x0 if x1 >= x0 else x1 - x0 + w  # x0 > x1: the box runs through the seam
        if span > w:
            raise InputError(f"box {[x0, y0, x1, y1]} is wider than the panorama ({w} px)")
        x0 = x0 % w
        x1 = x0 + span
    elif x1 < x0:
        raise InputError(
            f"box x1 ({x1:g}) is left of x0 ({x0:g}); pass wraps=True for a box across a 360-degree seam"
        )
    thickness = style.line_thickness(h)
    color = tuple(int(c) for c in style.color)
    for dx in _wrap_offsets(x0, x1, w, thickness, wraps):
        rect = (x0 + dx, y0, x1 + dx, y1)
        _blend_rect(out, rect, color, style.fill_opacity)
        top_left, bottom_right = _fx_point(np.array(rect[:2])), _fx_point(np.array(rect[2:]))
        cv2.rectangle(out, top_left, bottom_right, color, thickness, cv2.LINE_AA, SHIFT)
    if label:
        text = _as_lines(label.splitlines())
        mid = (x0 + x1) / 2
        shift = (mid % w) - mid if wraps else 0.0  # label under the box's centre, seam or not
        margin = thickness / 2 + 2
        keepout = (x0 + shift - margin, y0 - margin, x1 + shift + margin, y1 + margin)
        layout = _label_layout(out.shape, np.array([mid + shift, y0]), keepout, text, style)
        out = _draw_label_at(out, layout, text, style)
    return out


def draw_wireframe(
    image: np.ndarray,
    polylines: Sequence[np.ndarray],
    style: Style,
    hidden: Sequence[bool] | None = None,
    *,
    wraps: bool = False,
) -> np.ndarray:
    """Projected 3D box edges as anti-aliased, sub-pixel polylines; hidden edges dashed and thinner.

    image: ``(H, W, 3)`` uint8. polylines: each ``(K, 2)`` float (x, y), an edge sampled densely by
    the caller so it follows the panorama's warp; NaN rows are points that are not visible and
    split the polyline there (runs of one point are dropped). hidden: one flag per polyline (None:
    all visible); hidden edges are drawn dashed at half thickness, under the visible ones. With
    ``wraps``, a step of more than W/2 between consecutive points is a seam crossing: the run is
    unwrapped and drawn at every ``+-W`` shift that shows on screen. Returns the drawn copy.
    """
    out = _copy_image(image)
    style = _check_style(style)
    if isinstance(polylines, np.ndarray) and polylines.ndim == 2:
        raise InputError("polylines must be a list of (K, 2) arrays; wrap a single polyline in a list")
    polys = [_as_polyline(p, i) for i, p in enumerate(polylines)]
    flags = [False] * len(polys) if hidden is None else [bool(f) for f in hidden]
    if len(flags) != len(polys):
        raise InputError(f"hidden has {len(flags)} flags for {len(polys)} polylines; give one per polyline")
    h, w = out.shape[:2]
    thickness = style.line_thickness(h)
    thin = max(1, int(thickness / 2 + 0.5))
    dash, gap = max(4.0, 4.0 * thickness), max(3.0, 3.0 * thickness)
    strokes: dict[bool, list[np.ndarray]] = {False: [], True: []}
    for poly, is_hidden in zip(polys, flags):
        for run in _split_nan(poly):
            if wraps:
                run = _unwrap_x(run, w)
            pieces = _dashes(run, dash, gap) if is_hidden else [run]
            for dx in _wrap_offsets(run[:, 0].min(), run[:, 0].max(), w, thickness, wraps):
                strokes[is_hidden].extend(_fx(piece + (dx, 0.0)).reshape(-1, 1, 2) for piece in pieces)
    color = tuple(int(c) for c in style.color)
    # Hidden first so visible edges sit on top where the two cross.
    for is_hidden, width in ((True, thin), (False, thickness)):
        if strokes[is_hidden]:
            cv2.polylines(out, strokes[is_hidden], False, color, width, cv2.LINE_AA, SHIFT)
    return out

"""Overlay drawing: locality, anti-aliasing, purity, label placement, seam wrapping, validation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from chatstitch.errors import InputError
from chatstitch.rendering.overlay import (
    Style,
    draw_box_2d,
    draw_label,
    draw_marker,
    draw_wireframe,
    label_box,
    marker_radius,
)

WHITE = Style(color=(255, 255, 255))


def black(h: int = 200, w: int = 400) -> np.ndarray:
    return np.zeros((h, w, 3), np.uint8)


def changed(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels that differ in any channel."""
    return np.any(before != after, axis=2)


def distance_to(mask: np.ndarray) -> np.ndarray:
    """(H, W) float: Euclidean distance in px of every pixel to the nearest True pixel of ``mask``."""
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)


@pytest.mark.parametrize("thickness", [None, 5])
def test_box_changes_only_pixels_near_its_outline(thickness):
    image = black()
    box = (100.3, 50.6, 220.2, 150.4)
    style = Style(color=(255, 255, 255), thickness=thickness)
    out = draw_box_2d(image, box, style)
    thickness = style.line_thickness(image.shape[0])
    ideal = np.zeros(image.shape[:2], np.uint8)
    cv2.rectangle(ideal, (100, 51), (220, 150), 255, 1)
    near = distance_to(ideal > 0) <= thickness + 2
    diff = changed(image, out)
    assert diff.any()
    assert not (diff & ~near).any(), "pixels changed away from the outline"
    assert not diff[58:143, 108:213].any(), "interior changed with fill opacity 0"


def test_box_light_fill_stays_light():
    image = np.full((200, 400, 3), 100, np.uint8)
    out = draw_box_2d(image, (100, 50, 220, 150), Style(color=(255, 255, 255), fill_opacity=0.25))
    interior = out[70:130, 120:200].astype(int)
    assert np.all(interior > 100) and np.all(interior <= 100 + 0.25 * 155 + 1)
    with pytest.raises(ValueError):
        Style(fill_opacity=0.5)  # more would hide the car


def test_lines_are_anti_aliased():
    image = black()
    polyline = np.array([[20.0, 20.0], [380.0, 170.0]])
    out = draw_wireframe(image, [polyline], WHITE)
    values = np.unique(out[..., 0])
    intermediate = values[(values > 0) & (values < 255)]
    assert len(intermediate) >= 5, f"only values {values} drawn: no anti-aliasing"


def test_sub_pixel_position_moves_the_line():
    a = draw_wireframe(black(), [np.array([[50.0, 100.0], [350.0, 100.0]])], WHITE)
    b = draw_wireframe(black(), [np.array([[50.0, 100.4], [350.0, 100.4]])], WHITE)
    rows = np.arange(200)
    col_a, col_b = a[:, 200, 0].astype(float), b[:, 200, 0].astype(float)
    centre_a, centre_b = (rows * col_a).sum() / col_a.sum(), (rows * col_b).sum() / col_b.sum()
    assert centre_b - centre_a == pytest.approx(0.4, abs=0.15)


def test_inputs_are_not_modified_in_place():
    image = np.full((200, 400, 3), 60, np.uint8)
    keep = image.copy()
    draw_box_2d(image, (10, 10, 100, 100), Style(fill_opacity=0.2), label="car 1")
    draw_marker(image, (200, 100), WHITE, label="p")
    draw_label(image, (300, 100), ["id 4", "12 m"], WHITE)
    draw_wireframe(image, [np.array([[0.0, 0.0], [399.0, 199.0]])], WHITE, hidden=[True])
    np.testing.assert_array_equal(image, keep)


@pytest.mark.parametrize("height", [200, 1000, 2000])
def test_marker_leaves_its_centre_visible(height):
    image = black(height, 2 * height)
    centre = (height * 0.7, height * 0.5)
    out = draw_marker(image, centre, WHITE)
    diff = changed(image, out)
    cx, cy = int(centre[0]), int(centre[1])
    assert diff.any()
    assert not diff[cy - 1 : cy + 2, cx - 1 : cx + 2].any(), "the marker covers the car at its centre"
    reach = 1.5 * marker_radius(WHITE, height) + WHITE.line_thickness(height) + 2
    ys, xs = np.nonzero(diff)
    assert np.hypot(xs - centre[0], ys - centre[1]).max() <= reach


@pytest.mark.parametrize("corner", ["tl", "tr", "bl", "br"])
def test_label_inside_image_and_off_its_anchor(corner):
    h, w = 240, 480
    x = 0.0 if corner[1] == "l" else w - 1.0
    y = 0.0 if corner[0] == "t" else h - 1.0
    image = np.full((h, w, 3), 128, np.uint8)
    lines = ["partner 12", "23.4 m", "truck"]
    x0, y0, x1, y1 = label_box(image.shape, (x, y), lines, WHITE)
    assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h
    assert not (x0 <= x < x1 and y0 <= y < y1), "label box covers its anchor"
    out = draw_label(image, (x, y), lines, WHITE)
    diff = changed(image, out)
    assert diff.any()
    inside = np.zeros_like(diff)
    inside[y0:y1, x0:x1] = True
    assert not (diff & ~inside).any(), "label drew outside its box"
    assert not diff[int(y), int(x)], "label covers its anchor pixel"


def test_label_goes_above_the_anchor_when_there_is_room():
    x0, y0, x1, y1 = label_box((400, 800, 3), (400, 300), ["id 1"], WHITE)
    assert y1 <= 300 - 2 and x0 < 400 < x1


def test_marker_label_clears_the_marker():
    image = black(300, 600)
    plain = draw_marker(image, (300, 150), WHITE)
    labelled = draw_marker(image, (300, 150), WHITE, label="p 3\n5 m")
    extra = changed(plain, labelled)
    assert extra.any()
    marker = changed(image, plain)
    assert not (extra & marker).any(), "the label overlaps the marker"


@pytest.mark.parametrize("end_x", [405.0, 3.0])
def test_wireframe_wraps_across_the_seam(end_x):
    w = 400
    image = black(200, w)
    polyline = np.array([[w - 5.0, 100.0], [end_x, 100.0]])
    out = draw_wireframe(image, [polyline], WHITE, wraps=True)
    diff = changed(image, out)
    assert diff[:, w - 6 :].any(), "nothing on the right edge"
    assert diff[:, :6].any(), "nothing on the left edge"
    assert not diff[:, 20 : w - 20].any(), "drew across the middle"


def test_without_wraps_a_jump_is_drawn_straight():
    out = draw_wireframe(black(), [np.array([[395.0, 100.0], [3.0, 100.0]])], WHITE)
    assert changed(black(), out)[:, 20:380].any()


@pytest.mark.parametrize("box", [(380, 50, 20, 150), (380, 50, 420, 150)])
def test_box_across_the_seam_is_drawn_in_two_parts(box):
    image = black(200, 400)
    out = draw_box_2d(image, box, WHITE, wraps=True)
    diff = changed(image, out)
    assert diff[:, 375:].any() and diff[:, :25].any()
    assert not diff[:, 30:370].any()
    assert not diff[60:140, [0, 399]].any(), "a vertical edge was drawn at the seam"


def test_reversed_box_without_wraps_is_an_error():
    with pytest.raises(InputError, match="wraps=True"):
        draw_box_2d(black(), (380, 50, 20, 150), WHITE)


def test_nan_splits_a_polyline():
    image = black()
    polyline = np.array([[20.0, 100.0], [40.0, 100.0], [np.nan, np.nan], [80.0, 100.0], [100.0, 100.0]])
    out = draw_wireframe(image, [polyline], WHITE)
    diff = changed(image, out)
    assert diff[:, 25:36].any() and diff[:, 85:96].any()
    assert not diff[:, 45:75].any(), "drew across the invisible part"


def test_hidden_edges_are_dashed_and_thinner():
    image = black(600, 1200)
    edge = np.stack([np.linspace(100, 1100, 200), np.full(200, 300.0)], axis=1)
    solid = changed(image, draw_wireframe(image, [edge], WHITE))
    dashed = changed(image, draw_wireframe(image, [edge], WHITE, hidden=[True]))
    columns = dashed[:, 110:1090].any(axis=0)
    assert 0.3 < columns.mean() < 0.8, "hidden edge is not dashed"
    assert dashed.sum(axis=0).max() < solid.sum(axis=0).max(), "hidden edge is not thinner"


def test_thickness_scales_with_image_height():
    small, big = black(200, 400), black(2000, 4000)
    thin = changed(small, draw_wireframe(small, [np.array([[10.0, 100.0], [390.0, 100.0]])], Style()))
    thick = changed(big, draw_wireframe(big, [np.array([[10.0, 1000.0], [3990.0, 1000.0]])], Style()))
    assert thick[:, 2000].sum() >= 3 * thin[:, 200].sum()
    assert Style().line_thickness(200) == 1 and Style().line_thickness(2000) == 7
    assert Style().text_scale(200) < Style().text_scale(2000) <= 3.0
    assert Style(thickness=4).line_thickness(200) == 4


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: draw_marker(np.zeros((50, 50, 3), np.float32), (10, 10), WHITE), "uint8"),
        (lambda: draw_marker(np.zeros((50, 50), np.uint8), (10, 10), WHITE), r"\(H, W, 3\)"),
        (lambda: draw_marker(black(), (np.nan, 10), WHITE), "finite"),
        (lambda: draw_marker(black(), (1, 2, 3), WHITE), "shape"),
        (lambda: draw_label(black(), (10, 10), "not a list", WHITE), "list of strings"),
        (lambda: draw_box_2d(black(), (10, 50, 20, 40), WHITE), "above y0"),
        (lambda: draw_box_2d(black(), (10, 50, np.inf, 40), WHITE), "finite"),
        (lambda: draw_wireframe(black(), [np.array([[0, 0], [np.inf, 1]])], WHITE), "NaN"),
        (lambda: draw_wireframe(black(), [np.zeros((3, 3))], WHITE), r"\(K, 2\)"),
        (lambda: draw_wireframe(black(), [np.zeros((3, 2))], WHITE, hidden=[True, False]), "one per"),
        (lambda: draw_marker(black(), (10, 10), {"color": (1, 2, 3)}), "Style"),
        (lambda: Style.parse({"fill_opacity": 0.9}), "fill_opacity"),
    ],
)
def test_bad_inputs_raise_input_error(call, message):
    with pytest.raises(InputError, match=message):
        call()

"""The mesh renderer: placement and scale of the asset, anti-aliasing, recolouring, one GL context."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.errors import InputError
from chatstitch.rendering import offscreen
from chatstitch.rendering.mesh_renderer import (
    Lighting,
    material_masks,
    mesh_cache_info,
    render_asset,
)
from chatstitch.tools.view import View

SIZE = (128, 128)


@pytest.fixture(scope="module")
def bank() -> AssetBank:
    return AssetBank.load()


def _silhouette_box(alpha: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(alpha >= 128)
    return int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())


def test_render_shapes_depth_and_transparent_background(bank):
    view = View(azimuth_deg=35.0, elevation_deg=12.0, distance_m=9.0)
    render = render_asset(bank, "sedan", view, SIZE)
    assert render.rgba.shape == (128, 128, 4) and render.rgba.dtype == np.uint8
    assert render.depth.shape == (128, 128) and render.depth.dtype == np.float32
    alpha = render.rgba[..., 3]
    assert 0.05 < (alpha > 0).mean() < 0.9
    # Background is empty: no depth, no colour; every covered pixel has a depth near the orbit distance.
    assert np.all(render.depth[alpha == 0] == 0) and np.all(render.rgba[alpha == 0, :3] == 0)
    covered = render.depth[alpha == 255]
    radius = 0.5 * np.linalg.norm([4.7, 1.8, 1.45])
    assert covered.min() > 9.0 - radius - 0.1 and covered.max() < 9.0 + radius + 0.1
    assert render.K[0, 2] == pytest.approx(63.5) and render.K[1, 2] == pytest.approx(63.5)


def test_mesh_is_scaled_to_real_size_and_recentred_on_its_box(bank):
    """Side view at elevation 0: the silhouette's length is length * f / d, centred on the principal point.

    jeep1 is a real model whose origin is at floor level (and whose file units are not metres): it
    must come out 4.0 m long (its manifest length) and centred vertically like the procedural sedan.
    """
    distance = 12.0
    focal = 600.0
    view = View(azimuth_deg=90.0, elevation_deg=0.0, distance_m=distance)
    for asset_id, length in (("sedan", 4.7), ("jeep1", 4.0)):
        render = render_asset(bank, asset_id, view, (256, 160), focal_px=focal)
        x0, y0, x1, y1 = _silhouette_box(render.rgba[..., 3])
        half_width = bank.get(asset_id).width_m / 2
        # The extreme points sit somewhere between the near and the far side of the box.
        near, far = length * focal / (distance - half_width), length * focal / (distance + half_width)
        assert far * 0.98 <= (x1 - x0 + 1) <= near * 1.02, asset_id
        assert (x0 + x1) / 2 == pytest.approx(render.K[0, 2], abs=3.0), asset_id
        height = bank.get(asset_id).height_m * focal / distance
        assert (y1 - y0 + 1) == pytest.approx(height, rel=0.15), asset_id
        assert (y0 + y1) / 2 == pytest.approx(render.K[1, 2], abs=4.0), asset_id


def test_dims_override_scales_uniformly_by_length(bank):
    view = View(azimuth_deg=90.0, elevation_deg=0.0, distance_m=12.0)
    base = render_asset(bank, "sedan", view, (256, 160), focal_px=500.0)
    longer = render_asset(bank, "sedan", view, (256, 160), focal_px=500.0, dims=(5.64, 1.8, 1.45))
    w0 = np.ptp(np.nonzero(base.rgba[..., 3] >= 128)[1])
    w1 = np.ptp(np.nonzero(longer.rgba[..., 3] >= 128)[1])
    assert w1 / w0 == pytest.approx(1.2, rel=0.04)
    assert longer.box_dims == (5.64, 1.8, 1.45)


def test_focal_from_pixels_per_metre(bank):
    view = View(azimuth_deg=0.0, elevation_deg=5.0, distance_m=10.0)
    render = render_asset(bank, "suv", view, SIZE, pixels_per_metre=12.0)
    assert render.K[0, 0] == pytest.approx(120.0)
    # The box corners project where the silhouette is: the car fills its box's 2D outline.
    corners, z = render.box_corners_px()
    assert np.all(z > 0)
    x0, y0, x1, y1 = _silhouette_box(render.rgba[..., 3])
    assert corners[:, 0].min() - 1 <= x0 and x1 <= corners[:, 0].max() + 1
    assert (x1 - x0) > 0.85 * np.ptp(corners[:, 0])


def test_alpha_is_antialiased_along_the_edge(bank):
    view = View(azimuth_deg=25.0, elevation_deg=10.0, distance_m=8.0)
    render = render_asset(bank, "hatchback", view, SIZE)
    alpha = render.rgba[..., 3]
    partial = (alpha > 0) & (alpha < 255)
    assert len(np.unique(alpha[partial])) >= 8  # 2x supersampling on 4x MSAA: up to 16 levels
    # Partial coverage lies on the silhouette: every such pixel touches the outside within 1 px.
    outside = cv2.dilate((alpha == 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert partial.sum() > 40 and outside[partial].mean() > 0.9
    # Colours of edge pixels are un-premultiplied (not darkened towards the black background).
    inner = cv2.erode((alpha == 255).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert render.rgba[partial & (alpha < 128), :3].mean() > 0.5 * render.rgba[inner, :3].mean()


def test_one_renderer_serves_every_call_and_meshes_are_cached(bank):
    view = View(azimuth_deg=0.0, elevation_deg=10.0, distance_m=9.0)
    render_asset(bank, "van", view, (64, 48))
    first = offscreen._renderer
    assert first is not None
    builds = mesh_cache_info()["builds"]
    render_asset(bank, "van", view, (96, 80))
    render_asset(bank, "van", view, (64, 48), supersample=1)
    assert offscreen._renderer is first
    assert offscreen.get_renderer(10, 10) is first
    assert mesh_cache_info()["builds"] == builds  # same (asset, colour): nothing rebuilt
    render_asset(bank, "van", view, (64, 48), colour="red")
    assert mesh_cache_info()["builds"] == builds + 1
    assert offscreen._renderer is first


def test_recolour_changes_paint_not_glass(bank):
    view = View(azimuth_deg=40.0, elevation_deg=15.0, distance_m=8.0)
    masks = material_masks(bank, "sedan", view, SIZE)
    kernel = np.ones((3, 3), np.uint8)
    paint = cv2.erode(masks["paint"].astype(np.uint8), kernel) > 0
    glass = cv2.erode(masks["glass"].astype(np.uint8), kernel) > 0
    assert paint.sum() > 200 and glass.sum() > 50
    red = render_asset(bank, "sedan", view, SIZE, colour="red").rgba[..., :3].astype(int)
    blue = render_asset(bank, "sedan", view, SIZE, colour=(30, 70, 200)).rgba[..., :3].astype(int)
    assert red[paint, 0].mean() > red[paint, 2].mean() + 40  # red paint is red...
    assert blue[paint, 2].mean() > blue[paint, 0].mean() + 40  # ...blue paint blue
    assert np.abs(red[glass] - blue[glass]).max() <= 2  # glass is untouched


def test_textured_asset_refuses_a_colour(bank):
    view = View(azimuth_deg=0.0, elevation_deg=10.0, distance_m=9.0)
    with pytest.raises(InputError, match="cannot be recoloured"):
        render_asset(bank, "jeep1", view, SIZE, colour="red")


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"size": (0, 10)}, "render size"),
        ({"size": (64.5, 10)}, "whole numbers"),
        ({"focal_px": -3.0}, "focal_px"),
        ({"asset_id": "no_such_car"}, "unknown asset id"),
        ({"colour": "ultraviolet"}, "colour"),
        ({"view": {"azimuth_deg": 0, "elevation_deg": 0, "distance_m": -1}}, "distance_m"),
    ],
)
def test_bad_arguments_are_one_line_input_errors(bank, kwargs, fragment):
    args = {
        "asset_id": "sedan",
        "view": View(azimuth_deg=0.0, elevation_deg=0.0, distance_m=9.0),
        "size": SIZE,
    }
    args.update(kwargs)
    with pytest.raises(InputError, match=fragment) as info:
        render_asset(bank, args.pop("asset_id"), args.pop("view"), args.pop("size"), **args)
    assert "\n" not in str(info.value)


def test_lighting_from_the_panorama_around_the_partner(bank):
    dusk = np.zeros((100, 200, 3), np.uint8)
    dusk[:] = (120, 40, 20)  # BGR: dark blue
    noon = np.full((100, 200, 3), 220, np.uint8)
    box = (80.0, 30.0, 120.0, 60.0)
    dark, bright = Lighting.from_panorama(dusk, box), Lighting.from_panorama(noon, box)
    assert dark.ambient_rgb[2] > dark.ambient_rgb[0]  # bluish
    assert sum(bright.ambient_rgb) > sum(dark.ambient_rgb) and bright.sun_intensity > dark.sun_intensity
    assert Lighting.from_panorama(noon, None) == Lighting()
    view = View(azimuth_deg=30.0, elevation_deg=15.0, distance_m=8.0)
    lit = [render_asset(bank, "suv", view, SIZE, lighting=light).rgba for light in (dark, bright)]
    covered = lit[0][..., 3] == 255
    assert lit[1][covered, :3].mean() > lit[0][covered, :3].mean() + 15

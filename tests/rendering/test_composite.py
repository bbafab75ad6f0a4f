"""See-through compositing on synthetic rigs: placement (IoU with the box), untouched pixels, soft
alpha, occlusion-aware opacity on the partner hidden behind a building, the 360-degree seam, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.errors import InputError
from chatstitch.rendering.cli import composite_command, render_command
from chatstitch.rendering.composite import (
    PartnerAsset,
    SeeThrough,
    composite_partner,
    composite_partner_detailed,
    composite_scene,
    load_depths,
    panorama_points,
    panorama_range,
    render_partner,
    viewer_position,
)
from chatstitch.rendering.synthetic_world import SynthConfig, generate
from chatstitch.stitching import load_images, load_rig, stitch
from chatstitch.tools.perspective import PartnerBox, project_box

ASSET = {
    "sedan": "sedan",
    "suv": "suv",
    "hatchback": "hatchback",
    "van": "van",
    "pickup": "pickup",
    "truck": "truck",
}


def _world(folder: Path, config: SynthConfig):
    generate(config, folder)
    rig = load_rig(folder / "rig.json")
    images, _ = load_images(rig)
    return stitch(rig, images, "calibrated"), json.loads((folder / "scene.json").read_text())


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    """Six 70-degree cameras on an open arc (480x270 each); car 5 is hidden behind a building."""
    folder = tmp_path_factory.mktemp("street") / "world"
    panorama, scene = _world(folder, SynthConfig(n_cameras=6, fov_deg=70.0, width=480, height=270, seed=7))
    return folder, panorama, scene


@pytest.fixture(scope="module")
def ring(tmp_path_factory):
    """A closed 360-degree ring (wrapping panorama)."""
    folder = tmp_path_factory.mktemp("ring") / "world"
    panorama, scene = _world(folder, SynthConfig(n_cameras=6, fov_deg=80.0, width=240, height=136, seed=7))
    assert panorama.wraps
    return folder, panorama, scene


@pytest.fixture(scope="module")
def bank():
    return AssetBank.load()


def _box(car: dict) -> PartnerBox:
    return PartnerBox(
        center=tuple(car["centre_ego"]),
        length_m=car["length"],
        width_m=car["width"],
        height_m=car["height"],
        yaw_deg=car["yaw_deg"],
    )


def _hull(projection, shape) -> np.ndarray:
    points = np.asarray(projection.corners, dtype=np.float32)
    points = points[np.isfinite(points).all(axis=1)]
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [cv2.convexHull(points).astype(np.int32)], 1)
    return mask > 0


def _plain_cars(panorama, scene, lo=8.0, hi=30.0) -> list[tuple[dict, PartnerBox, object]]:
    """Cars in plain view, lo..hi m away, whose box corners project consistently (not on a seam)."""
    out = []
    for car in scene["cars"]:
        if car["occluded_by_building_fraction"] > 0 or car["occluded_by_car_fraction"] > 0:
            continue
        box = _box(car)
        projection = project_box(panorama, box)
        if not (lo <= projection.distance_m <= hi) or projection.bbox is None:
            continue
        x0, y0, x1, y1 = projection.bbox
        if x1 - x0 > 0.25 * panorama.size[1]:
            continue  # split across the two ends of the open arc
        if _hull(projection, panorama.size).sum() < 0.5 * (x1 - x0) * (y1 - y0):
            continue  # corners split by a seam's parallax: the hull is no reference there
        out.append((car, box, projection))
    return sorted(out, key=lambda item: -sum(item[0]["visible_pixels"].values()))


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_rendered_silhouette_matches_the_projected_box(street, bank):
    """IoU of the composited alpha footprint with the box's projected outline (convex hull of its corners)."""
    _, panorama, scene = street
    cars = _plain_cars(panorama, scene)
    assert len(cars) >= 2
    ious = []
    for car, box, projection in cars[:3]:
        render = render_partner(bank, ASSET[car["category"].lower()], box, projection, panorama)
        dense = composite_partner_detailed(panorama.image, projection, render, panorama=panorama, box=box)
        single = composite_partner_detailed(panorama.image, projection, render, wraps=panorama.wraps)
        assert dense.placement.method == "dense" and single.placement.method in ("homography", "affine")
        hull = _hull(projection, panorama.size)
        for result in (dense, single):
            ious.append(_iou(result.to_panorama("alpha") > 0.5, hull))
    print("IoU (dense, 3x3) per car:", [round(v, 3) for v in ious])
    assert min(ious) >= 0.5


def test_panorama_untouched_outside_the_partner_and_alpha_is_soft(street, bank):
    _, panorama, scene = street
    car, box, projection = _plain_cars(panorama, scene)[0]
    before = panorama.image.copy()
    render = render_partner(bank, ASSET[car["category"].lower()], box, projection, panorama)
    style = SeeThrough(label=f"#{car['id']} {car['category']}")
    result = composite_partner_detailed(panorama.image, projection, render, style, panorama=panorama, box=box)
    assert np.array_equal(panorama.image, before)  # the input is never written
    changed = np.any(result.image != panorama.image, axis=2)
    line = style.line_px(panorama.size[0])
    kernel = np.ones((2 * line + 3, 2 * line + 3), np.uint8)
    allowed = cv2.dilate(result.footprint.astype(np.uint8), kernel) > 0
    x0, y0, x1, y1 = result.label_box
    allowed[max(0, y0) : y1, max(0, x0) : x1] = True
    assert changed.sum() > 100
    assert not (changed & ~allowed).any(), "pixels changed outside the partner's region"
    alpha = result.to_panorama("alpha")
    assert ((alpha > 0.02) & (alpha < 0.98)).sum() > 20  # soft, anti-aliased edge
    # The same through the plain function: identical image.
    plain = composite_partner(panorama.image, projection, render, style, panorama=panorama, box=box)
    assert np.array_equal(plain, result.image)


def test_occlusion_aware_hidden_parts_see_through_visible_parts_opaque(street, bank):
    folder, panorama, scene = street
    depths = load_depths(panorama)
    points = panorama_points(panorama, depths)
    hidden_id = scene["hidden_partner_ids"][0]
    hidden_car = next(c for c in scene["cars"] if c["id"] == hidden_id)
    plain_car = _plain_cars(panorama, scene)[0][0]
    style = SeeThrough(opacity=0.65)
    shares = {}
    for car in (hidden_car, plain_car):
        box = _box(car)
        projection = project_box(panorama, box)
        render = render_partner(bank, ASSET[car["category"].lower()], box, projection, panorama)
        viewer = viewer_position(panorama, projection.camera)
        result = composite_partner_detailed(
            panorama.image,
            projection,
            render,
            style,
            occlusion=points,
            viewer=viewer,
            panorama=panorama,
            box=box,
        )
        interior = result.to_panorama("alpha") > 0.99
        opacity = np.median(result.to_panorama("opacity")[interior])
        shares[car["id"]] = (result.hidden_fraction, opacity)
        if car is hidden_car:
            assert result.hidden_fraction > 0.8
            assert opacity == pytest.approx(0.65, abs=0.05)
            # See-through: the building behind still shows (the pixel is between the car and the wall).
            out = result.image[interior].astype(float)
            assert np.abs(out - panorama.image[interior]).mean() > 5
        else:
            assert result.hidden_fraction < 0.2
            assert opacity == pytest.approx(1.0, abs=0.02)
    print("hidden share, median interior opacity:", shares)
    # A per-camera range map is accepted too (less exact for pixels of other cameras).
    ranges = panorama_range(panorama, depths)
    assert ranges.shape == panorama.size and (ranges > 0).mean() > 0.5


def test_partner_across_the_seam_is_drawn_on_both_sides(ring, bank):
    _, panorama, _ = ring
    width = panorama.size[1]
    box = PartnerBox(center=(-8.0, 0.0, 0.75), length_m=4.7, width_m=1.8, height_m=1.45, yaw_deg=90.0)
    projection = project_box(panorama, box)
    assert projection.visible
    render = render_partner(bank, "sedan", box, projection, panorama)
    for kwargs in ({"panorama": panorama, "box": box}, {}):
        out = composite_partner(panorama.image, projection, render, SeeThrough(), wraps=True, **kwargs)
        cols = np.nonzero(np.any(out != panorama.image, axis=(0, 2)))[0]
        assert cols.min() < 10 and cols.max() > width - 10, kwargs.keys()
        assert not np.any(
            out[:, width // 3 : 2 * width // 3] != panorama.image[:, width // 3 : 2 * width // 3]
        )


def test_composite_scene_draws_far_to_near_reports_the_invisible_and_marks(street, bank):
    _, panorama, scene = street
    hidden_id = scene["hidden_partner_ids"][0]
    cars = [next(c for c in scene["cars"] if c["id"] == hidden_id), _plain_cars(panorama, scene)[0][0]]
    items = [
        PartnerAsset(
            id=c["id"], box=_box(c), asset_id=ASSET[c["category"].lower()], colour="red", category="car"
        )
        for c in cars
    ]
    below = PartnerBox(center=(0.0, 0.0, -40.0), length_m=4.0, width_m=1.8, height_m=1.5)
    items.append(PartnerAsset(id="nowhere", box=below, asset_id="sedan"))
    result = composite_scene(panorama, items, bank=bank)
    by_id = {o.id: o for o in result.partners}
    assert by_id[hidden_id].drawn and by_id[cars[1]["id"]].drawn
    assert not by_id["nowhere"].drawn and "not visible" in by_id["nowhere"].reason
    assert result.seconds_render > 0 and result.seconds_composite > 0
    marked = composite_scene(panorama, items[:2], bank=bank, marks=True)
    assert np.any(marked.image != result.image)
    with pytest.raises(InputError, match="cannot be recoloured"):
        composite_scene(
            panorama, [PartnerAsset(id=1, box=_box(cars[1]), asset_id="jeep1", colour="red")], bank=bank
        )


def test_bad_style_and_occlusion_are_input_errors(street, bank):
    _, panorama, scene = street
    car, box, projection = _plain_cars(panorama, scene)[0]
    render = render_partner(bank, "sedan", box, projection, panorama)
    with pytest.raises(InputError, match="opacity"):
        composite_partner(panorama.image, projection, render, {"opacity": 2.0})
    with pytest.raises(InputError, match="occlusion"):
        composite_partner(panorama.image, projection, render, None, occlusion=np.zeros((3, 3), np.float32))
    with pytest.raises(InputError, match="viewer"):
        composite_partner(panorama.image, projection, render, None, occlusion=np.zeros((*panorama.size, 3)))


def _app(command) -> typer.Typer:
    app = typer.Typer()
    app.command()(command)
    return app


def test_composite_and_render_commands(street, tmp_path):
    folder, panorama, scene = street
    result_dir = panorama.save(tmp_path / "stitch")
    hidden_id = scene["hidden_partner_ids"][0]
    chosen = [c for c in scene["cars"] if c["id"] == hidden_id] + [_plain_cars(panorama, scene)[0][0]]
    partners = {
        "partners": [
            {
                "id": c["id"],
                "category": c["category"],
                "position": {"ego": [c["centre_ego"][0], c["centre_ego"][1], 0.0]},
                "yaw_deg": c["yaw_deg"],
                "length_m": c["length"],
                "width_m": c["width"],
                "height_m": c["height"],
                "colour": c["colour"],
            }
            for c in chosen
        ]
    }
    (tmp_path / "partners.json").write_text(json.dumps(partners))
    runner = CliRunner()
    out = tmp_path / "composite.png"
    args = ["--result", str(result_dir), "--partners", str(tmp_path / "partners.json"), "--out", str(out)]
    done = runner.invoke(_app(composite_command), [*args, "--asset", f"{hidden_id}=suv:blue", "--occlusion"])
    assert done.exit_code == 0, done.output
    assert f"partner {hidden_id}: suv" in done.output and "hidden" in done.output
    image = cv2.imread(str(out))
    assert image.shape == panorama.image.shape and np.any(image != panorama.image)
    assert not list(tmp_path.glob(".composite.png.tmp*"))

    bad = runner.invoke(_app(composite_command), [*args, "--asset", "99=suv"])
    assert bad.exit_code == 2 and "no partner 99" in bad.output
    textured = runner.invoke(_app(composite_command), [*args, "--asset", f"{hidden_id}=jeep1:red"])
    assert textured.exit_code == 2 and "cannot be recoloured" in textured.output

    png = tmp_path / "sedan.png"
    done = runner.invoke(
        _app(render_command), ["sedan", "--out", str(png), "--size", "64x48", "--colour", "red"]
    )
    assert done.exit_code == 0, done.output
    rgba = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    assert rgba.shape == (48, 64, 4) and 0 < (rgba[..., 3] > 0).mean() < 1
    bad = runner.invoke(_app(render_command), ["sedan", "--out", str(png), "--size", "big"])
    assert bad.exit_code == 2 and "--size" in bad.output

"""The renderer chosen per request (mesh default, radiance field on demand, a clear error without a
trained field, never a silent mesh) and the frame cache a video shares between its frames."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
import typer
from pydantic import ValidationError
from typer.testing import CliRunner

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.errors import InputError
from chatstitch.rendering.cli import composite_command
from chatstitch.rendering.composite import PartnerAsset, composite_scene
from chatstitch.rendering.field_renderer import check_renderer, field_for
from chatstitch.rendering.frame_cache import (
    FrameCache,
    grow_window,
    quantise_box,
    quantise_focal,
    quantise_view,
)
from chatstitch.rendering.radiance_field import box_aabb, mesh_render_fn, train_field, views_around
from chatstitch.rendering.synthetic_world import SynthConfig, generate
from chatstitch.stitching import load_images, load_rig, stitch
from chatstitch.tools.agent_render import RenderArgs, VideoArgs
from chatstitch.tools.perspective import PartnerBox
from chatstitch.tools.view import View


@pytest.fixture(scope="module")
def ring(tmp_path_factory):
    """A closed 360-degree ring of six 240x136 cameras and its scene."""
    folder = tmp_path_factory.mktemp("ring") / "world"
    generate(SynthConfig(n_cameras=6, fov_deg=80.0, width=240, height=136, seed=7), folder)
    rig = load_rig(folder / "rig.json")
    images, _ = load_images(rig)
    return folder, stitch(rig, images, "calibrated"), json.loads((folder / "scene.json").read_text())


@pytest.fixture(scope="module")
def bank():
    return AssetBank.load()


def _sedan(scene: dict, dx: float = 0.0) -> PartnerAsset:
    """The nearest car of the scene in plain view, drawn as the sedan."""
    cars = [c for c in scene["cars"] if c["occluded_by_building_fraction"] == 0]
    car = min(cars, key=lambda c: float(np.hypot(*c["centre_ego"][:2])))
    x, y, z = car["centre_ego"]
    box = PartnerBox(
        center=(x + dx, y, z),
        length_m=car["length"],
        width_m=car["width"],
        height_m=car["height"],
        yaw_deg=car["yaw_deg"],
    )
    return PartnerAsset(id=car["id"], box=box, asset_id="sedan")


def test_quantisation_grid():
    view = quantise_view(View(azimuth_deg=30.4, elevation_deg=-2.6, distance_m=10.0))
    assert (view.azimuth_deg, view.elevation_deg) == (30.0, -3.0)
    assert abs(view.distance_m / 10.0 - 1.0) <= 0.01 + 1e-9
    assert quantise_view(View(azimuth_deg=30.2, elevation_deg=-2.9, distance_m=10.04)) == view
    assert abs(quantise_focal(300.0) / 300.0 - 1.0) <= 0.01 + 1e-9
    box = PartnerBox(center=(1.00000000001, 2.0, 0.7), length_m=4.0, width_m=1.8, height_m=1.5)
    assert quantise_box(box).center == (1.0, 2.0, 0.7)
    assert grow_window((10, 10, 20, 20), (25, 100)) == (2, 2, 25, 28)


def test_cache_shares_renders_and_placements_between_frames(ring, bank):
    _, panorama, scene = ring
    item = _sedan(scene)
    plain = composite_scene(panorama, [item], bank=bank, labels=False)
    cache = FrameCache()
    first = composite_scene(panorama, [item], bank=bank, labels=False, cache=cache)
    again = composite_scene(panorama, [item], bank=bank, labels=False, cache=cache)
    assert first.partners[0].drawn and again.partners[0].drawn
    assert np.array_equal(first.image, again.image)
    assert cache.stats["place_hit"] == 1 and cache.stats["project_hit"] == 1
    # A quantised view changes the car by a fraction of a degree: the same pixels, nearly the same colours.
    changed_plain = np.any(plain.image != panorama.image, axis=2)
    changed_cached = np.any(first.image != panorama.image, axis=2)
    overlap = (changed_plain & changed_cached).sum() / (changed_plain | changed_cached).sum()
    assert overlap > 0.85
    diff = np.abs(plain.image.astype(int) - first.image.astype(int))[changed_plain | changed_cached]
    assert diff.mean() < 12
    # Moved by 3 cm (towards the ego: its view stays in the same cell of the grid): a new placement,
    # but the same render.
    moved = composite_scene(panorama, [_sedan(scene, dx=-0.03)], bank=bank, labels=False, cache=cache)
    assert moved.partners[0].drawn
    assert cache.stats["render_hit"] >= 1 and cache.stats["place_miss"] == 2


def _add_plain_box(user_dir: Path) -> AssetBank:
    """A user bank with one user-added model ("plain_box"), which has no field until one is built."""
    obj = user_dir.parent / "plain_box.obj"
    obj.write_text(trimesh.creation.box(extents=(1.8, 1.5, 4.5)).export(file_type="obj"))
    bank = AssetBank.load(user_dir=user_dir)
    bank.add(obj, "sedan", asset_id="plain_box")
    return AssetBank.load(user_dir=user_dir)


def test_renderer_is_checked_and_a_missing_field_names_the_command(ring, tmp_path):
    _, panorama, scene = ring
    with pytest.raises(InputError, match="choose one of mesh, field"):
        check_renderer("nerf")
    user_bank = _add_plain_box(tmp_path / "user")
    item = _sedan(scene)
    plain = PartnerAsset(id=item.id, box=item.box, asset_id="plain_box")
    with pytest.raises(InputError, match="chatstitch assets build-field plain_box"):
        composite_scene(panorama, [plain], bank=user_bank, renderer="field")
    with pytest.raises(ValidationError):
        RenderArgs(partner_id="1", renderer="nerf")
    assert RenderArgs(partner_id="1").renderer == "mesh" and VideoArgs(renderer="field").renderer == "field"


@pytest.fixture(scope="module")
def field_bank(tmp_path_factory, bank) -> AssetBank:
    """A user bank holding a tiny sedan field (seconds of training: enough for a silhouette)."""
    user = tmp_path_factory.mktemp("user-bank")
    user_bank = AssetBank.default(user_dir=user)
    entry = bank.get("sedan")
    aabb = box_aabb((entry.length_m, entry.width_m, entry.height_m), entry.frame)
    views = views_around(mesh_render_fn(bank, "sedan", (48, 48)), 24, seed=0, aabb=aabb)
    config = dict(
        steps=150,
        batch_rays=256,
        lr=3e-2,
        log2_table_size=14,
        finest_resolution=128,
        samples_per_ray=64,
        occupancy_resolution=32,
        num_threads=1,
    )
    before = torch.get_num_threads()
    try:
        train_field(views, aabb, config, progress=False).save(user_bank.built_field_path("sedan"))
    finally:
        torch.set_num_threads(before)
    return user_bank


def test_field_renderer_draws_the_partner_where_the_mesh_does(ring, field_bank):
    _, panorama, scene = ring
    item = _sedan(scene)
    assert field_bank.field_path("sedan") == field_bank.built_field_path("sedan")
    mesh = composite_scene(panorama, [item], bank=field_bank, labels=False)
    field = composite_scene(panorama, [item], bank=field_bank, labels=False, renderer="field")
    assert field.partners[0].drawn, field.partners[0].reason
    on_mesh = np.any(mesh.image != panorama.image, axis=2)
    on_field = np.any(field.image != panorama.image, axis=2)
    assert (on_mesh & on_field).sum() / (on_mesh | on_field).sum() > 0.5
    with pytest.raises(InputError, match="own colours"):
        composite_scene(
            panorama,
            [PartnerAsset(id=1, box=item.box, asset_id="sedan", colour="red")],
            bank=field_bank,
            renderer="field",
        )


def test_composite_command_renderer_option(ring, tmp_path):
    _, panorama, scene = ring
    item = _sedan(scene)
    result_dir = panorama.save(tmp_path / "stitch")
    cx, cy, _ = item.box.center
    partners = {
        "partners": [
            {
                "id": item.id,
                "category": "sedan",
                "position": {"ego": [cx, cy, 0.0]},
                "yaw_deg": item.box.yaw_deg,
                "length_m": item.box.length_m,
                "width_m": item.box.width_m,
                "height_m": item.box.height_m,
            }
        ]
    }
    (tmp_path / "partners.json").write_text(json.dumps(partners))
    app = typer.Typer()
    app.command()(composite_command)
    args = ["--result", str(result_dir), "--partners", str(tmp_path / "partners.json")]
    args += ["--out", str(tmp_path / "out.png"), "--asset", f"{item.id}=plain_box"]
    _add_plain_box(tmp_path / "user-bank")
    runner = CliRunner(env={"CHATSTITCH_ASSETS": str(tmp_path / "user-bank")})
    done = runner.invoke(app, [*args, "--renderer", "field"])
    assert done.exit_code == 2 and "chatstitch assets build-field plain_box" in done.output
    done = runner.invoke(app, [*args, "--renderer", "nerf"])
    assert done.exit_code == 2 and "choose one of mesh, field" in done.output
    assert not Path(tmp_path / "out.png").exists()


@pytest.mark.parametrize(
    "asset_id", ["jeep1", "cesium_milk_truck", "sedan", "hatchback", "suv", "van", "pickup", "truck", "bus"]
)
def test_the_bundled_assets_ship_their_fields(bank, asset_id):
    path = bank.field_path(asset_id)
    assert path is not None and path.is_file() and path.stat().st_size < 3e6
    field = field_for(bank, asset_id)
    entry = bank.get(asset_id)
    expected = box_aabb((entry.length_m, entry.width_m, entry.height_m), entry.frame)
    assert np.allclose(field.asset_aabb, expected)

"""The procedural vehicles are deterministic, and the bundled files are exactly their build."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from chatstitch.asset_bank.bank import BUNDLED_DIR, AssetBank
from chatstitch.asset_bank.procedural import (
    PAINT,
    PROCEDURAL_VEHICLES,
    bevelled_prism,
    build_procedural_assets,
    build_vehicle,
)
from chatstitch.asset_bank.real_models import (
    JEEP_FILE,
    MILK_TRUCK_FILE,
    fix_milk_truck_wheels,
)

MESHES = BUNDLED_DIR / "meshes"


def _content(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray, tuple[int, ...]]]:
    scene = trimesh.load(path, force="scene")
    return {
        name: (g.vertices, g.faces, tuple(int(c) for c in g.visual.material.baseColorFactor))
        for name, g in scene.geometry.items()
    }


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> dict[str, Path]:
    return build_procedural_assets(tmp_path_factory.mktemp("procedural"))


def test_builds_are_byte_identical(fresh, tmp_path):
    again = build_procedural_assets(tmp_path)
    assert set(fresh) == {spec.asset_id for spec in PROCEDURAL_VEHICLES}
    for asset_id, path in fresh.items():
        assert path.read_bytes() == again[asset_id].read_bytes(), asset_id


def test_bundled_files_equal_a_fresh_build(fresh):
    for asset_id, path in fresh.items():
        bundled = MESHES / f"{asset_id}.glb"
        if bundled.read_bytes() == path.read_bytes():
            continue
        # another trimesh version may lay the GLB out differently; the content must still match
        want, got = _content(path), _content(bundled)
        assert want.keys() == got.keys(), asset_id
        for name in want:
            np.testing.assert_allclose(got[name][0], want[name][0], atol=1e-6)
            np.testing.assert_array_equal(got[name][1], want[name][1])
            assert got[name][2] == want[name][2]


def test_vehicles_are_small_watertight_and_sized(fresh):
    bank = AssetBank.load()
    for spec in PROCEDURAL_VEHICLES:
        assert fresh[spec.asset_id].stat().st_size < 200_000
        scene = build_vehicle(spec)
        # glTF convention: x left, y up, z forward; origin at the bounding-box centre
        np.testing.assert_allclose(scene.extents, (spec.width_m, spec.height_m, spec.length_m), atol=1e-3)
        np.testing.assert_allclose(scene.bounds.mean(axis=0), 0.0, atol=1e-6)
        assert PAINT in scene.geometry and "glass" in scene.geometry and "tyre" in scene.geometry
        for name, geometry in scene.geometry.items():
            assert geometry.is_watertight and geometry.volume > 0, (spec.asset_id, name)
        paint = scene.geometry[PAINT].visual.material
        assert paint.name == PAINT and tuple(paint.baseColorFactor[:3]) == spec.paint_rgb
        entry = bank.get(spec.asset_id)
        assert entry.dims == (spec.length_m, spec.width_m, spec.height_m)
        assert entry.default_colour.rgb == spec.paint_rgb and entry.recolourable
        assert entry.frame.forward_axis == "+z" and entry.frame.up_axis == "+y"


def test_wheels_stand_on_the_ground_and_the_front_is_plus_z():
    for spec in PROCEDURAL_VEHICLES:
        scene = build_vehicle(spec)
        low = scene.bounds[0][1]
        assert abs(scene.geometry["tyre"].bounds[0][1] - low) < 1e-6
        lights = scene.geometry["light"].vertices[:, 2].mean()
        tails = scene.geometry["taillight"].vertices[:, 2].mean()
        assert lights > 0 > tails, spec.asset_id


def test_bevelled_prism_rejects_a_concave_profile():
    with pytest.raises(ValueError, match="convex"):
        bevelled_prism([(0, 0), (2, 0), (1, 0.2), (2, 1), (0, 1)], 1.0, 0.05)


def test_real_models_are_the_shared_files(shared_data):
    shared_assets = shared_data / "assets"
    assert (MESHES / JEEP_FILE).read_bytes() == (shared_assets / JEEP_FILE).read_bytes()
    fixed = fix_milk_truck_wheels((shared_assets / MILK_TRUCK_FILE).read_bytes())
    assert (MESHES / MILK_TRUCK_FILE).read_bytes() == fixed


def test_milk_truck_wheels_stand_on_the_ground():
    scene = trimesh.load(MESHES / MILK_TRUCK_FILE, force="scene")
    centres = []
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        if name == "Geometry-mesh001":  # the axle with both wheels, used twice
            centres.append(transform[:3, 3])
    assert len(centres) == 2
    centres = np.array(centres)
    np.testing.assert_allclose(centres[:, 1], 0.4278, atol=1e-3)  # wheel radius: on y = 0
    assert centres[:, 0].max() > 1.4 and centres[:, 0].min() < -1.3
    assert abs(scene.bounds[0][1]) < 0.01

"""Asset manifest validation, the bundled bank, safe loading and adding of meshes, and the CLI."""

from __future__ import annotations

import copy
import json
import os
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from chatstitch.asset_bank import bank as bank_module
from chatstitch.asset_bank.bank import BUNDLED_DIR, AssetBank, frame_extents, load_mesh_file
from chatstitch.asset_bank.cli import assets_app
from chatstitch.asset_bank.manifest import (
    MANIFEST_NAME,
    AssetEntry,
    load_manifest,
    parse_manifest,
)
from chatstitch.errors import InputError


@pytest.fixture(autouse=True)
def _user_bank(tmp_path, monkeypatch):
    """Never touch the real ~/.cache: the default user bank is a temporary folder."""
    monkeypatch.setenv("CHATSTITCH_ASSETS", str(tmp_path / "user_bank"))


@pytest.fixture(scope="module")
def bundled() -> AssetBank:
    return AssetBank.load()


def _entry(**overrides) -> dict:
    data = {
        "id": "test_car",
        "name": "Test car",
        "category": "sedan",
        "aliases": ["test car"],
        "default_colour": {"name": "red", "rgb": [200, 30, 30]},
        "recolourable": True,
        "paint_material": "paint",
        "length_m": 4.5,
        "width_m": 1.8,
        "height_m": 1.5,
        "mesh": "meshes/test_car.glb",
        "frame": {"forward_axis": "+z", "up_axis": "+y"},
        "credit": "tests",
        "licence": "MIT",
    }
    data.update(overrides)
    return data


def _box_glb(extents=(1.8, 1.5, 4.5)) -> bytes:
    return trimesh.creation.box(extents=extents).export(file_type="glb")


def _split(data: bytes) -> tuple[dict, bytes]:
    json_len = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20 : 20 + json_len]), data[20 + json_len :]


def _join(gltf: dict, rest: bytes) -> bytes:
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + rest
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def _write_bank(folder: Path, entries: list[dict]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / MANIFEST_NAME).write_text(json.dumps({"version": 1, "assets": entries}))
    return folder


# --------------------------------------------------------------------------- manifest validation


def test_a_valid_entry_parses():
    manifest = parse_manifest({"version": 1, "assets": [_entry()]})
    entry = manifest.assets[0]
    assert entry.dims == (4.5, 1.8, 1.5)
    assert entry.default_colour.bgr == (30, 30, 200)
    assert entry.frame.forward_axis == "+z" and entry.field is None


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"id": "Test Car"}, "id"),
        ({"id": "meshes/sedan.glb"}, "looks like a file path"),
        ({"id": "../sedan"}, "looks like a file path"),
        ({"id": ""}, "id"),
        ({"name": ""}, "name"),
        ({"category": "dragon"}, "category"),
        ({"default_colour": {"name": "red", "rgb": [300, 0, 0]}}, "default_colour"),
        ({"default_colour": {"name": "red"}}, "default_colour.rgb"),
        ({"length_m": 0.0}, "length_m"),
        ({"length_m": -4.0}, "length_m"),
        ({"length_m": 40.0}, "length_m"),
        ({"width_m": 0.2}, "width_m"),
        ({"height_m": float("nan")}, "height_m"),
        ({"height_m": "tall"}, "height_m"),
        ({"mesh": "../outside.glb"}, "mesh"),
        ({"mesh": "/etc/passwd"}, "mesh"),
        ({"mesh": "meshes\\car.glb"}, "mesh"),
        ({"mesh": "C:/car.glb"}, "mesh"),
        ({"mesh": ""}, "mesh"),
        ({"field": "../fields/car.ckpt"}, "field"),
        ({"frame": {"forward_axis": "+y", "up_axis": "-y"}}, "frame"),
        ({"frame": {"forward_axis": "forward", "up_axis": "+y"}}, "frame.forward_axis"),
        ({"recolourable": True, "paint_material": None}, "paint_material"),
        ({"licence": ""}, "licence"),
        ({"aliases": ["!!!"]}, "aliases"),
        ({"colour": "red"}, "colour"),  # unknown field
    ],
)
def test_each_bad_field_is_named(overrides, field):
    with pytest.raises(InputError) as info:
        parse_manifest({"version": 1, "assets": [_entry(**overrides)]}, "manifest")
    message = str(info.value)
    assert field in message
    assert "\n" not in message


def test_duplicate_ids_and_bad_version_are_refused():
    with pytest.raises(InputError, match="more than once"):
        parse_manifest({"version": 1, "assets": [_entry(), _entry()]})
    with pytest.raises(InputError, match="version"):
        parse_manifest({"version": 2, "assets": []})


def test_manifest_file_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_manifest(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_manifest(bad)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"version": 1, "assets": [_entry(length_m=99)]}))
    with pytest.raises(InputError, match=r"assets\[0\]\.length_m"):
        load_manifest(wrong)


# --------------------------------------------------------------------------- the bundled bank


def test_bundled_manifest_loads(bundled):
    ids = bundled.ids
    for expected in (
        "sedan",
        "suv",
        "hatchback",
        "van",
        "pickup",
        "truck",
        "bus",
        "jeep1",
        "cesium_milk_truck",
    ):
        assert expected in ids
    for entry in bundled:
        assert (BUNDLED_DIR / entry.mesh).is_file()
        assert entry.credit and entry.licence
    jeep, truck = bundled.get("jeep1"), bundled.get("cesium_milk_truck")
    assert "Psionic" in jeep.credit and "CC-BY 4.0" in truck.licence and "Cesium" in truck.credit
    assert not jeep.recolourable and not truck.recolourable
    credits = (BUNDLED_DIR / "CREDITS.md").read_text()
    assert "Psionic" in credits and "CC-BY 4.0" in credits


def test_every_bundled_mesh_matches_its_dimensions(bundled):
    for entry in bundled:
        scene = bundled.mesh(entry.id)
        assert scene is bundled.mesh(entry.id)  # cached
        extents = np.array(frame_extents(scene, entry.frame))
        scale = entry.length_m / extents[0]
        scaled = extents * scale
        for got, want in zip(scaled[1:], (entry.width_m, entry.height_m)):
            assert abs(got - want) / want < 0.15, (entry.id, scaled, entry.dims)
        assert entry.frame.up_axis == "+y"  # every bundled mesh is glTF-style y-up


def test_recolour_returns_a_copy(bundled):
    red = bundled.mesh("suv", colour="red")
    paint = red.geometry["paint"].visual.material.baseColorFactor
    assert list(paint[:3]) == [200, 30, 30]
    original = bundled.mesh("suv").geometry["paint"].visual.material.baseColorFactor
    assert list(original[:3]) == list(bundled.get("suv").default_colour.rgb)
    with pytest.raises(InputError, match="not recolourable"):
        bundled.mesh("jeep1", colour="red")


def test_unknown_id_lists_close_ids(bundled):
    with pytest.raises(InputError, match="did you mean 'jeep1'"):
        bundled.get("jeep")
    with pytest.raises(InputError, match="did you mean 'jeep1'"):
        bundled.get("Jeep1")
    with pytest.raises(InputError, match="looks like a file path"):
        bundled.get("../meshes/sedan.glb")
    assert bundled.field_path("sedan").name == "sedan.pt"  # shipped with the bank


# --------------------------------------------------------------------------- refused files


def test_bad_glb_bytes_are_refused(tmp_path, bundled):
    rubbish = tmp_path / "rubbish.glb"
    rubbish.write_bytes(b"this is not a GLB file at all, just text" * 4)
    with pytest.raises(InputError, match="not a valid GLB"):
        bundled.add(rubbish, "sedan", bank_dir=tmp_path / "bank")
    gltf, rest = _split(_box_glb())
    gltf["bufferViews"][0]["byteLength"] = 10**6  # accessors point past the data
    corrupt = tmp_path / "corrupt.glb"
    corrupt.write_bytes(_join(gltf, rest))
    with pytest.raises(InputError, match="not a valid GLB"):
        load_mesh_file(corrupt)
    truncated = tmp_path / "truncated.glb"
    truncated.write_bytes(_box_glb()[:-40])
    with pytest.raises(InputError, match="not a valid GLB"):
        load_mesh_file(truncated)
    assert not (tmp_path / "bank" / MANIFEST_NAME).exists()


def test_a_glb_claiming_50_million_faces_is_refused_before_parsing(tmp_path, monkeypatch):
    gltf, rest = _split(_box_glb())
    gltf["accessors"][0]["count"] = 150_000_000  # 50M triangles of indices
    huge = tmp_path / "huge.glb"
    huge.write_bytes(_join(gltf, rest))

    def no_parse(*args, **kwargs):
        raise AssertionError("trimesh.load must not be reached")

    monkeypatch.setattr(trimesh, "load", no_parse)
    with pytest.raises(InputError, match="50,000,000 triangles"):
        load_mesh_file(huge)


def test_instanced_meshes_count_every_instance(tmp_path, monkeypatch):
    gltf, rest = _split(_box_glb())
    gltf["nodes"] = [{"mesh": 0} for _ in range(10)]
    gltf["scenes"] = [{"nodes": list(range(10))}]
    path = tmp_path / "many.glb"
    path.write_bytes(_join(gltf, rest))
    monkeypatch.setattr(bank_module, "MAX_FACES", 100)  # 10 x 12 = 120 > 100
    with pytest.raises(InputError, match="120 triangles"):
        bank_module.check_mesh_file(path)


def test_too_many_faces_in_obj_and_ply(tmp_path, monkeypatch):
    obj = tmp_path / "box.obj"
    obj.write_text(trimesh.creation.box().export(file_type="obj"))
    monkeypatch.setattr(bank_module, "MAX_FACES", 10)
    with pytest.raises(InputError, match="12 triangles"):
        load_mesh_file(obj)
    monkeypatch.setattr(bank_module, "MAX_FACES", 2_000_000)
    ply = tmp_path / "claim.ply"
    ply.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        b"property float z\nelement face 50000000\nproperty list uchar int vertex_indices\nend_header\n"
    )
    with pytest.raises(InputError, match="50,000,000 triangles"):
        load_mesh_file(ply)


def test_too_large_a_file_is_refused(tmp_path):
    big = tmp_path / "big.glb"
    with big.open("wb") as handle:  # sparse: costs no disk
        handle.truncate(int((bank_module.MAX_FILE_MB + 1) * 2**20))
    with pytest.raises(InputError, match="MiB"):
        load_mesh_file(big)


def test_unsupported_type_and_external_uri(tmp_path):
    stl = tmp_path / "car.stl"
    stl.write_bytes(b"solid x\nendsolid x\n")
    with pytest.raises(InputError, match="not supported"):
        load_mesh_file(stl)
    gltf, rest = _split(_box_glb())
    gltf["buffers"][0]["uri"] = "../../secret.bin"
    external = tmp_path / "external.glb"
    external.write_bytes(_join(gltf, rest))
    with pytest.raises(InputError, match="external file"):
        load_mesh_file(external)


def test_manifest_path_escape_is_refused(tmp_path):
    (tmp_path / "outside.glb").write_bytes(_box_glb())
    bank_dir = _write_bank(tmp_path / "bank", [_entry(mesh="../outside.glb")])
    with pytest.raises(InputError, match="escapes the bank folder"):
        AssetBank.load(bank_dir)
    abs_dir = _write_bank(tmp_path / "bank_abs", [_entry(mesh=str(tmp_path / "outside.glb"))])
    with pytest.raises(InputError, match="absolute"):
        AssetBank.load(abs_dir)


def test_symlink_out_of_the_bank_is_refused(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "x.glb").write_bytes(_box_glb())
    bank_dir = _write_bank(tmp_path / "bank", [_entry(mesh="meshes/test_car.glb")])
    (bank_dir / "meshes").mkdir()
    os.symlink(outside / "x.glb", bank_dir / "meshes" / "test_car.glb")
    with pytest.raises(InputError, match="outside the bank folder"):
        AssetBank.load(bank_dir)
    # a folder symlink leading out is refused the same way
    bank2 = _write_bank(tmp_path / "bank2", [_entry(mesh="meshes/x.glb")])
    os.symlink(outside, bank2 / "meshes")
    with pytest.raises(InputError, match="symlink"):
        AssetBank.load(bank2)


def test_a_symlink_inside_the_bank_is_fine(tmp_path):
    bank_dir = _write_bank(tmp_path / "bank", [_entry(mesh="meshes/test_car.glb")])
    (bank_dir / "store").mkdir()
    (bank_dir / "store" / "real.glb").write_bytes(_box_glb())
    (bank_dir / "meshes").mkdir()
    os.symlink(bank_dir / "store" / "real.glb", bank_dir / "meshes" / "test_car.glb")
    bank = AssetBank.load(bank_dir)
    assert len(bank.mesh("test_car").geometry) == 1


def test_id_as_path_is_refused_everywhere(tmp_path, bundled):
    bank_dir = _write_bank(tmp_path / "bank", [_entry(id="meshes/test_car.glb")])
    with pytest.raises(InputError, match="looks like a file path"):
        AssetBank.load(bank_dir)
    glb = tmp_path / "car.glb"
    glb.write_bytes(_box_glb())
    for bad in ("../evil", "a/b", "car.glb", "~root"):
        with pytest.raises(InputError, match="looks like a file path"):
            bundled.add(glb, "sedan", asset_id=bad, bank_dir=tmp_path / "user")


# --------------------------------------------------------------------------- adding a user's model


def test_add_copies_a_glb_into_the_user_bank(tmp_path):
    glb = tmp_path / "My Car.glb"
    glb.write_bytes(_box_glb((1.8, 1.5, 4.5)))
    user = tmp_path / "user"
    bank = AssetBank.load(user_dir=user)
    entry = bank.add(glb, "sedan", "My car", aliases=["my ride"])
    assert entry.id == "my_car" and entry.category == "sedan"
    assert entry.frame.forward_axis == "+z" and entry.frame.up_axis == "+y"
    assert entry.dims == (4.5, 1.8, 1.5)
    assert (user / "meshes" / "my_car.glb").read_bytes() == glb.read_bytes()
    assert not [p for p in user.rglob("*.tmp")]
    reloaded = AssetBank.load(user_dir=user)
    assert "my_car" in reloaded and "sedan" in reloaded
    assert isinstance(reloaded.mesh("my_car"), trimesh.Scene)
    # a second add appends and derives a fresh id
    second = reloaded.add(glb, "sedan", "My car")
    assert second.id == "my_car_2"
    assert [e["id"] for e in json.loads((user / MANIFEST_NAME).read_text())["assets"]] == [
        "my_car",
        "my_car_2",
    ]


def test_add_converts_obj_and_scales_non_metre_units(tmp_path):
    obj = tmp_path / "truck.obj"
    obj.write_text(trimesh.creation.box(extents=(245.0, 340.0, 750.0)).export(file_type="obj"))  # cm
    (tmp_path / "secret.txt").write_text("not for the bank")
    bank = AssetBank.load(user_dir=tmp_path / "user")
    entry = bank.add(obj, "truck", asset_id="big_truck")
    assert entry.mesh == "meshes/big_truck.glb"
    assert entry.length_m == 7.5 and abs(entry.width_m - 2.45) < 0.01 and abs(entry.height_m - 3.4) < 0.01
    assert load_mesh_file(tmp_path / "user" / entry.mesh).geometry


def test_add_refusals(tmp_path, bundled):
    glb = tmp_path / "car.glb"
    glb.write_bytes(_box_glb())
    with pytest.raises(InputError, match="installed package"):
        bundled.add(glb, "sedan", bank_dir=BUNDLED_DIR)
    with pytest.raises(InputError, match="installed package"):
        bundled.add(glb, "sedan", bank_dir=BUNDLED_DIR / "meshes")
    with pytest.raises(InputError, match="colour 'plaid'"):
        bundled.add(glb, "sedan", colour="plaid", bank_dir=tmp_path / "user")
    with pytest.raises(InputError, match="category 'dragon'"):
        bundled.add(glb, "dragon", bank_dir=tmp_path / "user")
    with pytest.raises(InputError, match="already exists"):
        bundled.add(glb, "sedan", asset_id="suv", bank_dir=tmp_path / "user")
    with pytest.raises(InputError, match="does not exist"):
        bundled.add(tmp_path / "missing.glb", "sedan", bank_dir=tmp_path / "user")
    with pytest.raises(InputError, match="width"):
        bundled.add(glb, "sedan", width_m=9.0, length_m=4.5, height_m=1.5, bank_dir=tmp_path / "user")
    assert sorted(p.name for p in BUNDLED_DIR.joinpath("meshes").iterdir()) == sorted(
        Path(e.mesh).name for e in bundled
    )


# --------------------------------------------------------------------------- CLI


runner = CliRunner()


def test_cli_list_and_show():
    result = runner.invoke(assets_app, ["list"])
    assert result.exit_code == 0, result.output
    assert (
        "cesium_milk_truck" in result.stdout
        and "CC-BY 4.0" in result.stdout
        and "4.7 x 1.9 x 1.75" in result.stdout
    )
    shown = runner.invoke(assets_app, ["show", "jeep1"])
    assert shown.exit_code == 0
    data = json.loads(shown.stdout)
    assert data["id"] == "jeep1" and data["frame"] == {"forward_axis": "-z", "up_axis": "+y"}
    assert set(AssetEntry.model_fields) <= set(data)


def test_cli_errors_are_one_line():
    result = runner.invoke(assets_app, ["show", "dragon"])
    assert result.exit_code == 2
    assert result.stderr.startswith("error: unknown asset id 'dragon'")
    assert result.stderr.count("\n") == 1


def test_cli_add(tmp_path):
    glb = tmp_path / "van.glb"
    glb.write_bytes(_box_glb((2.0, 2.1, 5.2)))
    user = tmp_path / "cli_bank"
    result = runner.invoke(
        assets_app, ["add", str(glb), "--category", "van", "--id", "my_van", "--bank", str(user)]
    )
    assert result.exit_code == 0, result.stderr
    assert "added my_van" in result.stdout
    listed = runner.invoke(assets_app, ["list", "--bank", str(user)])
    assert "my_van" in listed.stdout
    bad = runner.invoke(
        assets_app, ["add", str(glb), "--category", "van", "--id", "a/b", "--bank", str(user)]
    )
    assert bad.exit_code == 2 and "looks like a file path" in bad.stderr
    rubbish = tmp_path / "x.glb"
    rubbish.write_bytes(b"nope")
    refused = runner.invoke(assets_app, ["add", str(rubbish), "--category", "van", "--bank", str(user)])
    assert (
        refused.exit_code == 2
        and refused.stderr.startswith("error: ")
        and "not a valid GLB" in refused.stderr
    )


def test_cli_build_field_trains_and_saves_a_field(tmp_path):
    from chatstitch.rendering.radiance_field import RadianceField

    out = tmp_path / "sedan.pt"
    result = runner.invoke(assets_app, ["build-field", "sedan", "--steps", "30", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "held-out 128x128 PSNR" in result.stdout and out.is_file()
    field = RadianceField.load(out)
    assert field.train_report is None or field.train_report.steps == 30
    unknown = runner.invoke(assets_app, ["build-field", "nope"])
    assert unknown.exit_code == 2


def test_entry_copy_is_independent(bundled):
    entry = bundled.get("sedan")
    data = copy.deepcopy(entry.model_dump(mode="json"))
    assert AssetEntry.model_validate(data) == entry

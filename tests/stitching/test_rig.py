"""Rig validation: every bad input is refused with a message that names the field."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from rig_files import write_rig

from chatstitch.errors import InputError
from chatstitch.stitching.rig import intrinsics_from_fov, load_images, load_rig, rig_from_folder

K = [[50.0, 0.0, 31.5], [0.0, 50.0, 23.5], [0.0, 0.0, 1.0]]


def cam(name: str, image: str, **extra) -> dict:
    return {"name": name, "image": image, "K": K, **extra}


def test_valid_rig_loads_in_order(tiny_images):
    path = write_rig(tiny_images, [cam("a", "a.png"), cam("b", "b.png")], order=["b", "a"])
    rig = load_rig(path)
    assert [c.name for c in rig.ordered] == ["b", "a"]
    images, warnings = load_images(rig)
    assert [im.shape for im in images] == [(48, 64, 3)] * 2
    assert warnings == []


@pytest.mark.parametrize(
    ("cameras", "extra", "expected"),
    [
        ([cam("a", "a.png")], {}, "cameras: List should have at least 2 items"),
        ([cam("a", "a.png"), cam("a", "b.png")], {}, "duplicate camera names: a"),
        (
            [cam("a", "a.png"), {**cam("b", "b.png"), "K": [[1, 0], [0, 1]]}],
            {},
            "cameras[1].K | K must be 3x3",
        ),
        (
            [cam("a", "a.png"), {**cam("b", "b.png"), "K": [[-5, 0, 1], [0, 5, 1], [0, 0, 1]]}],
            {},
            "cameras[1].K | K has a non-positive focal length",
        ),
        (
            [cam("a", "a.png"), cam("b", "b.png", cam2ego=np.eye(4).tolist())],
            {},
            "cam2ego must be given for every camera or for none",
        ),
        (
            [
                cam("a", "a.png", cam2ego=(2 * np.eye(4)).tolist()),
                cam("b", "b.png", cam2ego=np.eye(4).tolist()),
            ],
            {},
            "cameras[0].cam2ego | cam2ego must have last row",
        ),
        ([cam("a", "a.png"), cam("b", "b.png")], {"order": ["a", "c"]}, "order must list every camera name"),
        (
            [cam("a", "a.png"), cam("b", "b.png", dist=[0.1])],
            {},
            "cameras[1].dist = [0.1]: dist must have 4 or 5",
        ),
        (
            [cam("a", "a.png"), cam("b", "b.png")],
            {"colour": "red"},
            "colour = 'red': Extra inputs are not permitted",
        ),
    ],
)
def test_bad_rig_is_refused_naming_the_field(tiny_images, cameras, extra, expected):
    path = write_rig(tiny_images, cameras, **extra)
    with pytest.raises(InputError) as error:
        load_rig(path)
    assert str(path) in str(error.value)
    for fragment in expected.split(" | "):
        assert fragment in str(error.value)


def test_non_finite_number_is_refused(tiny_images):
    path = tiny_images / "rig.json"
    path.write_text(
        '{"cameras": [{"name": "a", "image": "a.png", "K": [[NaN, 0, 1], [0, 5, 1], [0, 0, 1]]},'
        ' {"name": "b", "image": "b.png", "K": [[5, 0, 1], [0, 5, 1], [0, 0, 1]]}]}'
    )
    with pytest.raises(InputError, match=r"cameras\[0\]\.K"):
        load_rig(path)


def test_rotation_that_is_not_orthonormal_is_refused(tiny_images):
    skew = np.eye(4)
    skew[0, 1] = 0.5
    path = write_rig(
        tiny_images, [cam("a", "a.png", cam2ego=skew.tolist()), cam("b", "b.png", cam2ego=np.eye(4).tolist())]
    )
    with pytest.raises(InputError, match="not a rotation"):
        load_rig(path)


def test_missing_file_and_bad_json(tmp_path):
    with pytest.raises(InputError, match="rig file not found"):
        load_rig(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{ not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_rig(tmp_path / "bad.json")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="must be a JSON object"):
        load_rig(tmp_path / "list.json")


def test_missing_and_unreadable_images(tiny_images):
    (tiny_images / "broken.png").write_bytes(b"not an image")
    rig = load_rig(write_rig(tiny_images, [cam("a", "a.png"), cam("b", "missing.png")]))
    with pytest.raises(InputError, match="missing.png: image not found"):
        load_images(rig)
    rig = load_rig(write_rig(tiny_images, [cam("a", "a.png"), cam("b", "broken.png")]))
    with pytest.raises(InputError, match="broken.png: not a readable image"):
        load_images(rig)


def test_different_sizes_are_allowed_with_a_warning(tiny_images):
    cv2.imwrite(str(tiny_images / "big.png"), np.zeros((96, 128, 3), np.uint8))
    rig = load_rig(write_rig(tiny_images, [cam("a", "a.png"), cam("big", "big.png")]))
    _, warnings = load_images(rig)
    assert any("different sizes" in w and "big 128x96" in w for w in warnings)
    assert any("principal point" not in w for w in warnings)


def test_folder_rig_derives_k_from_fov(tiny_images):
    rig = rig_from_folder(tiny_images, 90.0)
    assert [c.name for c in rig.ordered] == ["a", "b"]
    k = rig.ordered[0].intrinsics
    assert math.isclose(k[0, 0], 32.0) and math.isclose(k[0, 2], 31.5) and math.isclose(k[1, 2], 23.5)


def test_folder_rig_errors(tmp_path, tiny_images):
    with pytest.raises(InputError, match="not a folder"):
        rig_from_folder(tmp_path / "nowhere", 60)
    (tmp_path / "one").mkdir()
    with pytest.raises(InputError, match="found 0 image"):
        rig_from_folder(tmp_path / "one", 60)
    with pytest.raises(InputError, match="field of view must be in"):
        rig_from_folder(tiny_images, 0.0)
    with pytest.raises(InputError, match="field of view must be in"):
        intrinsics_from_fov(64, 48, float("nan"))

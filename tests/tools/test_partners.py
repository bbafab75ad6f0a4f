"""Partners files and `chatstitch mark` on the bundled sample street."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from chatstitch.cli import app
from chatstitch.errors import InputError
from chatstitch.stitching import load_rig
from chatstitch.tools.partners import load_partners

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "street"


def test_sample_partners_match_the_ground_truth():
    rig = load_rig(SAMPLE / "rig.json")
    scene = json.loads((SAMPLE / "scene.json").read_text())
    truth = {car["id"]: car for car in scene["cars"]}
    for partner in load_partners(SAMPLE / "partners.json"):
        box = partner.box(rig.ego)
        car = truth[partner.id]
        assert np.allclose(box.center, car["centre_ego"], atol=0.05)  # GPS -> ego to 5 cm
        assert abs((box.yaw_deg - car["yaw_deg"] + 180) % 360 - 180) < 0.1


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (
            '{"partners": [{"id": 1, "position": {"ego": [10, 0]}}, {"id": 1, "position": {"ego": [5, 0]}}]}',
            "duplicate partner ids: 1",
        ),
        ('{"partners": [{"id": 1, "position": {"ego": [10, 0]}, "length_m": -2}]}', "length_m"),
        ('{"partners": [{"id": 1}]}', "position"),
        ("[1, 2", "not valid JSON"),
    ],
)
def test_bad_partners_files(tmp_path, content, fragment):
    path = tmp_path / "p.json"
    path.write_text(content)
    with pytest.raises(InputError, match=fragment.replace("(", r"\(")):
        load_partners(path)


def test_far_partner_is_refused(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('{"partners": [{"id": 9, "position": {"ego": [1500, 0]}}]}')
    rig = load_rig(SAMPLE / "rig.json")
    with pytest.raises(InputError, match="1500 m away"):
        load_partners(path)[0].box(rig.ego)


def test_mark_the_sample_street(tmp_path):
    runner = CliRunner()
    stitched = runner.invoke(app, ["stitch", "--rig", str(SAMPLE / "rig.json"), "--out", str(tmp_path / "s")])
    assert stitched.exit_code == 0, stitched.output
    out = tmp_path / "marked.png"
    result = runner.invoke(
        app,
        [
            "mark",
            "--result",
            str(tmp_path / "s"),
            "--partners",
            str(SAMPLE / "partners.json"),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    lines = [line for line in result.stdout.splitlines() if line.startswith("partner ")]
    assert len(lines) == len(load_partners(SAMPLE / "partners.json"))
    assert (
        "partner 5:" in result.stdout and "in camera" in result.stdout.split("partner 5:")[1].splitlines()[0]
    )
    plain = cv2.imread(str(tmp_path / "s" / "panorama.png"))
    marked = cv2.imread(str(out))
    changed = np.abs(marked.astype(int) - plain.astype(int)).sum(axis=2) > 0
    assert 0.001 < changed.mean() < 0.3  # marks drawn, panorama mostly untouched

"""The command line: help everywhere, one-line errors with exit code 2, the stitch verb end to end."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from chatstitch.cli import app

runner = CliRunner()


@pytest.mark.parametrize(
    "verb", [[], ["stitch"], ["synth"], ["eval"], ["score"], ["mark"], ["assets"], ["assets", "list"]]
)
def test_help_everywhere(verb):
    result = runner.invoke(app, [*verb, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def _one_line_error(result, fragment: str) -> None:
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and fragment in lines[0], result.stderr


def test_missing_rig_is_one_line(tmp_path):
    _one_line_error(
        runner.invoke(app, ["stitch", "--rig", str(tmp_path / "x.json"), "--out", str(tmp_path / "o")]),
        "rig file not found",
    )
    assert not (tmp_path / "o").exists()


def test_images_without_fov(tmp_path):
    _one_line_error(
        runner.invoke(app, ["stitch", "--images", str(tmp_path), "--out", str(tmp_path / "o")]),
        "also give --fov",
    )


def test_bad_rig_field_is_named(tmp_path, tiny_images):
    (tiny_images / "rig.json").write_text(
        '{"cameras": [{"name": "a", "image": "a.png", "K": [[1]]}, '
        '{"name": "b", "image": "b.png", "K": [[1]]}]}'
    )
    result = runner.invoke(
        app, ["stitch", "--rig", str(tiny_images / "rig.json"), "--out", str(tmp_path / "o")]
    )
    _one_line_error(result, "cameras[0].K = [[1]]: K must be 3x3")


def test_bad_synth_config_is_one_line(tmp_path):
    _one_line_error(
        runner.invoke(app, ["synth", "--out", str(tmp_path / "s"), "--cameras", "1"]), "n_cameras"
    )


def test_stitch_folder_writes_contract(weir_small, tmp_path):
    result = runner.invoke(
        app, ["stitch", "--images", str(weir_small), "--fov", "60", "--out", str(tmp_path / "w")]
    )
    assert result.exit_code == 0, result.output
    assert "mean seam PSNR" in result.stdout
    assert {p.name for p in (tmp_path / "w").iterdir()} >= {
        "panorama.png",
        "panorama.npz",
        "report.json",
        "warped",
    }
    score = runner.invoke(app, ["score", str(tmp_path / "w")])
    assert score.exit_code == 0 and '"mean_psnr"' in score.stdout


def test_mark_to_a_name_that_is_no_image_is_one_line(tmp_path):
    """'--out m.txt' was OpenCV's 38-line 'could not find a writer' traceback."""
    result, sample = tmp_path / "street", Path(__file__).resolve().parents[1] / "samples" / "street"
    stitched = runner.invoke(
        app, ["stitch", "--rig", str(sample / "rig.json"), "--out", str(result), "--method", "calibrated"]
    )
    assert stitched.exit_code == 0, stitched.output
    _one_line_error(
        runner.invoke(
            app,
            [
                "mark",
                "--result",
                str(result),
                "--partners",
                "samples/street/partners.json",
                "--out",
                str(tmp_path / "m.txt"),
            ],
        ),
        "give a .png or .jpg file name",
    )
    assert not (tmp_path / "m.txt").exists()

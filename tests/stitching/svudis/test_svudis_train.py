"""``chatstitch train`` end to end at a toy size: a checkpoint that loads and says how it was made."""

from __future__ import annotations

from typer.testing import CliRunner

from chatstitch.cli import app
from chatstitch.stitching.svudis.checkpoint import load_network, read_checkpoint


def test_a_tiny_training_run_writes_a_loadable_checkpoint(tmp_path):
    out = tmp_path / "net.pt"
    args = ["train", "--out", str(out), "--steps", "2", "--batch", "2", "--rings", "5", "--photo-pairs", "2"]
    result = CliRunner().invoke(app, [*args, "--work-dir", str(tmp_path / "rings")])
    assert result.exit_code == 0, result.output
    assert "validation loss" in result.output
    training = read_checkpoint(out)["training"]
    assert training["steps_done"] == 2
    assert training["validation_before"]["loss"] > 0 and training["validation_after"]["loss"] > 0
    assert "1 synthetic rings" in training["data"] and "cpu" in training["machine"]
    load_network(out)


def test_too_few_rings_is_a_one_line_error(tmp_path):
    result = CliRunner().invoke(app, ["train", "--out", str(tmp_path / "x.pt"), "--rings", "2"])
    assert result.exit_code == 2
    assert not (tmp_path / "x.pt").exists()

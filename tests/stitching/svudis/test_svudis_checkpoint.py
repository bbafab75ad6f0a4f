"""Checkpoints: a round trip gives the same network; anything else is a clear refusal."""

from __future__ import annotations

import pytest
import torch

from chatstitch.errors import InputError
from chatstitch.stitching.svudis.checkpoint import (
    BUNDLED_CHECKPOINT,
    load_network,
    read_checkpoint,
    save_checkpoint,
)
from chatstitch.stitching.svudis.network import NetworkConfig, SVUDISNet

SMALL = NetworkConfig(height=96, width=160, grid=4)


def _pair():
    torch.manual_seed(0)
    image = torch.rand(1, 3, 96, 160)
    return image, torch.roll(image, -40, dims=-1), torch.ones(1, 1, 96, 160), torch.ones(1, 1, 96, 160)


def test_round_trip_reproduces_the_network(tmp_path):
    network = SVUDISNet(SMALL).eval()
    with torch.no_grad():
        network.corners.bias.fill_(0.3)  # trained-looking, so a fresh network would differ
    path = save_checkpoint(network, tmp_path / "net.pt", {"steps_done": 0})
    loaded = load_network(path)
    with torch.no_grad():
        expected, got = network(*_pair()), loaded(*_pair())
    assert torch.allclose(expected.homography, got.homography)
    assert torch.allclose(expected.residual, got.residual)
    assert read_checkpoint(path)["training"] == {"steps_done": 0}


def test_missing_foreign_and_mismatched_checkpoints_are_refused(tmp_path):
    with pytest.raises(InputError, match="chatstitch train"):
        load_network(tmp_path / "none.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not torch")
    with pytest.raises(InputError, match="not a readable checkpoint of the SV-UDIS network"):
        load_network(garbage)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(InputError, match="not a checkpoint of the SV-UDIS network"):
        load_network(foreign)
    network = SVUDISNet(SMALL)
    path = save_checkpoint(network, tmp_path / "old.pt", {})
    payload = torch.load(path, weights_only=True)
    payload["version"] = 0
    torch.save(payload, tmp_path / "old.pt")
    with pytest.raises(InputError, match="version 0"):
        load_network(tmp_path / "old.pt")
    payload["version"] = 1
    payload["state"].pop("corners.weight")
    torch.save(payload, tmp_path / "cut.pt")
    with pytest.raises(InputError, match="do not fit"):
        load_network(tmp_path / "cut.pt")


def test_the_bundled_checkpoint_loads_and_says_how_it_was_made():
    payload = read_checkpoint(BUNDLED_CHECKPOINT)
    training = payload["training"]
    assert training["command"].startswith("chatstitch train")
    assert training["steps_done"] > 0 and training["seconds"] > 0 and training["machine"]
    assert BUNDLED_CHECKPOINT.stat().st_size < 30 * 1024 * 1024
    assert isinstance(load_network(), SVUDISNet)

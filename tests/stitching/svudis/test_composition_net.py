"""The composition network: shapes and padding, its unsupervised loss, training that lowers it,
the checkpoint's clear errors, and the shipped network as a seam finder."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from chatstitch.errors import InputError
from chatstitch.stitching.seams import find_owner, overlap_block
from chatstitch.stitching.svudis.composition_net import (
    BUNDLED_CHECKPOINT,
    CompositionConfig,
    CompositionNet,
    CompositionWeights,
    block_tensors,
    boundary_bands,
    composition_loss,
    composition_mask,
    cut_block,
    load_composition_net,
    midline_share,
    save_composition_net,
)

HEIGHT, WIDTH = 48, 64


def _overlapping_masks() -> tuple[torch.Tensor, torch.Tensor]:
    """The first camera on columns 0..39, the second on 24..63: overlap 24..39."""
    first, second = torch.zeros(1, 1, HEIGHT, WIDTH), torch.zeros(1, 1, HEIGHT, WIDTH)
    first[..., :40], second[..., 24:] = 1.0, 1.0
    return first, second


def _images(disagree: slice) -> tuple[torch.Tensor, torch.Tensor]:
    """A smooth shared scene; the second image differs on the columns ``disagree`` (parallax)."""
    gen = torch.Generator().manual_seed(0)
    scene = torch.rand(1, 3, HEIGHT, WIDTH, generator=gen) * 0.2 + 0.4
    other = scene.clone()
    other[..., disagree] += 0.4
    return scene, other


def _share_cut_at(column: int) -> torch.Tensor:
    share = torch.zeros(1, 1, HEIGHT, WIDTH)
    share[..., :column] = 1.0
    return share


def test_the_network_returns_a_share_per_pixel_and_the_blocks_are_padded():
    net = CompositionNet(CompositionConfig(channels=(4, 8, 8)))
    images = (np.full((30, 45, 3), 120, np.float32), np.full((30, 45, 3), 90, np.float32))
    masks = (np.zeros((30, 45), np.uint8), np.zeros((30, 45), np.uint8))
    masks[0][:, :30], masks[1][:, 15:] = 255, 255
    tensors = block_tensors(images, masks, net.config.multiple)
    assert [tuple(t.shape) for t in tensors] == [(1, 3, 32, 48)] * 2 + [(1, 1, 32, 48)] * 2
    assert float(tensors[2][..., 30:, :].sum()) == float(tensors[2][..., 45:].sum()) == 0.0  # padding
    assert torch.allclose(tensors[0][0, :, 0, 0], torch.tensor([120.0, 120.0, 120.0]) / 255)
    assert composition_mask(net, images, masks).shape == (30, 45)
    cut = cut_block(net, images, masks)  # outside the overlap each camera keeps its own pixels
    assert cut[:, :15].all() and not cut[:, 30:].any()


def test_the_boundary_bands_lie_in_the_overlap_next_to_each_cameras_own_pixels():
    first, second = _overlapping_masks()
    near_first, near_second = boundary_bands(first, second, reach=3)
    columns_first = torch.nonzero(near_first[0, 0].any(dim=0)).flatten().tolist()
    columns_second = torch.nonzero(near_second[0, 0].any(dim=0)).flatten().tolist()
    assert columns_first == [24, 25, 26] and columns_second == [37, 38, 39]


def test_the_loss_wants_a_seam_that_meets_both_borders_where_the_images_agree():
    first_mask, second_mask = _overlapping_masks()
    first, second = _images(disagree=slice(28, 34))
    weights = CompositionWeights()

    def loss(share):
        return composition_loss(share, first, second, first_mask, second_mask, weights)[1]

    constant = loss(torch.full((1, 1, HEIGHT, WIDTH), 0.5))
    assert constant["boundary"] == pytest.approx(1.0)  # half of each band goes to the wrong camera
    through = loss(_share_cut_at(31))  # through the disagreement
    beside = loss(_share_cut_at(36))  # where the two agree
    assert through["boundary"] == beside["boundary"] == 0.0
    assert beside["smooth_difference"] == 0.0 < through["smooth_difference"]
    assert beside["loss"] < min(through["loss"], constant["loss"])
    assert loss(midline_share(first_mask, second_mask))["midline"] == 0.0 < beside["midline"]


def test_a_few_training_steps_lower_the_loss():
    torch.manual_seed(0)
    net = CompositionNet(CompositionConfig(channels=(8, 16, 16)))
    first_mask, second_mask = _overlapping_masks()
    first, second = _images(disagree=slice(28, 34))
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3)

    def step() -> float:
        loss, parts = composition_loss(
            net(first, second, first_mask, second_mask), first, second, first_mask, second_mask
        )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        return parts["loss"]

    start = step()
    for _ in range(40):
        end = step()
    assert end < 0.8 * start


def test_checkpoints_round_trip_and_bad_files_are_clear_errors(tmp_path):
    net = CompositionNet(CompositionConfig(channels=(4, 8)))
    path = save_composition_net(net, tmp_path / "c.pt", {"note": "test"})
    loaded = load_composition_net(path)
    assert loaded.config == net.config and not loaded.training
    for key, value in net.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value)
    with pytest.raises(InputError, match="chatstitch train-composition"):
        load_composition_net(tmp_path / "missing.pt")
    torch.save({"format": "something-else"}, tmp_path / "foreign.pt")
    with pytest.raises(InputError, match="not a checkpoint of the composition network"):
        load_composition_net(tmp_path / "foreign.pt")
    payload = torch.load(path, weights_only=True)
    payload["state"].pop(next(iter(payload["state"])))
    torch.save(payload, tmp_path / "short.pt")
    with pytest.raises(InputError, match="do not fit"):
        load_composition_net(tmp_path / "short.pt")


def _pair_on_canvas():
    """Two cameras on a 120 x 400 canvas overlapping on columns 150..249; the second differs on a
    blob of the overlap's left half (parallax)."""
    rng = np.random.default_rng(4)

    texture = cv2.GaussianBlur(rng.uniform(0, 255, (120, 400, 3)).astype(np.float32), (0, 0), 4)
    scene = np.clip((texture - texture.mean()) * 4 + 100, 0, 200).astype(np.uint8)
    other = scene.copy()
    other[30:90, 155:200] += np.uint8(60)
    masks = [np.zeros((120, 400), bool), np.zeros((120, 400), bool)]
    masks[0][:, :250], masks[1][:, 150:] = True, True
    return [np.where(masks[0][..., None], scene, 0), np.where(masks[1][..., None], other, 0)], masks


@pytest.mark.skipif(not BUNDLED_CHECKPOINT.is_file(), reason="no shipped composition checkpoint")
def test_the_shipped_network_partitions_the_overlap_and_its_record_holds_what_it_scored():
    images, masks = _pair_on_canvas()
    owner = find_owner(images, masks, np.ones((2, 3)), [(0, 1)], wraps=False, finder="network")
    assert np.array_equal(owner < 2, masks[0] | masks[1])
    assert not np.any((owner == 0) & ~masks[0]) and not np.any((owner == 1) & ~masks[1])
    assert 0 < np.count_nonzero(owner[:, 150:250] == 0) < np.count_nonzero(masks[0] & masks[1])
    record = torch.load(BUNDLED_CHECKPOINT, weights_only=True)["training"]
    assert record["command"].startswith("chatstitch train-composition")
    # the shipped weights are the ones whose cut scored best on the held-out overlaps, no worse
    # than the midline seam it starts from
    assert record["validation_after_cut"]["loss"] <= record["validation_midline"]["loss"]
    with pytest.raises(ValueError, match="unknown seam finder"):
        find_owner(images, masks, np.ones((2, 3)), [(0, 1)], wraps=False, finder="unet")  # type: ignore[arg-type]


def test_training_writes_a_loadable_checkpoint_with_its_record(tmp_path, monkeypatch):
    """The command's function end to end on overlap blocks of a drawn pair (stitching the training
    rings is what the real command adds): the record compares the network with both seam finders."""
    from chatstitch.stitching.svudis import train_composition as training

    images, masks = _pair_on_canvas()
    block = overlap_block(images, masks, np.ones((2, 3)), 0, 1, wraps=False)
    monkeypatch.setattr(training, "generate_rings", lambda count, work_dir: [tmp_path] * count)
    monkeypatch.setattr(training, "stitched_blocks", lambda folders, log: [block] * len(folders))
    config = training.CompositionTrainConfig(steps=4, rings=5, validate_every=2)
    record = training.train_composition(
        tmp_path / "c.pt", tmp_path, config, CompositionConfig(channels=(4, 8)), log=lambda _: None
    )
    assert record["steps_done"] == 4
    assert record["training_blocks"] == 1 and record["validation_blocks"] == 4
    for key in ("validation_before", "validation_after", "validation_after_cut", "validation_dp"):
        assert set(record[key]) == {"loss", "boundary", "smooth_stitched", "smooth_difference", "midline"}
    assert record["validation_dp"]["midline"] > 0  # the DP cut leaves the midline; the baselines differ
    assert load_composition_net(tmp_path / "c.pt").config.channels == (4, 8)
    with pytest.raises(InputError, match="need at least 5"):
        training.train_composition(tmp_path / "d.pt", tmp_path, training.CompositionTrainConfig(rings=4))

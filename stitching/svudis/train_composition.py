"""``chatstitch train-composition``: unsupervised training of the composition network.

The samples are the overlaps the stitcher itself hands to a seam finder: the training rings of
``chatstitch train`` (seeds the benchmark never uses) stitched with the default method, each
adjacent pair's overlap block at the seam finder's scale (``seams.overlap_block``). Training
flips them left-right and top-bottom and swaps the two cameras at random. The last rings are held
out; validation reports the loss of the network's shares next to the same loss of the two seam
finders it competes with, the midline and OpenCV's DP cut, on the same held-out blocks.
"""

from __future__ import annotations

import copy
import platform
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from chatstitch.errors import InputError
from chatstitch.stitching.metrics import adjacent_pairs
from chatstitch.stitching.seams import OverlapBlock, dp_cut, overlap_block
from chatstitch.stitching.svudis.composition_net import (
    CompositionConfig,
    CompositionNet,
    CompositionWeights,
    block_tensors,
    composition_loss,
    composition_mask,
    cut_block,
    midline_share,
    save_composition_net,
)
from chatstitch.stitching.svudis.data import generate_rings
from chatstitch.stitching.svudis.train import VALIDATION_RINGS, check_ring_count


@dataclass(frozen=True)
class CompositionTrainConfig:
    steps: int = 1500
    lr: float = 1e-3
    rings: int = 40  # the rings of `chatstitch train`; the last VALIDATION_RINGS are held out
    seed: int = 0
    validate_every: int = 250
    max_minutes: float | None = None  # stop early (and still save) after this long

    def as_dict(self) -> dict:
        return asdict(self)


def stitched_blocks(folders: list[Path], log: Callable[[str], None] = print) -> list[OverlapBlock]:
    """Every adjacent pair's overlap block of each rig, stitched with the default method."""
    from chatstitch.stitching.rig import load_images, load_rig
    from chatstitch.stitching.stitcher import stitch

    blocks = []
    for index, folder in enumerate(folders):
        rig = load_rig(folder / "rig.json")
        images, _ = load_images(rig)
        panorama = stitch(rig, images)
        masks, gains = panorama.warp_masks, panorama.exposure_gains
        for i, j in adjacent_pairs(len(images), rig.closed):
            block = overlap_block(panorama.warped, masks, gains, i, j, panorama.wraps)
            if block is not None:
                blocks.append(block)
        log(f"stitched {folder.name} ({index + 1}/{len(folders)}): {len(blocks)} overlap blocks so far")
    return blocks


def _augmented(sample: tuple[torch.Tensor, ...], rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
    first, second, first_mask, second_mask = sample
    if rng.random() < 0.5:
        first, second, first_mask, second_mask = second, first, second_mask, first_mask
    flips = [dim for dim, p in ((-1, rng.random()), (-2, rng.random())) if p < 0.5]
    if flips:
        first, second, first_mask, second_mask = (
            torch.flip(x, flips) for x in (first, second, first_mask, second_mask)
        )
    return first, second, first_mask, second_mask


FINDERS = ("midline", "dp")


def validate(
    network: CompositionNet | None,
    blocks: list[OverlapBlock],
    weights: CompositionWeights,
    finder: str = "",
    cut: bool = False,
) -> dict[str, float]:
    """Mean loss parts over ``blocks`` of the network's shares (``cut``: as the stitcher cuts them),
    or, with no network, of a seam finder's cut (``finder``: midline or dp)."""
    if network is None and finder not in FINDERS:
        raise ValueError(f"unknown seam finder {finder!r}; choose one of {', '.join(FINDERS)}")
    totals: dict[str, float] = {}
    if network is not None:
        network.eval()
    with torch.no_grad():
        for block in blocks:
            first, second, first_mask, second_mask = block_tensors(block.images, block.masks, 1)
            if network is None and finder == "midline":
                share = midline_share(first_mask, second_mask)
            else:
                if network is None:
                    share = dp_cut(block)
                elif cut:
                    share = cut_block(network, block.images, block.masks)
                else:
                    share = composition_mask(network, block.images, block.masks)
                share = torch.from_numpy(share.astype(np.float32))[None, None]
            _, parts = composition_loss(share, first, second, first_mask, second_mask, weights)
            for key, value in parts.items():
                totals[key] = totals.get(key, 0.0) + value
    return {key: round(value / max(len(blocks), 1), 6) for key, value in totals.items()}


def train_composition(
    out: Path,
    work_dir: Path,
    config: CompositionTrainConfig = CompositionTrainConfig(),
    network_config: CompositionConfig | None = None,
    weights: CompositionWeights | None = None,
    log: Callable[[str], None] = print,
) -> dict:
    """Train, validate and save a checkpoint at ``out``; returns the training record saved with it."""
    check_ring_count(config.rings)
    network_config = network_config or CompositionConfig()
    weights = weights or CompositionWeights()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    start = time.perf_counter()
    folders = generate_rings(config.rings, work_dir)
    held_out = config.rings - VALIDATION_RINGS
    training = stitched_blocks(folders[:held_out], log)
    validation = stitched_blocks(folders[held_out:], log)
    if not training or not validation:
        raise InputError("the training rings gave no overlap to learn from")
    prepare_s = time.perf_counter() - start
    samples = [block_tensors(b.images, b.masks, network_config.multiple) for b in training]
    network = CompositionNet(network_config)
    baselines = {finder: validate(None, validation, weights, finder) for finder in FINDERS}
    before = validate(network, validation, weights)
    log(
        f"validation loss: untrained {before['loss']}, midline {baselines['midline']['loss']}, "
        f"dp {baselines['dp']['loss']}"
    )
    optimizer = torch.optim.Adam(network.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, config.steps)
    steps_done, train_start = 0, time.perf_counter()
    best_cut, best_step = validate(network, validation, weights, cut=True)["loss"], 0
    best_state = copy.deepcopy(network.state_dict())
    for step in range(config.steps):
        network.train()
        first, second, first_mask, second_mask = _augmented(samples[rng.integers(len(samples))], rng)
        share = network(first, second, first_mask, second_mask)
        loss, _ = composition_loss(share, first, second, first_mask, second_mask, weights)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(network.parameters(), max_norm=3.0)
        optimizer.step()
        scheduler.step()
        steps_done = step + 1
        out_of_time = (
            config.max_minutes is not None and time.perf_counter() - train_start > 60 * config.max_minutes
        )
        if steps_done % config.validate_every == 0 or steps_done == config.steps or out_of_time:
            soft = validate(network, validation, weights)["loss"]
            cut = validate(network, validation, weights, cut=True)["loss"]
            log(f"step {steps_done}/{config.steps}: validation loss {soft}, cut at one half {cut}")
            if cut < best_cut:  # the stitcher cuts the shares: keep the weights whose cut scores best
                best_cut, best_step, best_state = cut, steps_done, copy.deepcopy(network.state_dict())
        if out_of_time:
            log(f"stopping after {config.max_minutes} minutes")
            break
    network.load_state_dict(best_state)
    after = validate(network, validation, weights)
    after_cut = validate(network, validation, weights, cut=True)
    record = {
        "config": config.as_dict(),
        "weights": asdict(weights),
        "command": " ".join(shlex.quote(a) for a in ["chatstitch", *sys.argv[1:]]),
        "training_blocks": len(training),
        "validation_blocks": len(validation),
        "steps_done": steps_done,
        "prepare_seconds": round(prepare_s, 1),
        "train_seconds": round(time.perf_counter() - train_start, 1),
        "machine": f"{platform.machine()}, {torch.get_num_threads()} torch threads, {platform.platform()}",
        "torch": str(torch.__version__),
        "validation_before": before,
        "validation_after": after,
        "validation_after_cut": after_cut,
        "kept_step": best_step,
        "validation_midline": baselines["midline"],
        "validation_dp": baselines["dp"],
    }
    save_composition_net(network, out, record)
    return record

"""``chatstitch train``: unsupervised training of the SV-UDIS pair network.

The same function runs on a CPU (the default: heads only on a frozen ImageNet backbone, sized to
finish well within an hour on 2 cores), on CUDA, and under ``torchrun`` as DistributedDataParallel
(each process draws its own photo pairs and ring pairs; rank 0 validates and saves). Validation is
the same unsupervised loss on held-out pairs (rings and photos the training never sees), reported
next to the untrained network's (CCL + a similarity fit alone), so a checkpoint says what training bought.
"""

from __future__ import annotations

import os
import platform
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from chatstitch.errors import InputError
from chatstitch.stitching.svudis.checkpoint import save_checkpoint
from chatstitch.stitching.svudis.data import (
    Pair,
    batch_of,
    generate_rings,
    load_training_photos,
    photo_pair,
    ring_pairs,
)
from chatstitch.stitching.svudis.losses import LossWeights, warp_loss
from chatstitch.stitching.svudis.network import NetworkConfig, SVUDISNet

VALIDATION_RINGS = 4  # the last rings generated are held out
VALIDATION_PHOTO_PAIRS = 8


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 1000
    batch: int = 8
    lr: float = 1e-3
    train_backbone: bool = False  # the CPU default keeps ImageNet features fixed
    photo_share: float = 0.5  # of each batch; the rest are synthetic ring pairs
    photo_pairs: int = 300  # cut once per process when the backbone is frozen (fresh ones otherwise)
    rings: int = 40
    seed: int = 0
    validate_every: int = 100
    max_minutes: float | None = None  # stop early (and still save) after this long

    def as_dict(self) -> dict:
        return asdict(self)


def check_ring_count(rings: int) -> None:
    """An ``InputError`` unless some rings are left to train on after the held-out ones."""
    if rings < VALIDATION_RINGS + 1:
        raise InputError(f"--rings {rings}: need at least {VALIDATION_RINGS + 1} (some are held out)")


def _distributed() -> tuple[int, int, torch.device]:
    """(rank, world size, device), starting the process group under torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    device = torch.device(f"cuda:{local}") if torch.cuda.is_available() else torch.device("cpu")
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if device.type == "cuda":
        torch.cuda.set_device(device)
    return (dist.get_rank() if world > 1 else 0), world, device


def _on(device: torch.device, tensors: tuple[torch.Tensor, ...] | None) -> tuple[torch.Tensor, ...] | None:
    return None if tensors is None else tuple(t.to(device, non_blocking=True) for t in tensors)


def _with_features(network: SVUDISNet, pairs: list[Pair], device, chunk: int = 16) -> list[Pair]:
    """The pairs with their frozen-backbone features attached (once per image, kept on the CPU)."""
    network.eval()
    images: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}
    for pair in pairs:  # a ring image is in two pairs, once as reference and once as target
        images.setdefault(id(pair.reference), (pair.reference, pair.reference_valid))
        images.setdefault(id(pair.target), (pair.target, pair.target_valid))
    keys = list(images)
    features: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}
    with torch.no_grad():
        for start in range(0, len(keys), chunk):
            group = keys[start : start + chunk]
            image = torch.stack([images[k][0] for k in group]).to(device)
            valid = torch.stack([images[k][1] for k in group]).to(device)
            eighth, sixteenth = network.features(image, valid)
            for i, key in enumerate(group):
                features[key] = (eighth[i].cpu(), sixteenth[i].cpu())
    for pair in pairs:
        pair.features = (*features[id(pair.reference)], *features[id(pair.target)])
    return pairs


def _validate(network: SVUDISNet, pairs: list[Pair], weights: LossWeights, device) -> dict[str, float]:
    network.eval()
    totals: dict[str, float] = {}
    with torch.no_grad():
        for start in range(0, len(pairs), 8):
            images, features = batch_of(pairs[start : start + 8])
            batch = _on(device, images)
            motion = network(*batch, features=_on(device, features))
            _, parts = warp_loss(*batch, motion, weights)
            for key, value in parts.items():
                totals[key] = totals.get(key, 0.0) + value * len(batch[0])
    return {key: round(value / len(pairs), 5) for key, value in totals.items()}


def train(
    out: Path,
    work_dir: Path,
    config: TrainConfig = TrainConfig(),
    network_config: NetworkConfig | None = None,
    weights: LossWeights | None = None,
    photos_dir: Path | None = None,
    backbone_weights: Path | None = None,
    log: Callable[[str], None] = print,
) -> dict:
    """Train, validate and save a checkpoint at ``out``; returns the training record saved with it."""
    check_ring_count(config.rings)
    network_config = network_config or NetworkConfig()
    weights = weights or LossWeights()
    rank, world, device = _distributed()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed + 7919 * rank)
    size = (network_config.width, network_config.height)
    if world > 1 and rank != 0:
        dist.barrier()  # rank 0 renders the rings first; the others then read them from the cache
    folders = generate_rings(config.rings, work_dir)
    if world > 1 and rank == 0:
        dist.barrier()
    train_rings = ring_pairs(folders[: config.rings - VALIDATION_RINGS], size)
    photos = load_training_photos(photos_dir)
    # Held out: the last rings, and the last photo (cut with its own seed).
    validation = ring_pairs(folders[config.rings - VALIDATION_RINGS :], size)
    held_rng = np.random.default_rng(10_000 + config.seed)
    validation += [photo_pair(photos[-1], size, held_rng) for _ in range(VALIDATION_PHOTO_PAIRS)]
    train_photos = photos[:-1] if len(photos) > 1 else photos

    network = SVUDISNet(network_config, pretrained=True, weights=backbone_weights).to(device)
    network.backbone.requires_grad_(config.train_backbone)
    trainable = [p for p in network.parameters() if p.requires_grad]
    photo_pool: list[Pair] = []
    if not config.train_backbone:
        photo_pool = [
            photo_pair(train_photos[rng.integers(len(train_photos))], size, rng)
            for _ in range(config.photo_pairs)
        ]
        for pairs in (train_rings, photo_pool, validation):
            _with_features(network, pairs, device)
        log(f"features of {len(train_rings) + len(photo_pool) + len(validation)} pairs computed once")
    before = _validate(network, validation, weights, device) if rank == 0 else {}
    if rank == 0:
        log(f"untrained (CCL + similarity fit, heads at zero) validation: {before}")
    model = torch.nn.parallel.DistributedDataParallel(network) if world > 1 else network
    optimizer = torch.optim.AdamW(trainable, lr=config.lr, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=config.steps)
    photo_count = round(config.batch * config.photo_share)
    start, history, step = time.perf_counter(), [], 0
    for step in range(1, config.steps + 1):
        network.train()
        if not config.train_backbone:
            network.backbone.eval()  # frozen BatchNorm statistics
        if photo_pool:
            pairs = [photo_pool[i] for i in rng.integers(len(photo_pool), size=photo_count)]
        else:
            pairs = [
                photo_pair(train_photos[rng.integers(len(train_photos))], size, rng)
                for _ in range(photo_count)
            ]
        pairs += [train_rings[i] for i in rng.integers(len(train_rings), size=config.batch - photo_count)]
        images, features = batch_of(pairs)
        batch = _on(device, images)
        loss, parts = warp_loss(*batch, model(*batch, features=_on(device, features)), weights)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(trainable, 1.0)
        optimizer.step()
        schedule.step()
        elapsed = time.perf_counter() - start
        out_of_time = config.max_minutes is not None and elapsed > 60 * config.max_minutes
        if rank == 0 and (step % config.validate_every == 0 or step == config.steps or out_of_time):
            record = {"step": step, "seconds": round(elapsed, 1), "train": parts}
            record["validation"] = _validate(network, validation, weights, device)
            history.append(record)
            log(
                f"step {step}/{config.steps} {elapsed:.0f} s train {parts['loss']:.4f} "
                f"validation {record['validation']['loss']:.4f}"
            )
        if out_of_time:
            break
    seconds = time.perf_counter() - start
    record = {
        "command": shlex.join(["chatstitch", *sys.argv[1:]]) if sys.argv else "",
        "config": config.as_dict(),
        "loss_weights": weights.as_dict(),
        "steps_done": step,
        "seconds": round(seconds, 1),
        "machine": f"{platform.machine()} {os.cpu_count()} cores, torch {torch.__version__}, "
        f"{torch.get_num_threads()} threads, device {device}"
        + (f" ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else "")
        + (f", {world} processes" if world > 1 else ""),
        "data": f"{len(train_rings)} ring pairs from {config.rings - VALIDATION_RINGS} synthetic rings, "
        f"{len(photo_pool) or 'fresh'} photo pairs cut from {len(train_photos)} photos "
        f"({photos_dir or 'scikit-image bundled'}); validation {len(validation)} held-out pairs",
        "validation_before": before,
        "validation_after": history[-1]["validation"] if history else {},
        "history": history,
        "rank": rank,
    }
    if rank == 0:
        save_checkpoint(network, out, record)
        log(f"saved {out} after {step} steps in {seconds:.0f} s")
    if world > 1:
        dist.barrier()
        dist.destroy_process_group()
    return record

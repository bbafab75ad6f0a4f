"""``chatstitch train`` and ``chatstitch train-composition``: the commands behind the shipped
checkpoints (see ``train.py`` and ``train_composition.py``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from chatstitch.cli_errors import user_errors
from chatstitch.stitching.svudis.checkpoint import BUNDLED_CHECKPOINT
from chatstitch.stitching.svudis.composition_net import BUNDLED_CHECKPOINT as COMPOSITION_CHECKPOINT

DEFAULT_WORK_DIR = Path("bench/work/svudis_train")  # the training rings, shared by both commands

MaxMinutes = Annotated[
    float | None, typer.Option("--max-minutes", min=0.1, help="stop (and save) after this long")
]
WorkDir = Annotated[Path, typer.Option("--work-dir", help="where the training rings are cached")]
Seed = Annotated[int, typer.Option("--seed", help="random seed")]


@user_errors
def train_command(
    out: Annotated[Path, typer.Option("--out", help="checkpoint file to write")] = BUNDLED_CHECKPOINT,
    steps: Annotated[int, typer.Option("--steps", min=1, help="optimiser steps")] = 1000,
    batch: Annotated[int, typer.Option("--batch", min=1, help="pairs per step (per process)")] = 8,
    lr: Annotated[float, typer.Option("--lr", min=0.0, help="AdamW learning rate")] = 1e-3,
    rings: Annotated[
        int, typer.Option("--rings", min=5, help="synthetic rings to train on (4 held out)")
    ] = 40,
    photo_pairs: Annotated[
        int, typer.Option("--photo-pairs", min=0, help="pairs cut from photos (frozen backbone)")
    ] = 300,
    photos: Annotated[
        Path | None,
        typer.Option("--photos", help="folder of photos to cut pairs from (default: scikit-image's)"),
    ] = None,
    backbone: Annotated[str, typer.Option("--backbone", help="mobilenet_v2 or resnet50")] = "mobilenet_v2",
    weights: Annotated[
        Path | None, typer.Option("--weights", help="backbone ImageNet weights (torchvision's file)")
    ] = None,
    train_backbone: Annotated[
        bool, typer.Option("--train-backbone", help="fine-tune the backbone too (for GPUs)")
    ] = False,
    grid: Annotated[int, typer.Option("--grid", min=2, help="mesh cells U = V")] = 12,
    gamma: Annotated[
        float, typer.Option("--gamma", min=0.0, help="weight of the rectangular constraints")
    ] = 0.005,
    max_minutes: MaxMinutes = None,
    work_dir: WorkDir = DEFAULT_WORK_DIR,
    seed: Seed = 0,
) -> None:
    """Train the SV-UDIS pair network, unsupervised; runs on CPU, CUDA and under torchrun (DDP)."""
    from chatstitch.stitching.svudis.losses import LossWeights
    from chatstitch.stitching.svudis.network import NetworkConfig
    from chatstitch.stitching.svudis.train import TrainConfig, train

    config = TrainConfig(
        steps=steps,
        batch=batch,
        lr=lr,
        rings=rings,
        photo_pairs=photo_pairs,
        train_backbone=train_backbone,
        max_minutes=max_minutes,
        seed=seed,
    )
    record = train(
        out,
        work_dir,
        config,
        NetworkConfig(backbone=backbone, grid=grid),
        LossWeights(gamma=gamma),
        photos_dir=photos,
        backbone_weights=weights,
        log=typer.echo,
    )
    if record["rank"] != 0:
        return  # rank 0 validates, saves and reports
    before, after = record["validation_before"], record["validation_after"]
    typer.echo(
        f"validation loss {before.get('loss')} (untrained) -> {after.get('loss')} after "
        f"{record['steps_done']} steps, {record['seconds']:.0f} s"
    )


@user_errors
def train_composition_command(
    out: Annotated[Path, typer.Option("--out", help="checkpoint file to write")] = COMPOSITION_CHECKPOINT,
    steps: Annotated[int, typer.Option("--steps", min=1, help="optimiser steps (one overlap each)")] = 1500,
    lr: Annotated[float, typer.Option("--lr", min=1e-8, help="Adam learning rate")] = 1e-3,
    rings: Annotated[
        int, typer.Option("--rings", min=5, help="synthetic training rings to stitch (4 held out)")
    ] = 40,
    max_minutes: MaxMinutes = None,
    work_dir: WorkDir = DEFAULT_WORK_DIR,
    seed: Seed = 0,
) -> None:
    """Train the composition network (the seam finder `--method svudis-network-seams` uses), unsupervised."""
    from chatstitch.stitching.svudis.train_composition import CompositionTrainConfig, train_composition

    config = CompositionTrainConfig(steps=steps, lr=lr, rings=rings, max_minutes=max_minutes, seed=seed)
    record = train_composition(out, work_dir, config, log=typer.echo)
    typer.echo(
        f"validation loss {record['validation_before']['loss']} (untrained) -> "
        f"{record['validation_after']['loss']}, cut at one half {record['validation_after_cut']['loss']} "
        f"(weights of step {record['kept_step']} of {record['steps_done']}; the midline seam "
        f"{record['validation_midline']['loss']}, the DP cut {record['validation_dp']['loss']}); "
        f"{record['prepare_seconds'] + record['train_seconds']:.0f} s; wrote {out}"
    )

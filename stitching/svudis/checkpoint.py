"""SV-UDIS checkpoints: the network's weights with its configuration and how it was trained.

A checkpoint is one torch file: ``{"format", "version", "network", "state", "training"}``. Loading a
missing, unreadable or mismatched file is an ``InputError`` naming the file and what is wrong;
there is never a silent fall-back to an untrained network.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import torch

from chatstitch.errors import InputError
from chatstitch.stitching.svudis.network import NetworkConfig, SVUDISNet

FORMAT = "chatstitch-svudis"
VERSION = 1
BUNDLED_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "svudis_mobilenet_v2.pt"
CHECKPOINT_ENV = "CHATSTITCH_SVUDIS_CHECKPOINT"


def default_checkpoint() -> Path:
    """``$CHATSTITCH_SVUDIS_CHECKPOINT`` if set, else the checkpoint shipped with the package."""
    return Path(os.environ.get(CHECKPOINT_ENV) or BUNDLED_CHECKPOINT)


def save_checkpoint(network: SVUDISNet, path: Path, training: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "network": network.config.as_dict(),
        "state": {k: v.detach().cpu() for k, v in network.state_dict().items()},
        "training": training,
    }
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: Path) -> dict:
    """The checkpoint's payload, validated; an ``InputError`` for anything that is not ours."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"no SV-UDIS checkpoint at {path}; train one with `chatstitch train --out {path}` "
            f"or unset {CHECKPOINT_ENV}"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a corrupt or foreign file
        raise InputError(f"{path}: not a readable SV-UDIS checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InputError(
            f"{path}: not an SV-UDIS checkpoint (format {payload.get('format')!r})"
            if isinstance(payload, dict)
            else f"{path}: not an SV-UDIS checkpoint"
        )
    if payload.get("version") != VERSION:
        raise InputError(
            f"{path}: checkpoint version {payload.get('version')} but this ChatStitch reads {VERSION}"
        )
    return payload


def load_network(path: Path | None = None) -> SVUDISNet:
    """The trained network (eval mode) from ``path`` or the default checkpoint, cached per file."""
    resolved = Path(path or default_checkpoint()).resolve()
    stamp = resolved.stat().st_mtime_ns if resolved.is_file() else 0
    return _load(str(resolved), stamp)


@lru_cache(maxsize=4)
def _load(path: str, stamp: int) -> SVUDISNet:
    payload = read_checkpoint(Path(path))
    try:
        config = NetworkConfig(**payload["network"])
    except TypeError as exc:
        raise InputError(f"{path}: network configuration does not fit this ChatStitch: {exc}") from exc
    network = SVUDISNet(config, pretrained=False)
    own = network.state_dict()
    state = payload["state"]
    wrong = sorted(k for k in own if k not in state or state[k].shape != own[k].shape)
    extra = sorted(set(state) - set(own))
    if wrong or extra:
        raise InputError(
            f"{path}: weights do not fit the {config.backbone} network "
            f"({len(wrong)} missing or mis-shaped, {len(extra)} unexpected, e.g. {(wrong + extra)[0]})"
        )
    network.load_state_dict(state)
    return network.eval()

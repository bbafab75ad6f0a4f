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


def default_path(env: str, bundled: Path) -> Path:
    """``$env`` if set, else the checkpoint shipped with the package."""
    return Path(os.environ.get(env) or bundled)


def default_checkpoint() -> Path:
    """``$CHATSTITCH_SVUDIS_CHECKPOINT`` if set, else the checkpoint shipped with the package."""
    return default_path(CHECKPOINT_ENV, BUNDLED_CHECKPOINT)


def save_checkpoint(
    network: torch.nn.Module, path: Path, training: dict, fmt: str = FORMAT, version: int = VERSION
) -> Path:
    """Write ``network`` (with its ``config.as_dict()``) and its training record, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": fmt,
        "version": version,
        "network": network.config.as_dict(),
        "state": {k: v.detach().cpu() for k, v in network.state_dict().items()},
        "training": training,
    }
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(
    path: Path,
    fmt: str = FORMAT,
    version: int = VERSION,
    what: str = "SV-UDIS network",
    train_hint: str = "chatstitch train",
    env: str = CHECKPOINT_ENV,
) -> dict:
    """The checkpoint's payload, validated; an ``InputError`` for anything that is not a ``fmt`` file
    of ``version`` (``what`` names the kind in the message, ``train_hint`` the command that makes one)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"no checkpoint of the {what} at {path}; train one with `{train_hint} --out {path}`"
            + (f" or unset {env}" if os.environ.get(env) else "")
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a corrupt or foreign file
        raise InputError(
            f"{path}: not a readable checkpoint of the {what} ({type(exc).__name__}: {exc})"
        ) from exc
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise InputError(
            f"{path}: not a checkpoint of the {what} (format {payload.get('format')!r})"
            if isinstance(payload, dict)
            else f"{path}: not a checkpoint of the {what}"
        )
    if payload.get("version") != version:
        raise InputError(
            f"{path}: checkpoint version {payload.get('version')} but this ChatStitch reads {version}"
        )
    return payload


def restore(path: Path | str, payload: dict, make_config, make_network, what) -> torch.nn.Module:
    """The network of a read checkpoint (eval mode): ``make_config(**payload["network"])``, then
    ``make_network(config)`` with the saved weights. An ``InputError`` if the configuration does not
    fit, or unless the weights have exactly the network's keys with the same shapes; ``what(config)``
    names the network in that message."""
    try:
        config = make_config(**payload["network"])
    except TypeError as exc:
        raise InputError(f"{path}: network configuration does not fit this ChatStitch: {exc}") from exc
    network = make_network(config)
    own, state = network.state_dict(), payload["state"]
    wrong = sorted(k for k in own if k not in state or state[k].shape != own[k].shape)
    extra = sorted(set(state) - set(own))
    if wrong or extra:
        raise InputError(
            f"{path}: weights do not fit the {what(config)} "
            f"({len(wrong)} missing or mis-shaped, {len(extra)} unexpected, e.g. {(wrong + extra)[0]})"
        )
    network.load_state_dict(state)
    return network.eval()


def file_key(path: Path) -> tuple[str, int]:
    """(resolved path, modification time) of a checkpoint: a cache key that a retrained file changes."""
    resolved = Path(path).resolve()
    return str(resolved), resolved.stat().st_mtime_ns if resolved.is_file() else 0


def load_network(path: Path | None = None) -> SVUDISNet:
    """The trained network (eval mode) from ``path`` or the default checkpoint, cached per file."""
    return _load(*file_key(path or default_checkpoint()))


@lru_cache(maxsize=4)
def _load(path: str, stamp: int) -> SVUDISNet:
    return restore(
        path,
        read_checkpoint(Path(path)),
        NetworkConfig,
        lambda config: SVUDISNet(config, pretrained=False),
        lambda config: f"{config.backbone} network",
    )

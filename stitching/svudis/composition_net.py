"""The composition network: where, inside a pair's overlap, the composite shows which camera.

After UDIS2's composition stage. A small UNet looks at a pair's two warped, exposure-compensated
images (each with its warp mask) and predicts, per pixel of their overlap, the share of the first
camera; outside the overlap each camera keeps its own pixels. The encoder is shared by both
images and the decoder sees the difference of their features at every level, so a seam can follow
where the two agree. It is trained unsupervised on the overlaps the stitcher itself produces
(``train_composition``) with UDIS2's two kinds of terms:

- boundary: next to the pixels only one camera sees, the overlap is that camera's (so no image
  edge shows and the seam connects both borders of the overlap);
- smoothness: the mask may change only where the stitched image is smooth and where the two images
  agree (``|grad mask|`` weighted by the stitched image's gradient and by their squared difference);

and one of ours, a weak pull towards the midline seam (``|s - midline|``), which the network also
starts from (``CompositionNet``), so a seam leaves the middle of its overlap only where the images
ask for it. Steps between a covered pixel and an uncovered one are not counted: the edge of the
covered area is no seam.

The stitcher uses it as a seam finder (``seams.find_owner(..., finder="network")``): each pair's
overlap goes to the first camera where the share is at least one half. Each pair decides between its
own two cameras only, which is the paper's product of pairwise masks wherever overlaps are
pairwise (see ``seams``); the blend feathers the seam. Training and inference run on the CPU.

Shapes: images (B, 3, H, W) in [0, 1], masks (B, 1, H, W) in {0, 1}; the share (B, 1, H, W).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from chatstitch.stitching.composition import midline_owner
from chatstitch.stitching.svudis.checkpoint import (
    default_path,
    file_key,
    read_checkpoint,
    restore,
    save_checkpoint,
)

FORMAT = "chatstitch-composition"
VERSION = 1
BUNDLED_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "composition.pt"
CHECKPOINT_ENV = "CHATSTITCH_COMPOSITION_CHECKPOINT"
PRIOR_LOGIT = 4.0  # the midline seam's logit the network's output corrects (a share of 0.98)
TRAIN_COMMAND = "chatstitch train-composition"


@dataclass(frozen=True)
class CompositionConfig:
    channels: tuple[int, ...] = (16, 32, 64, 96)  # per level of the encoder, full size to 1/8

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def multiple(self) -> int:
        """Inputs are padded to a multiple of this (each level halves the size)."""
        return 2 ** (len(self.channels) - 1)


@dataclass(frozen=True)
class CompositionWeights:
    boundary: float = 1.0
    smooth_stitched: float = 10.0
    smooth_difference: float = 10.0
    midline: float = 0.005
    band_px: int = 3  # how far into the overlap the boundary term reaches


def _block(inputs: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(inputs, outputs, 3, padding=1),
        nn.ReLU(inplace=True),
        nn.Conv2d(outputs, outputs, 3, padding=1),
        nn.ReLU(inplace=True),
    )


class CompositionNet(nn.Module):
    """Shared encoder over (image * mask, mask), feature differences as skips, a decoder whose output
    corrects the midline seam's logit, a sigmoid.

    Without the midline to start from, the network trained here never came down to the midline's
    own loss (it learned to put every seam along one edge of its overlap); with it, training only
    has to learn where leaving the middle pays.
    """

    def __init__(self, config: CompositionConfig = CompositionConfig()):
        super().__init__()
        self.config = config
        widths = config.channels
        self.encoder = nn.ModuleList(
            _block(4 if k == 0 else widths[k - 1], widths[k]) for k in range(len(widths))
        )
        self.reduce = nn.ModuleList(nn.Conv2d(widths[k + 1], widths[k], 1) for k in range(len(widths) - 1))
        self.decoder = nn.ModuleList(_block(2 * widths[k], widths[k]) for k in range(len(widths) - 1))
        self.head = nn.Conv2d(widths[0], 1, 1)
        for module in self.modules():
            if isinstance(module, nn.Conv2d):  # He initialisation: torch's default shrinks the signal
                nn.init.kaiming_normal_(module.weight, nonlinearity="relu")  # level by level (as UDIS2)
                nn.init.zeros_(module.bias)
        nn.init.zeros_(self.head.weight)  # untrained, the network is the midline seam

    def _encode(self, image: torch.Tensor, mask: torch.Tensor) -> list[torch.Tensor]:
        x = torch.cat([image * mask, mask], dim=1)
        levels = []
        for k, block in enumerate(self.encoder):
            x = block(x if k == 0 else F.max_pool2d(x, 2))
            levels.append(x)
        return levels

    def forward(
        self, first: torch.Tensor, second: torch.Tensor, first_mask: torch.Tensor, second_mask: torch.Tensor
    ) -> torch.Tensor:
        """(B, 1, H, W) share of the first camera; H and W multiples of ``config.multiple``."""
        a, b = self._encode(first, first_mask), self._encode(second, second_mask)
        skips = [fa - fb for fa, fb in zip(a, b)]
        x = skips[-1]
        for k in range(len(skips) - 2, -1, -1):
            up = F.interpolate(self.reduce[k](x), size=skips[k].shape[-2:], mode="nearest")
            x = self.decoder[k](torch.cat([skips[k], up], dim=1))
        prior = 2 * midline_share(first_mask, second_mask) - 1
        return torch.sigmoid(self.head(x) + PRIOR_LOGIT * prior)


def shares(
    share: torch.Tensor, first_mask: torch.Tensor, second_mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each camera's (B, 1, H, W) weight in the composite: its own pixels, and its share of the overlap."""
    overlap = first_mask * second_mask
    return first_mask - overlap + overlap * share, second_mask - overlap + overlap * (1 - share)


def boundary_bands(
    first_mask: torch.Tensor, second_mask: torch.Tensor, reach: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """The overlap's pixels within ``reach`` of the pixels only the first (only the second) camera sees."""
    overlap = first_mask * second_mask
    size = 2 * reach + 1
    near_first = F.max_pool2d(first_mask - overlap, size, stride=1, padding=reach) * overlap
    near_second = F.max_pool2d(second_mask - overlap, size, stride=1, padding=reach) * overlap
    return near_first, near_second


def midline_share(first_mask: torch.Tensor, second_mask: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) 1 where the first camera is the deeper inside its mask (the midline seam's rule)."""
    out = torch.zeros_like(first_mask)
    for k in range(first_mask.shape[0]):
        masks = [first_mask[k, 0].numpy() > 0, second_mask[k, 0].numpy() > 0]
        out[k, 0] = torch.from_numpy(midline_owner(masks) == 0)
    return out


def _steps(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Absolute differences to the next pixel down (B, C, H-1, W) and right (B, C, H, W-1)."""
    return (x[:, :, 1:] - x[:, :, :-1]).abs(), (x[..., 1:] - x[..., :-1]).abs()


def composition_loss(
    share: torch.Tensor,
    first: torch.Tensor,
    second: torch.Tensor,
    first_mask: torch.Tensor,
    second_mask: torch.Tensor,
    weights: CompositionWeights = CompositionWeights(),
) -> tuple[torch.Tensor, dict[str, float]]:
    """The unsupervised loss of a predicted share, and its parts; sums are per pixel of overlap."""
    overlap = first_mask * second_mask
    area = overlap.sum().clamp(min=1.0)
    weight_first, weight_second = shares(share, first_mask, second_mask)
    stitched = first * weight_first + second * weight_second
    near_first, near_second = boundary_bands(first_mask, second_mask, weights.band_px)
    boundary = ((1 - share) * near_first).sum() / near_first.sum().clamp(min=1.0) + (
        share * near_second
    ).sum() / near_second.sum().clamp(min=1.0)
    # only steps between two covered pixels: the edge of the covered area is no seam
    covered = (first_mask + second_mask).clamp(max=1.0)
    mask_down, mask_right = _steps(weight_first)
    mask_down = mask_down * covered[:, :, 1:] * covered[:, :, :-1]
    mask_right = mask_right * covered[..., 1:] * covered[..., :-1]
    image_down, image_right = (step.sum(dim=1, keepdim=True) for step in _steps(stitched))
    smooth_stitched = ((mask_down * image_down).sum() + (mask_right * image_right).sum()) / area
    difference = ((first - second) ** 2).sum(dim=1, keepdim=True) * overlap
    smooth_difference = (
        (mask_down * (difference[:, :, 1:] + difference[:, :, :-1])).sum()
        + (mask_right * (difference[..., 1:] + difference[..., :-1])).sum()
    ) / area
    midline = (share - midline_share(first_mask, second_mask)).abs().mul(overlap).sum() / area
    loss = (
        weights.boundary * boundary
        + weights.smooth_stitched * smooth_stitched
        + weights.smooth_difference * smooth_difference
        + weights.midline * midline
    )
    named = {
        "loss": loss,
        "boundary": boundary,
        "smooth_stitched": smooth_stitched,
        "smooth_difference": smooth_difference,
        "midline": midline,
    }
    parts = {name: float(value.detach()) for name, value in named.items()}
    return loss, parts


def block_tensors(
    images: tuple[np.ndarray, np.ndarray], masks: tuple[np.ndarray, np.ndarray], multiple: int
) -> tuple[torch.Tensor, ...]:
    """A seam block's two (h, w, 3) float32 BGR 0..255 images and (h, w) uint8 masks -> (1, C, H, W)
    tensors, zero-padded on the bottom and right to multiples of ``multiple`` (padding is unseen)."""
    height, width = masks[0].shape
    pad_h, pad_w = (-height) % multiple, (-width) % multiple
    out = []
    for image in images:
        tensor = torch.from_numpy(np.ascontiguousarray(image[..., ::-1] / 255.0, dtype=np.float32))
        out.append(F.pad(tensor.clamp(0, 1).permute(2, 0, 1)[None], (0, pad_w, 0, pad_h)))
    for mask in masks:
        tensor = torch.from_numpy((mask > 0).astype(np.float32))[None, None]
        out.append(F.pad(tensor, (0, pad_w, 0, pad_h)))
    return tuple(out)


def composition_mask(
    network: CompositionNet, images: tuple[np.ndarray, np.ndarray], masks: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """(h, w) float32 share of the first camera for a seam block (see ``block_tensors``)."""
    height, width = masks[0].shape
    first, second, first_mask, second_mask = block_tensors(images, masks, network.config.multiple)
    with torch.no_grad():
        share = network(first, second, first_mask, second_mask)
    return share[0, 0, :height, :width].numpy()


def cut_block(
    network: CompositionNet, images: tuple[np.ndarray, np.ndarray], masks: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """(h, w) bool: where the first camera shows, the stitcher's rule: in the overlap where its share
    is at least one half, elsewhere where it sees (the share there is untrained)."""
    first, second = masks[0] > 0, masks[1] > 0
    return np.where(first & second, composition_mask(network, images, masks) >= 0.5, first)


def default_composition_checkpoint() -> Path:
    """``$CHATSTITCH_COMPOSITION_CHECKPOINT`` if set, else the checkpoint shipped with the package."""
    return default_path(CHECKPOINT_ENV, BUNDLED_CHECKPOINT)


def save_composition_net(network: CompositionNet, path: Path, training: dict) -> Path:
    return save_checkpoint(network, path, training, FORMAT, VERSION)


def load_composition_net(path: Path | None = None) -> CompositionNet:
    """The trained network (eval mode) from ``path`` or the default checkpoint, cached per file."""
    return _load(*file_key(path or default_composition_checkpoint()))


@lru_cache(maxsize=2)
def _load(path: str, stamp: int) -> CompositionNet:
    payload = read_checkpoint(
        Path(path), FORMAT, VERSION, what="composition network", train_hint=TRAIN_COMMAND, env=CHECKPOINT_ENV
    )
    return restore(path, payload, CompositionConfig, CompositionNet, lambda config: "composition network")

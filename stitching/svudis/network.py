"""The SV-UDIS pair network: masked features, CCL, a homography head and a mesh head.

Inputs are a reference and a target image at the network's size, (B, 3, H, W) RGB in [0, 1],
with their cylinder masks (B, 1, H, W). Stage one correlates the 1/16 features (CCL), fits a
similarity to the mutual matches by re-weighted least squares (stable where a free homography fit
to a small overlap is not) and lets the homography head move its four corners, within bounds (the
4-point parameterisation, turned into 3x3 by DLT). Stage two warps the reference's 1/8 features
into the target frame with that homography, correlates them locally and turns the flow into the
residual motion of the target's (U+1) x (V+1) control points, which the mesh head corrects. Both
heads start at zero, so an untrained network is CCL + a similarity fit on ImageNet features;
training teaches the corrections. ``refine`` repeats the local stage at any input size and fits
an affine correction to its matches: the stitcher's finer homography.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from kornia.geometry.transform import get_perspective_transform
from torch import nn

from chatstitch.stitching.svudis.backbone import make_backbone, normalise
from chatstitch.stitching.svudis.correlation import (
    Correlation,
    cell_coordinates,
    contextual_correlation,
    local_correlation,
)
from chatstitch.stitching.svudis.warping import sample_at, transform_points

DISTINCT_MARGIN = 0.02  # a match counts as support only if it beats the runner-up by this much


@dataclass(frozen=True)
class NetworkConfig:
    backbone: str = "mobilenet_v2"
    height: int = 192  # network input, pixels (multiples of 16)
    width: int = 320
    grid: int = 12  # U = V cells of the mesh
    temperature: float = 20.0  # sharpness of the CCL's soft assignment
    refine_radius: float = 3.0  # 1/8 cells searched around the homography's guess
    corner_scale: float = 0.1  # homography head output x image size = corner offsets (pixels)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Motion:
    """A pair's motion in network pixels: H (B, 3, 3) target -> reference, residual (B, U+1, V+1, 2)."""

    homography: torch.Tensor
    residual: torch.Tensor
    confidence: torch.Tensor  # (B,) mean CCL confidence over the target's valid cells
    support: torch.Tensor  # (B,) distinct mutual 1/16 matches behind H (all cells with ``initial``)


def _head(cin: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, 32, 3, padding=1),
        nn.ReLU(inplace=True),
        nn.Conv2d(32, 64, 3, 2, 1),
        nn.ReLU(inplace=True),
    )


class SVUDISNet(nn.Module):
    def __init__(self, config: NetworkConfig = NetworkConfig(), pretrained: bool = True, weights=None):
        super().__init__()
        if config.height % 16 or config.width % 16:
            raise ValueError(f"network size {config.width}x{config.height} must be multiples of 16")
        self.config = config
        self.backbone = make_backbone(config.backbone, weights, pretrained)
        cells = (config.height // 16 + 1) // 2 * ((config.width // 16 + 1) // 2)
        self.homography_convs = _head(3)
        self.homography_fc = nn.Sequential(
            nn.Conv2d(64, 64, 3, 2, 1), nn.ReLU(inplace=True), nn.Flatten(), nn.LazyLinear(256), nn.ReLU(True)
        )
        self.corners = nn.Linear(256, 8)
        self.mesh_convs = nn.Sequential(_head(3), nn.Conv2d(64, 64, 3, padding=1), nn.ReLU(inplace=True))
        self.mesh_out = nn.Conv2d(64, 2, 1)
        for layer in (self.corners, self.mesh_out):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)
        self._cells = cells
        # Materialise the lazy layer so state dicts load before the first forward.
        with torch.no_grad():
            probe = torch.zeros(1, 3, config.height // 16, config.width // 16)
            self.homography_fc(self.homography_convs(probe))

    def features(self, image: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Masked (1/8, 1/16) features: the cylinder's black border never counts as structure."""
        eighth, sixteenth = self.backbone(normalise(image) * valid)
        return eighth * _pooled(valid, eighth), sixteenth * _pooled(valid, sixteenth)

    def forward(
        self,
        reference: torch.Tensor,
        target: torch.Tensor,
        reference_valid: torch.Tensor,
        target_valid: torch.Tensor,
        initial: torch.Tensor | None = None,
        features: tuple[torch.Tensor, ...] | None = None,
    ) -> Motion:
        """The pair's motion; ``initial`` (B, 3, 3), if given, replaces the homography stage.

        ``features`` (ref 1/8, ref 1/16, target 1/8, target 1/16) from ``features()`` skip the
        backbone: a frozen backbone's features are computed once per training pair.
        """
        cfg = self.config
        if features is None:
            features = (*self.features(reference, reference_valid), *self.features(target, target_valid))
        ref8, ref16, tgt8, tgt16 = features
        tgt_valid16 = _pooled(target_valid, tgt16)
        if initial is None:
            coarse = contextual_correlation(
                tgt16, ref16, _pooled(reference_valid, ref16), tgt_valid16, cfg.temperature
            )
            homography, support = self._homography(coarse)
        else:
            homography = initial
            support = tgt_valid16.flatten(1).sum(1)
        residual, fine_confidence = self._residual(homography, ref8, tgt8, reference_valid, target_valid)
        score = (fine_confidence * _pooled(target_valid, tgt8)).flatten(1).mean(1)
        return Motion(homography, residual, score, support)

    def _homography(self, coarse: Correlation) -> tuple[torch.Tensor, torch.Tensor]:
        """Robust similarity fit to the mutual 1/16 matches, then the head's corner corrections (DLT);
        and the support: how many distinct matches agree with the fit."""
        cfg = self.config
        flow, confidence = coarse.flow, coarse.confidence
        batch, _, height, width = flow.shape
        stride = cfg.width / width
        cells = cell_coordinates(height, width, flow.device)[None].expand(batch, -1, -1)
        source = (cells + 0.5) * stride - 0.5
        matched = (coarse.matched + 0.5) * stride - 0.5
        distinct = coarse.mutual & (coarse.similarity > 0.5) & (coarse.margin > DISTINCT_MARGIN)
        weight = coarse.mutual.float() * coarse.similarity.clamp(min=0)
        # A similarity (shift, rotation, one scale) is what neighbouring cylinder images differ by,
        # and unlike an affine or a homography it cannot collapse when the matches fill one thin strip.
        fitted = _robust_fit(source, matched, weight, stride, _similarity_fit)
        corners = _corners(cfg.height, cfg.width, flow.device).expand(batch, -1, -1)
        offsets = self.corners(self.homography_fc(self.homography_convs(torch.cat([flow, confidence], 1))))
        scale = flow.new_tensor([cfg.width, cfg.height]) * cfg.corner_scale
        moved = transform_points(fitted, corners) + torch.tanh(offsets.view(batch, 4, 2)) * scale
        # Support: distinct matches that agree with the fitted motion (chance matches do not).
        agree = (transform_points(fitted, source) - matched).norm(dim=-1) < stride
        return get_perspective_transform(corners, moved), (distinct & agree).float().sum(1)

    def _fine(self, homography, ref8, tgt8, reference_valid, target_valid, image_width: int) -> Correlation:
        """Local 1/8 correlation of the target with the reference seen through H (ref8 at H(q))."""
        batch, _, height, width = tgt8.shape
        stride = image_width / width
        cells = cell_coordinates(height, width, tgt8.device)[None].expand(batch, -1, -1)
        centres = (cells + 0.5) * stride - 0.5
        in_reference = (transform_points(homography, centres) + 0.5) / stride - 0.5
        at = in_reference.view(batch, height, width, 2)
        warped_ref = sample_at(ref8, at)
        warped_valid = sample_at(_pooled(reference_valid, ref8), at)
        return local_correlation(
            tgt8,
            warped_ref,
            warped_valid,
            _pooled(target_valid, tgt8),
            self.config.temperature,
            self.config.refine_radius,
        )

    def _residual(
        self, homography, ref8, tgt8, reference_valid, target_valid
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Control-point residual (B, U+1, V+1, 2) in target pixels, from the local 1/8 correlation."""
        cfg = self.config
        stride = cfg.width / tgt8.shape[-1]
        fine = self._fine(homography, ref8, tgt8, reference_valid, target_valid, cfg.width)
        flow, confidence = fine.flow, fine.confidence
        weight = confidence * _pooled(target_valid, tgt8)
        # Bounded to the search radius: the correction refines the local match, it cannot replace it.
        correction = (
            torch.tanh(self.mesh_out(self.mesh_convs(torch.cat([flow, weight], 1)))) * cfg.refine_radius
        )
        size = (cfg.grid + 1, cfg.grid + 1)
        # Confidence-weighted pooling of the flow onto the control points; a prior pulls empty cells to 0.
        pooled = F.adaptive_avg_pool2d(flow * weight, size) / (F.adaptive_avg_pool2d(weight, size) + 0.05)
        residual = (
            pooled + F.interpolate(correction, size=size, mode="bilinear", align_corners=True)
        ) * stride
        return residual.permute(0, 2, 3, 1), confidence

    def refine(
        self,
        reference: torch.Tensor,
        target: torch.Tensor,
        reference_valid: torch.Tensor,
        target_valid: torch.Tensor,
        homography: torch.Tensor,
        rounds: int = 2,
        features: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """H (B, 3, 3) in these images' pixels (any size, multiples of 16), corrected by affine fits
        to the local 1/8 mutual matches: at a larger size than the network's, a finer motion.

        ``features`` (ref 1/8, target 1/8) from ``features()`` skip the backbone."""
        if features is None:
            features = self.features(reference, reference_valid)[0], self.features(target, target_valid)[0]
        ref8, tgt8 = features
        batch, _, height, width = tgt8.shape
        stride = target.shape[-1] / width
        cells = cell_coordinates(height, width, tgt8.device)[None].expand(batch, -1, -1)
        source = (cells + 0.5) * stride - 0.5
        for _ in range(rounds):
            fine = self._fine(homography, ref8, tgt8, reference_valid, target_valid, target.shape[-1])
            # The soft match: within the small search radius it is sub-cell and hardly biased.
            matched = (cells + fine.flow.flatten(2).transpose(1, 2) + 0.5) * stride - 0.5
            weight = fine.mutual.float() * fine.similarity.clamp(min=0)
            # Target cell q matches the warped reference at A q, which is the reference's H(A q).
            homography = homography @ _robust_fit(source, matched, weight, stride, _affine_fit)
        return homography


def _robust_fit(source, matched, weight, scale: float, fit, rounds: int = 4) -> torch.Tensor:
    """(B, 3, 3) ``fit`` to (B, N, 2) matches, re-weighted (Cauchy, ``scale`` pixels) against outliers."""
    with torch.no_grad():
        fitted = fit(source, matched, weight)
        for _ in range(rounds):
            error = (transform_points(fitted, source) - matched).norm(dim=-1)
            fitted = fit(source, matched, weight / (1 + (error / scale) ** 2))
    return fitted


def _affine_fit(source: torch.Tensor, matched: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted least-squares affine, ridged towards the identity (a correction that the data must earn)."""
    design = torch.cat([source, torch.ones_like(source[..., :1])], dim=-1)  # (B, N, 3)
    w = weight[..., None]
    normal = design.transpose(1, 2) @ (design * w)
    extent = (source[..., 0].amax(1) - source[..., 0].amin(1)).clamp(min=1.0)[:, None, None]
    ridge = 4.0 * extent**2 * torch.diag(source.new_tensor([1.0, 1.0, 0.0]))
    identity = torch.cat([torch.eye(2, device=source.device), torch.zeros(1, 2, device=source.device)])[None]
    rhs = design.transpose(1, 2) @ (matched * w) + ridge @ identity
    solution = torch.linalg.solve(
        normal + ridge + 1e-6 * torch.eye(3, device=source.device), rhs
    )  # (B, 3, 2)
    fitted = torch.zeros(source.shape[0], 3, 3, device=source.device, dtype=source.dtype)
    fitted[:, :2] = solution.transpose(1, 2)
    fitted[:, 2, 2] = 1.0
    return fitted


def _similarity_fit(source: torch.Tensor, matched: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted least squares of x' = a x - b y + tx, y' = b x + a y + ty, ridged towards a shift."""
    x, y = source[..., 0], source[..., 1]
    one, zero = torch.ones_like(x), torch.zeros_like(x)
    rows_x = torch.stack([x, -y, one, zero], dim=-1)  # (B, N, 4)
    rows_y = torch.stack([y, x, zero, one], dim=-1)
    design = torch.cat([rows_x, rows_y], dim=1)
    target = torch.cat([matched[..., 0], matched[..., 1]], dim=1)[..., None]
    w = torch.cat([weight, weight], dim=1)[..., None]
    normal = design.transpose(1, 2) @ (design * w)
    extent = (x.amax(1) - x.amin(1)).clamp(min=1.0)[:, None, None]
    # The ridge is worth a few matches spread over the image: it only decides when the data cannot.
    ridge = 4.0 * extent**2 * torch.diag(source.new_tensor([1.0, 1.0, 0.0, 0.0]))
    prior = source.new_tensor([1.0, 0.0, 0.0, 0.0])[None, :, None]
    rhs = design.transpose(1, 2) @ (target * w) + ridge @ prior
    a, b, tx, ty = torch.linalg.solve(normal + ridge + 1e-6 * torch.eye(4, device=source.device), rhs)[
        ..., 0
    ].unbind(-1)
    fitted = torch.zeros(source.shape[0], 3, 3, device=source.device, dtype=source.dtype)
    fitted[:, 0, 0], fitted[:, 0, 1], fitted[:, 0, 2] = a, -b, tx
    fitted[:, 1, 0], fitted[:, 1, 1], fitted[:, 1, 2] = b, a, ty
    fitted[:, 2, 2] = 1.0
    return fitted


def _pooled(valid: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """A (B, 1, H, W) mask at a feature map's resolution: 1 only where the whole cell is valid."""
    return (F.adaptive_avg_pool2d(valid, like.shape[-2:]) > 0.99).to(like.dtype)


def _corners(height: int, width: int, device) -> torch.Tensor:
    return torch.tensor(
        [[[0.0, 0.0], [width - 1.0, 0.0], [width - 1.0, height - 1.0], [0.0, height - 1.0]]], device=device
    )

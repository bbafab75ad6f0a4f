"""Test-time mesh adaptation: a residual control-point mesh per camera, fitted to its neighbours.

The initial motion comes from a baseline (the calibrated cylinder when the rig has cam2ego,
features + RANSAC otherwise). Each camera then gets a (U+1) x (V+1) mesh of displacements on the
panorama, found by a few Adam steps of an unsupervised loss on the input set itself: overlap
alignment with the cameras already placed (after matching each overlap's mean brightness, since
real cameras expose differently), plus smoothness and the paper's rectangular
constraints (shape, size, fold) so the warp stays close to a rectangle. The centre camera is the
anchor; cameras are adapted outwards from it, so each residual sits on top of its neighbour's
(the paper's propagation: residuals add along the chain); on a closed ring the last camera meets
both of its placed neighbours, which closes the loop.

The optimisation runs on a canvas of at most ``working_width`` pixels; the fitted displacement is
then applied to the full-resolution maps (``new_map(x) = map(x + d(x))``), so any resolution costs
the same to estimate and the image is still sampled once.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from chatstitch.stitching.canvas import true_runs
from chatstitch.stitching.mesh_losses import rectangular_loss, regular_mesh, smoothness_loss
from chatstitch.stitching.svudis.warping import grid_coordinates, sample_grid

Maps = list[tuple[np.ndarray, np.ndarray]]
Window = tuple[slice, slice]


@dataclass(frozen=True)
class AdaptConfig:
    grid: int = 20  # U = V cells over each camera's footprint (12, the network's, aligns less: ablation)
    working_width: int = 1024  # pixels of the optimisation canvas
    steps: int = 100  # Adam steps per camera and pyramid level, at most (150: +0.2 dB on rings, ~30 % slower)
    blur_px: tuple[float, ...] = (2.0, 0.8)  # coarse-to-fine smoothing of the images, working pixels
    lr: float = 0.3  # working pixels per step: larger steps overshoot the photometric basin
    smoothness: float = 0.01
    gamma: float = 0.005  # weight of the rectangular constraints ...
    shape: float = 1.0  # ... and of their three parts (paper: g1, g2, g3)
    size: float = 1.0
    fold: float = 10.0
    keep_overlap: float = 0.5  # weight of the overlap a camera loses against where it started
    match_exposure: bool = True  # compare overlaps after matching their mean brightness
    patience: int = 40  # steps without improvement before stopping a level early
    tolerance: float = 1e-4
    seed: int = 0


@dataclass
class AdaptReport:
    seconds: float = 0.0
    steps: int = 0
    loss_before: list[float] | None = None
    loss_after: list[float] | None = None

    def as_dict(self) -> dict:
        return {
            "seconds": round(self.seconds, 3),
            "steps": self.steps,
            "alignment_before": self.loss_before,
            "alignment_after": self.loss_after,
        }


def _sample_full(array: np.ndarray, scale: float, height: int, width: int) -> np.ndarray:
    """A full-canvas (H, W) array sampled at the pixel centres of a (height, width) working canvas."""
    xs = (np.arange(width, dtype=np.float32) + 0.5) / scale - 0.5
    ys = (np.arange(height, dtype=np.float32) + 0.5) / scale - 0.5
    grid_x, grid_y = np.meshgrid(xs, ys)
    return cv2.remap(
        array, grid_x, grid_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan
    )


def _gray(image: np.ndarray, blur: float) -> torch.Tensor:
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32) / 255.0
    if blur > 0:
        gray = cv2.GaussianBlur(gray, (0, 0), blur)
    return torch.from_numpy(gray)[None, None]


class _Camera:
    """One camera on the working canvas (rolled so that its footprint does not cross the wrap).

    map_x, map_y: the camera's (H, W) working-canvas maps into its image, NaN where it has no
    sample; shift: the roll; image_size: (rows, cols) of the image the maps point into.
    """

    def __init__(self, map_x: np.ndarray, map_y: np.ndarray, shift: int, image_size: tuple[int, int]):
        self.shift = shift
        mx, my = np.roll(map_x, shift, axis=1), np.roll(map_y, shift, axis=1)
        valid = np.isfinite(mx) & np.isfinite(my)
        rows, cols = np.nonzero(valid)
        self.r0, self.r1 = int(rows.min()), int(rows.max()) + 1
        self.c0, self.c1 = int(cols.min()), int(cols.max()) + 1
        block = (slice(self.r0, self.r1), slice(self.c0, self.c1))
        # The camera's image coordinates, already as grid_sample reads them: one normalisation less per step.
        image_xy = np.stack([np.nan_to_num(mx[block], nan=-1e4), np.nan_to_num(my[block], nan=-1e4)], axis=-1)
        self.map = grid_coordinates(torch.from_numpy(image_xy), *image_size).permute(2, 0, 1)[None]
        self.valid = torch.from_numpy(valid[block].astype(np.float32))[None, None]
        ys, xs = torch.meshgrid(
            torch.arange(self.r1 - self.r0, dtype=torch.float32),
            torch.arange(self.c1 - self.c0, dtype=torch.float32),
            indexing="ij",
        )
        self.base = torch.stack([xs, ys], dim=-1)[None]  # (1, h, w, 2) block pixel coordinates

    @property
    def size(self) -> tuple[int, int]:
        return self.r1 - self.r0, self.c1 - self.c0

    def warp(
        self, source: torch.Tensor, displacement: torch.Tensor, window: Window | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Warped source, hard validity and soft coverage, each (1, 1, h, w), for a (1, h, w, 2) displacement
        (of the block, or of ``window`` when one is given).

        The soft coverage is differentiable in the displacement: it lets the loss see a camera
        pulling away from its neighbour (which would shrink the overlap instead of aligning it).
        ``window`` (rows, cols of the block) limits the work to where the loss can look.
        """
        base = self.base if window is None else self.base[:, window[0], window[1]]
        at = grid_coordinates(base + displacement, *self.size)
        coords = sample_grid(self.map, at).permute(0, 2, 3, 1)
        coverage = sample_grid(self.valid, at)
        return sample_grid(source, coords), (coverage > 0.999).float(), coverage

    def place(self, block: torch.Tensor, width: int, height: int, fill: float = 0.0) -> torch.Tensor:
        """A (1, C, h, w) block put back on the (rolled) working canvas -> (1, C, height, width)."""
        out = torch.full((1, block.shape[1], height, width), fill)
        out[..., self.r0 : self.r1, self.c0 : self.c1] = block
        return out


def _displacement(grid: torch.Tensor, size: tuple[int, int], window: Window | None = None) -> torch.Tensor:
    """(1, 2, U+1, V+1) control displacements -> (1, h, w, 2) dense over a (h, w) block, bilinear
    between controls (the corners of the block are the corner controls); or only over ``window``.

    Separable: two small interpolation matrices, so a window costs its own size, forward and
    backward (upsampling the whole block and cutting the window out was a fifth of a step).
    """
    rows = _interpolation(size[0], grid.shape[-2])
    cols = _interpolation(size[1], grid.shape[-1])
    if window is not None:
        rows, cols = rows[window[0]], cols[window[1]]
    return torch.einsum("yi,bcij,xj->byxc", rows, grid, cols)


@functools.cache
def _interpolation(pixels: int, controls: int) -> torch.Tensor:
    """(pixels, controls) weights of linear interpolation, the end pixels on the end controls (>= 2)."""
    at = torch.linspace(0.0, controls - 1.0, pixels)
    left = at.floor().clamp(max=controls - 2).long()
    weights = torch.zeros(pixels, controls)
    index = torch.arange(pixels)
    weights[index, left] = 1.0 - (at - left)
    weights[index, left + 1] = at - left
    return weights


def _roll_for(valid_columns: np.ndarray, width: int, wraps: bool) -> int:
    """Roll that brings a camera's footprint to the middle of a wrapping canvas (0 otherwise)."""
    if not wraps:
        return 0
    angles = valid_columns / width * 2 * np.pi
    centre = np.angle(np.exp(1j * angles).mean()) / (2 * np.pi) * width
    return int(round(width / 2 - centre)) % width


def adapt_maps(
    maps: Maps, images: list[np.ndarray], closed: bool, wraps: bool, config: AdaptConfig = AdaptConfig()
) -> tuple[Maps, AdaptReport]:
    """Fit a residual mesh per camera and return the adapted full-resolution maps.

    maps: per camera (H, W) float32 map_x, map_y with NaN holes, updated in place (they are the
    size of the panorama); images: (h, w, 3) uint8 BGR.
    """
    start = time.perf_counter()
    torch.manual_seed(config.seed)
    height, width = maps[0][0].shape
    scale = min(1.0, config.working_width / width)
    work_h, work_w = max(8, round(height * scale)), max(8, round(width * scale))
    low = [
        (_sample_full(mx, scale, work_h, work_w), _sample_full(my, scale, work_h, work_w)) for mx, my in maps
    ]
    count = len(maps)
    centre = count // 2
    order = list(range(centre + 1, count)) + list(range(centre - 1, -1, -1))
    neighbours = {j: [k for k in (j - 1, j + 1) if 0 <= k < count] for j in range(count)}
    if closed and count > 2:
        neighbours[0].append(count - 1)
        neighbours[count - 1].append(0)
    report = AdaptReport(loss_before=[0.0] * count, loss_after=[0.0] * count)
    grids: dict[int, torch.Tensor] = {}
    cameras: dict[int, _Camera] = {}
    for j in range(count):
        columns = np.nonzero(np.isfinite(low[j][0]).any(axis=0))[0]
        cameras[j] = _Camera(*low[j], _roll_for(columns, work_w, wraps), images[j].shape[:2])
    sources = {blur: [_gray(im, blur / scale) for im in images] for blur in config.blur_px}

    def placed_warp(k: int, blur: float, shift: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Camera k's current warped image and validity on the canvas rolled by ``shift``."""
        cam = cameras[k]
        grid = grids.get(k, torch.zeros(1, 2, config.grid + 1, config.grid + 1))
        with torch.no_grad():
            warped, valid, _ = cam.warp(sources[blur][k], _displacement(grid, cam.size))
        image = torch.roll(cam.place(warped, work_w, work_h), shift - cam.shift, dims=-1)
        mask = torch.roll(cam.place(valid, work_w, work_h), shift - cam.shift, dims=-1)
        return image, mask

    grids[centre] = torch.zeros(1, 2, config.grid + 1, config.grid + 1)
    placed = {centre}
    finest = config.blur_px[-1]
    for j in order:
        cam = cameras[j]
        refs = [k for k in neighbours[j] if k in placed]
        grid = torch.zeros(1, 2, config.grid + 1, config.grid + 1, requires_grad=True)
        references = {
            blur: [_block(placed_warp(k, blur, cam.shift), cam) for k in refs] for blur in config.blur_px
        }
        report.loss_before[j] = _alignment(cam, sources[finest][j], grid, references[finest], config)
        for blur in config.blur_px:
            report.steps += _fit_level(cam, sources[blur][j], grid, references[blur], config)
        grids[j] = grid.detach()
        report.loss_after[j] = _alignment(cam, sources[finest][j], grids[j], references[finest], config)
        placed.add(j)
    adapted = [_apply(maps[j], cameras[j], grids.get(j), scale, (work_h, work_w)) for j in range(count)]
    report.seconds = time.perf_counter() - start
    return adapted, report


Reference = tuple[torch.Tensor, torch.Tensor]


def _cut(references: list[Reference], window: Window) -> list[Reference]:
    return [(image[..., window[0], window[1]], mask[..., window[0], window[1]]) for image, mask in references]


def _loss_window(references: list[Reference], margin: int) -> Window:
    """Rows and columns of the block that hold every reference's mask, plus a margin.

    The alignment and overlap terms are zero wherever no neighbour is placed, so the warp is only
    evaluated there (a camera's overlaps are narrow strips of its block).
    """
    union = sum(mask for _, mask in references)[0, 0] > 0
    rows = torch.nonzero(union.any(dim=1))
    cols = torch.nonzero(union.any(dim=0))
    if rows.numel() == 0:
        return slice(0, 0), slice(0, 0)
    height, width = union.shape
    return (
        slice(max(0, int(rows.min()) - margin), min(height, int(rows.max()) + 1 + margin)),
        slice(max(0, int(cols.min()) - margin), min(width, int(cols.max()) + 1 + margin)),
    )


def _block(placed: tuple[torch.Tensor, torch.Tensor], cam: _Camera) -> Reference:
    """A neighbour's placed image and mask cut to this camera's block."""
    image, mask = placed
    return image[..., cam.r0 : cam.r1, cam.c0 : cam.c1], mask[..., cam.r0 : cam.r1, cam.c0 : cam.c1]


def _difference(
    warped: torch.Tensor, image: torch.Tensor, overlap: torch.Tensor, match_exposure: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """(sum of absolute differences, area) of a warped camera against a neighbour over their overlap.

    With ``match_exposure`` the warped camera is first scaled by the gain that matches the two
    overlaps' mean brightness (held constant in the gradient): real cameras expose differently,
    and an offset of 0.1 in intensity would otherwise swamp the misalignment the mesh can fix.
    """
    area = overlap.sum()
    if match_exposure:
        with torch.no_grad():
            gain = (image * overlap).sum() / (warped * overlap).sum().clamp(min=1e-6)
        warped = warped * gain
    return ((warped - image).abs() * overlap).sum(), area


def _alignment(
    cam: _Camera, source: torch.Tensor, grid: torch.Tensor, references: list[Reference], config: AdaptConfig
) -> float:
    """Mean absolute difference over the overlaps with the placed neighbours (0..1 intensity)."""
    window = _loss_window(references, margin=2)
    with torch.no_grad():
        warped, valid, _ = cam.warp(source, _displacement(grid, cam.size, window), window)
        total, area = 0.0, 0.0
        for image, mask in _cut(references, window):
            difference, overlap_area = _difference(warped, image, valid * mask, config.match_exposure)
            total += float(difference)
            area += float(overlap_area)
    return total / max(area, 1.0)


class GridAdam:
    """Adam on one tensor, with ``torch.optim.Adam``'s defaults and arithmetic (the same steps).

    ``torch.optim.Adam`` imports ``torch._dynamo`` when the first one is made: 1.1 s in a fresh
    process on these cores, more than the whole adaptation of a small rig.
    """

    def __init__(self, param: torch.Tensor, lr: float, betas: tuple[float, float] = (0.9, 0.999)):
        self.param, self.lr, self.betas, self.eps = param, lr, betas, 1e-8
        self.mean = torch.zeros_like(param)
        self.square = torch.zeros_like(param)
        self.count = 0

    def step(self) -> None:
        """One update from ``param.grad``, which is then cleared (no gradient: no step)."""
        grad = self.param.grad
        if grad is None:
            return
        beta1, beta2 = self.betas
        self.count += 1
        with torch.no_grad():
            self.mean.lerp_(grad, 1 - beta1)
            self.square.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            denom = (self.square.sqrt() / math.sqrt(1 - beta2**self.count)).add_(self.eps)
            self.param.addcdiv_(self.mean, denom, value=-self.lr / (1 - beta1**self.count))
        self.param.grad = None


def _fit_level(
    cam: _Camera, source: torch.Tensor, grid: torch.Tensor, references: list[Reference], config: AdaptConfig
) -> int:
    """Adam steps on one pyramid level; keeps the best grid seen. Returns the steps taken."""
    optimizer = GridAdam(grid, lr=config.lr)
    block_h, block_w = cam.size
    base_mesh = regular_mesh(config.grid, config.grid, block_w - 1, block_h - 1)
    with torch.no_grad():
        _, _, coverage = cam.warp(source, _displacement(grid, cam.size))
        start_overlap = [float((coverage * mask).sum()) for _, mask in references]
    best, best_grid, since_best, steps = float("inf"), grid.detach().clone(), 0, 0
    window = _loss_window(references, margin=2)
    cut = _cut(references, window)
    for _ in range(config.steps):
        warped, valid, coverage = cam.warp(source, _displacement(grid, cam.size, window), window)
        alignment = torch.zeros(())
        kept = torch.zeros(())
        for (image, mask), area in zip(cut, start_overlap):
            difference, overlap_area = _difference(warped, image, valid * mask, config.match_exposure)
            alignment = alignment + difference / overlap_area.clamp(min=1.0)
            kept = kept + torch.relu(area - (coverage * mask).sum()) / max(area, 1.0)
        mesh = base_mesh - grid.permute(0, 2, 3, 1)
        rectangular = rectangular_loss(mesh, block_w, block_h, config.shape, config.size, config.fold)
        loss = (
            alignment
            + config.keep_overlap * kept
            + config.smoothness * smoothness_loss(grid.permute(0, 2, 3, 1))
            + config.gamma * rectangular
        )
        value = loss.item()
        if value < best - config.tolerance:
            best, best_grid, since_best = value, grid.detach().clone(), 0
        else:
            since_best += 1
            if since_best >= config.patience:
                break
        loss.backward()
        optimizer.step()
        steps += 1
    with torch.no_grad():
        grid.copy_(best_grid)
    return steps


def _apply(
    full: tuple[np.ndarray, np.ndarray],
    cam: _Camera,
    grid: torch.Tensor | None,
    scale: float,
    work_size: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray]:
    """new_map(x) = map(x + d(x)) at full resolution, d upsampled from the working canvas.

    The maps are updated in place (they are large, and the caller's to give). Only the
    full-resolution rows and columns that see the camera's block (grown by a working pixel, the
    reach of the bilinear upsampling) are resampled: d is zero everywhere else. d is sampled where
    ``cv2.resize`` would sample it, on the rolled canvas, so a footprint across a panorama's wrap
    is two column runs of one field.
    """
    map_x, map_y = full
    if grid is None or not torch.any(grid != 0):
        return map_x, map_y
    height, width = map_x.shape
    work_h, work_w = work_size  # the working canvas, (rows, cols)
    field = np.zeros((work_h, work_w, 2), np.float32)  # on the camera's rolled working canvas
    field[cam.r0 : cam.r1, cam.c0 : cam.c1] = _displacement(grid, cam.size)[0].numpy() / scale
    step_y, step_x = work_h / height, work_w / width  # working pixels per full pixel
    at_row = (np.arange(height) + 0.5) * step_y - 0.5
    at_col = np.mod((np.arange(width) + 0.5) * step_x - 0.5 + cam.shift, work_w)
    rows = np.flatnonzero((at_row > cam.r0 - 1) & (at_row < cam.r1))
    top, bottom = int(rows[0]), int(rows[-1]) + 1
    parts = []
    for start, stop in true_runs((at_col > cam.c0 - 1) & (at_col < cam.c1)):
        # the field at those pixels: an axis-aligned resampling of the working canvas
        to_working = np.array([[step_x, 0, at_col[start]], [0, step_y, at_row[top]]])
        shift = cv2.warpAffine(
            field,
            to_working,
            (stop - start, bottom - top),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )
        at_x = shift[..., 0] + np.arange(start, stop, dtype=np.float32)
        at_y = shift[..., 1] + np.arange(top, bottom, dtype=np.float32)[:, None]
        if cam.shift:
            at_x = np.mod(at_x, width)
        part_x, part_y = (
            cv2.remap(m, at_x, at_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
            for m in (map_x, map_y)
        )
        invalid = ~(np.isfinite(part_x) & np.isfinite(part_y))
        part_x[invalid] = np.nan
        part_y[invalid] = np.nan
        parts.append(((slice(top, bottom), slice(start, stop)), part_x, part_y))
    for region, part_x, part_y in parts:  # written after all are sampled: d may reach across the wrap
        map_x[region], map_y[region] = part_x, part_y
    return map_x, map_y

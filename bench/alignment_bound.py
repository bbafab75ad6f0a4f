"""How much of a set's seam error any warp could remove: each seam re-aligned by a dense flow.

For each real set and method, every seam is scored as the benchmark scores it (``seam_score``: PSNR,
gain-normalised PSNR and SSIM over the overlap of the two warped images), and again after the
second image of the pair is moved onto the first by a dense optical flow inside their overlap
(OpenCV's Farneback, estimated on grey images after matching their mean brightness): a per-pixel
warp, far freer than any mesh. Where even that gains little, what is left of the seam error is
photometric (exposure, vignetting, moving water), not alignment. The flow is an estimate, not a
strict bound: where it mis-tracks (moving water, flat regions) it can lower the score, so the
table shows both and the better of the two. Peer in the same run: the homography chain.
``--synthetic-per-n K`` adds the benchmark's synthetic rings (K per N = 2..6; 8 gives the sets of
``./bench/svudis.sh``), those on which every method stitches, as one row of means per method.

    .venv/bin/python bench/alignment_bound.py [--sets weir,exposure_error,udisd_000001]
        [--methods homography,svudis] [--synthetic-per-n 8] [--window 21] [--out FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
from timing import publish

from chatstitch.errors import StitchingError
from chatstitch.stitching import load_images, stitch
from chatstitch.stitching.benchmark import BenchConfig, real_sets, synthetic_sets
from chatstitch.stitching.canvas import mask_box
from chatstitch.stitching.metrics import SeamScore, adjacent_pairs, seam_score
from chatstitch.stitching.panorama import remap
from chatstitch.stitching.rig import Rig

# Farneback: a 5-level pyramid follows motions of a few pixels on these images; the window is
# --window (smaller: a freer flow).
WINDOW_PX = 21
FLOW_PARAMS = {
    "pyr_scale": 0.5,
    "levels": 5,
    "iterations": 5,
    "poly_n": 7,
    "poly_sigma": 1.5,
    "flags": 0,
}


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32)


def flow_aligned(
    a: np.ndarray, mask_a: np.ndarray, b: np.ndarray, mask_b: np.ndarray, window: int = WINDOW_PX
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """b and its mask moved onto a by a dense flow over their overlap's box, the median flow (px)
    and the ratio of a's mean brightness to b's over the overlap.

    Inputs are the two warped images (H, W, 3) uint8 and their (H, W) bool masks in panorama
    coordinates; outside the overlap's box b is returned unchanged.
    """
    overlap = mask_a & mask_b
    rows, cols = mask_box(overlap)
    grey_a, grey_b = _grey(a[rows, cols]), _grey(b[rows, cols])
    inside = overlap[rows, cols]
    gain = grey_a[inside].mean() / max(grey_b[inside].mean(), 1e-6)
    flow = cv2.calcOpticalFlowFarneback(
        np.clip(grey_a, 0, 255).astype(np.uint8),
        np.clip(grey_b * gain, 0, 255).astype(np.uint8),
        None,
        winsize=window,
        **FLOW_PARAMS,
    )
    height, width = inside.shape
    at_x = np.arange(width, dtype=np.float32)[None, :] + flow[..., 0]
    at_y = np.arange(height, dtype=np.float32)[:, None] + flow[..., 1]
    moved, moved_mask = b.copy(), mask_b.copy()
    moved[rows, cols] = cv2.remap(
        b[rows, cols], at_x, at_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    landed = cv2.remap(
        mask_b[rows, cols].astype(np.uint8), at_x, at_y, cv2.INTER_NEAREST, borderValue=0
    ).astype(bool)
    moved_mask[rows, cols] = landed & mask_b[rows, cols]  # never more overlap than the warp had
    return moved, moved_mask, float(np.median(np.linalg.norm(flow, axis=-1)[inside])), float(gain)


class Row(NamedTuple):
    """One seam of one set under one method, before and after the flow."""

    set_name: str
    method: str
    seam: tuple[int, int]
    before: SeamScore
    after: SeamScore
    flow_px: float  # the median flow over the overlap
    brightness: float  # the first image's mean brightness over the second's, over the overlap


def set_rows(name: str, rig: Rig, method: str, window: int) -> list[Row]:
    images, _ = load_images(rig)
    panorama = stitch(rig, images, method)
    warped = [remap(image, mx, my) for image, (mx, my) in zip(images, panorama.maps)]
    masks = [np.isfinite(mx) for mx, _ in panorama.maps]
    rows = []
    for i, j in adjacent_pairs(len(images), rig.closed):
        before = seam_score(warped[i], masks[i], warped[j], masks[j], (i, j))
        moved, moved_mask = warped[j], masks[j]
        median_flow = brightness = float("nan")
        if before.psnr is not None:
            moved, moved_mask, median_flow, brightness = flow_aligned(
                warped[i], masks[i], warped[j], masks[j], window
            )
        after = seam_score(warped[i], masks[i], moved, moved_mask, (i, j))
        rows.append(Row(name, method, (i, j), before, after, median_flow, brightness))
    return rows


def _num(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _synthetic(row: Row) -> bool:
    return row.set_name.startswith("synth_")


def _set_means(rows: list[Row]) -> np.ndarray:
    """(2, 3): PSNR and gain-normalised PSNR, each before, after and the better of the two per seam,
    averaged over a set's scored seams (NaN where none is scored)."""
    scored = [r for r in rows if r.before.psnr is not None]
    if not scored:
        return np.full((2, 3), np.nan)
    out = []
    for before, after in (
        ([r.before.psnr for r in scored], [r.after.psnr for r in scored]),
        ([r.before.gpsnr for r in scored], [r.after.gpsnr for r in scored]),
    ):
        out.append([np.mean(before), np.mean(after), np.mean(np.maximum(before, after))])
    return np.array(out)


def _mean_cells(means: np.ndarray) -> str:
    if np.isnan(means).all():
        return "failed | - | - | -"
    return " | ".join(f"{before:.2f} | {after:.2f} ({better:.2f})" for before, after, better in means)


def table(rows: list[Row]) -> list[str]:
    lines = [
        "| set | method | seam | PSNR | after flow | gain-norm. PSNR | after flow | SSIM | after flow "
        "| median flow px | brightness ratio |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    real = [r for r in rows if not _synthetic(r)]
    for r in real:
        before, after = r.before, r.after
        lines.append(
            f"| {r.set_name} | {r.method} | {r.seam[0]}-{r.seam[1]} | {_num(before.psnr)} | "
            f"{_num(after.psnr)} | {_num(before.gpsnr)} | {_num(after.gpsnr)} | {_num(before.ssim, 3)} | "
            f"{_num(after.ssim, 3)} | {r.flow_px:.2f} | {r.brightness:.2f} |"
        )
    lines += ["", "Set means (the better of before and after flow, per seam, in brackets):", ""]
    lines += ["| set | method | PSNR | after flow (better) | gain-norm. PSNR | after flow (better) |"]
    lines += ["|---|---|---:|---:|---:|---:|"]
    for name, method in dict.fromkeys((r.set_name, r.method) for r in real):
        mine = [r for r in real if (r.set_name, r.method) == (name, method)]
        lines.append(f"| {name} | {method} | {_mean_cells(_set_means(mine))} |")
    rings = sorted({r.set_name for r in rows if _synthetic(r)})
    for method in dict.fromkeys(r.method for r in rows if _synthetic(r)):
        per_ring = [
            _set_means([r for r in rows if (r.set_name, r.method) == (ring, method)]) for ring in rings
        ]
        lines.append(
            f"| synthetic rings ({len(rings)} where every method stitches) | {method} | "
            f"{_mean_cells(np.mean(per_ring, axis=0))} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sets", default="weir,exposure_error,udisd_000001", help="real sets, comma-separated"
    )
    parser.add_argument("--methods", default="homography,svudis", help="stitch methods, comma-separated")
    parser.add_argument("--synthetic-per-n", type=int, default=0, help="synthetic rings per N (0: none)")
    parser.add_argument(
        "--window", type=int, default=WINDOW_PX, help="Farneback window, pixels (smaller: freer flow)"
    )
    parser.add_argument("--out", type=Path, default=Path("bench/results/alignment_bound.md"))
    args = parser.parse_args()
    wanted = args.sets.split(",")
    known = {s.name: s for s in real_sets(BenchConfig())}
    unknown = [name for name in wanted if name not in known]
    if unknown:
        raise SystemExit(f"unknown real sets {unknown}; choose from {', '.join(known)}")
    methods = args.methods.split(",")
    rows = []
    for name in wanted:
        for method in methods:
            print(f"{name}: {method} ...", flush=True)
            rows += set_rows(name, known[name].rig, method, args.window)
    if args.synthetic_per_n > 0:
        for ring in synthetic_sets(BenchConfig(synthetic_per_n=args.synthetic_per_n), progress=True):
            try:
                ring_rows = [
                    row for method in methods for row in set_rows(ring.name, ring.rig, method, args.window)
                ]
            except StitchingError as error:  # a method fails this ring: it is left out for all
                print(f"{ring.name}: left out ({error})", flush=True)
                continue
            rows += ring_rows
    lines = [
        "Each seam as the benchmark scores it, and after a dense Farneback flow "
        f"({args.window}-pixel window) moved the second image onto the first inside their overlap "
        "(`bench/alignment_bound.py`)",
        "",
        *table(rows),
    ]
    publish(lines, args.out)


if __name__ == "__main__":
    main()

"""Geometry accuracy benchmark: partner marks and boxes against the renderer's ground truth.

For synthetic rigs of N = 2..6 cameras (several seeds each) and every stitch method, each car the
renderer shows (at least MIN_SILHOUETTE_PX pixels in the panorama, its centre's ray not blocked):
- readback error: the chosen camera's map, read at the projected pixel, against the car centre's
  true source pixel (K and cam2ego of the renderer), in source pixels; and the distance on the
  panorama between the projected pixel and where that true source pixel is shown, as a percentage
  of the panorama's width;
- hit: the partner's mark (``project_box(...).mark_pixel``: the projected centre, moved to the
  nearest pixel its camera shows when parallax hides the centre in a seam) lands on that car's
  pixels in the panorama (3x3 window); the largest such move is reported;
- box IoU: the projected 2D box against the bounding box of the car's panorama silhouette, and
  coverage: the fraction of the silhouette inside the projected box.
Writes bench/results/geometry.md and prints it.
Usage: .venv/bin/python bench/geometry.py [--sets-per-n 4] [--out bench/results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from chatstitch.errors import StitchingError
from chatstitch.rendering.synthetic_world import SynthConfig, generate
from chatstitch.stitching import load_images, load_rig, stitch
from chatstitch.stitching.ego_projection import camera_pixels
from chatstitch.tools.perspective import PartnerBox, project_box

CAR_CODE = 100
MIN_SILHOUETTE_PX = 150
METHODS = ("identity", "calibrated", "homography", "mesh", "svudis")
WORK = Path("bench/work/geometry")


def box_scores(bbox, silhouette, width, wraps):
    ys, xs = np.nonzero(silhouette)
    xs = xs.astype(float)
    x0, y0, x1, y1 = bbox
    if wraps:
        xs = xs + width * np.round(((x0 + x1) / 2 - xs) / width)
    inside = (xs >= x0 - 1) & (xs <= x1 + 1) & (ys >= y0 - 1) & (ys <= y1 + 1)
    sx0, sy0, sx1, sy1 = xs.min(), ys.min(), xs.max() + 1, ys.max() + 1
    ix = max(0.0, min(x1, sx1) - max(x0, sx0))
    iy = max(0.0, min(y1, sy1) - max(y0, sy0))
    union = (x1 - x0) * (y1 - y0) + (sx1 - sx0) * (sy1 - sy0) - ix * iy
    return ix * iy / union, float(inside.mean())


def measure(n: int, seed: int):
    folder = WORK / f"n{n}_s{seed}"
    config = SynthConfig(n_cameras=n, fov_deg=80, overlap=0.25, width=640, height=360, seed=seed)
    if not (folder / "rig.json").is_file():
        generate(config, folder, overwrite=True)
    rig = load_rig(folder / "rig.json")
    scene = json.loads((folder / "scene.json").read_text())
    names = [f"{i:02d}_{c.name}" for i, c in enumerate(rig.ordered)]
    seg = [cv2.imread(str(folder / "seg" / f"{name}.png"), cv2.IMREAD_UNCHANGED) for name in names]
    images, _ = load_images(rig)
    rows = []
    for method in METHODS:
        try:
            panorama = stitch(rig, images, method)
        except StitchingError:
            rows.append({"n": n, "method": method, "failed": True})
            continue
        seg_pano = panorama.compose_labels(seg)
        for car in scene["cars"]:
            code = CAR_CODE + car["id"]
            silhouette = seg_pano == code
            if silhouette.sum() < MIN_SILHOUETTE_PX:
                continue
            centre = np.array([car["centre_ego"]])
            result = panorama.project(centre)
            if not result.visible[0]:
                continue
            cam = int(result.camera[0])
            truth = camera_pixels(rig, centre)[cam][0][0]
            if seg[cam][int(round(truth[1])), int(round(truth[0]))] != code:
                continue  # the centre's own ray is blocked: no visible centre to aim at
            u, v = result.pixels[0]
            map_x, map_y = panorama.maps[cam]
            read = cv2.remap(
                np.dstack([map_x, map_y]), np.float32([[u]]), np.float32([[v]]), cv2.INTER_LINEAR
            )[0, 0]
            truth_pano, found = panorama.camera_to_panorama(cam, truth[None])
            offset = float(np.linalg.norm(truth_pano[0] - (u, v))) if found[0] else float("nan")
            box = PartnerBox(
                center=tuple(car["centre_ego"]),
                length_m=car["length"],
                width_m=car["width"],
                height_m=car["height"],
                yaw_deg=car["yaw_deg"],
            )
            projection = project_box(panorama, box)
            ui, vi = (int(round(c)) for c in projection.mark_pixel)
            ui %= panorama.size[1]
            hit = bool((seg_pano[max(0, vi - 1) : vi + 2, max(0, ui - 1) : ui + 2] == code).any())
            iou, coverage = box_scores(projection.bbox, silhouette, panorama.size[1], panorama.wraps)
            rows.append(
                {
                    "n": n,
                    "seed": seed,
                    "car": car["id"],
                    "method": method,
                    "failed": False,
                    "error_px": float(np.linalg.norm(read - truth)),
                    "error_width_pct": 100.0 * offset / panorama.size[1],
                    "hit": hit,
                    "mark_shift_px": projection.mark_shift_px,
                    "iou": iou,
                    "coverage": coverage,
                }
            )
    return rows


def table(rows) -> str:
    lines = [
        "| method | N | cars | median readback error px | max error px | max error % of width "
        "| mark on car | max mark shift px | mean box IoU | min silhouette coverage |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method in METHODS:
        for n in sorted({r["n"] for r in rows}):
            mine = [r for r in rows if r["method"] == method and r["n"] == n and not r["failed"]]
            failed = sum(1 for r in rows if r["method"] == method and r["n"] == n and r["failed"])
            if not mine:
                lines.append(
                    f"| {method} | {n} | 0 | - | - | - | - | - | - | - |"
                    + (f" ({failed} sets failed)" if failed else "")
                )
                continue
            errors = np.array([r["error_px"] for r in mine])
            width_pct = np.nanmax([r["error_width_pct"] for r in mine])
            hits = np.mean([r["hit"] for r in mine])
            shift = max(r["mark_shift_px"] for r in mine)
            iou = np.mean([r["iou"] for r in mine])
            coverage = min(r["coverage"] for r in mine)
            lines.append(
                f"| {method} | {n} | {len(mine)} | {np.median(errors):.3f} | {errors.max():.3f} | "
                f"{width_pct:.3f} | {hits:.0%} | {shift:.1f} | {iou:.3f} | {coverage:.3f} |"
                + (f" ({failed} sets failed)" if failed else "")
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets-per-n", type=int, default=4)
    parser.add_argument("--out", type=Path, default=Path("bench/results"))
    args = parser.parse_args()
    rows = []
    for n in range(2, 7):
        for seed in range(args.sets_per_n):
            rows += measure(n, 500 + 10 * n + seed)
    text = table(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "geometry.md").write_text(text + "\n")
    (args.out / "geometry.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()

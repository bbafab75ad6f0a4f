"""Speed and memory of stitching a 5-camera 1600x900 rig, and of re-stitching video frames.

Peers in the same run: a bare ``cv2.remap`` of one image to the same output size (the floor for
any re-stitch), twice: with camera 0's own map, which leaves most of the panorama outside the image
(remap is quick there), and with a map that samples the image at every panorama pixel, as a
re-stitch must; and the calibrated baseline. Each stitch runs in a fresh subprocess so its peak
resident memory (ru_maxrss) is its own. Writes bench/results/speed.md and prints it.
Usage: .venv/bin/python bench/speed.py [--repeat 5] [--stitch-repeat 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
from timing import best_of

WORK = Path("bench/work/speed")
RIG = WORK / "rig5_1600x900"


def ensure_rig() -> Path:
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    if not (RIG / "rig.json").is_file():
        generate(
            SynthConfig(n_cameras=5, fov_deg=70, overlap=0.15, width=1600, height=900, seed=3),
            RIG,
            overwrite=True,
        )
    return RIG / "rig.json"


CHILD = """
import json, resource, sys, time
from chatstitch.stitching import load_images, load_rig, stitch
rig = load_rig(sys.argv[1]); images, _ = load_images(rig)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
panorama = stitch(rig, images, sys.argv[2])
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
report = panorama.report
print(json.dumps({"seconds": seconds, "peak_mb": peak / 1024, "before_mb": base / 1024,
                  "psnr": report["mean_psnr"], "canvas": list(panorama.size),
                  "timings": report["timings_s"]}))
"""


def stitch_in_child(rig: Path, method: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(rig), method], check=True, capture_output=True, text=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs of each frame row (best kept)")
    parser.add_argument(
        "--stitch-repeat", type=int, default=3, help="fresh processes per stitch method (fastest kept)"
    )
    parser.add_argument("--out", type=Path, default=Path("bench/results"))
    args = parser.parse_args()
    from chatstitch.stitching import load_images, load_rig, stitch

    rig_path = ensure_rig()
    methods = ("calibrated", "svudis", "svudis-steps-25", "svudis-steps-10")
    rows = {
        m: min((stitch_in_child(rig_path, m) for _ in range(args.stitch_repeat)), key=lambda r: r["seconds"])
        for m in methods
    }
    rig = load_rig(rig_path)
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "calibrated")
    panorama.restitch(images)  # builds the cached atlas map once
    map_x, map_y = (np.nan_to_num(m, nan=-10.0) for m in panorama.maps[0])
    inside = float(np.isfinite(panorama.maps[0][0]).mean())
    bare = best_of(lambda: cv2.remap(images[0], map_x, map_y, cv2.INTER_LINEAR), args.repeat)
    height, width = panorama.size
    source_h, source_w = images[0].shape[:2]
    every_x, every_y = np.meshgrid(
        np.linspace(0, source_w - 1, width, dtype=np.float32),
        np.linspace(0, source_h - 1, height, dtype=np.float32),
    )
    bare_full = best_of(lambda: cv2.remap(images[0], every_x, every_y, cv2.INTER_LINEAR), args.repeat)
    again = best_of(lambda: panorama.restitch(images), args.repeat)
    lines = [
        f"5 cameras 1600x900 -> {width}x{height} panorama "
        f"(`bench/speed.py`: fastest of {args.stitch_repeat} fresh processes per stitch, "
        f"best of {args.repeat} for the frame rows)",
        "",
        "| what | seconds | peak memory MB | mean seam PSNR dB | ratio |",
        "|---|---|---|---|---|",
    ]
    for method, row in rows.items():
        ratio = row["seconds"] / rows["calibrated"]["seconds"]
        lines.append(
            f"| stitch `{method}` (whole recipe, adaptation included) | {row['seconds']:.2f} | "
            f"{row['peak_mb']:.0f} | {row['psnr']:.2f} | {ratio:.2f}x calibrated |"
        )
    lines.append(
        f"| bare `cv2.remap` of one image to the panorama size, camera 0's map ({inside:.0%} of the "
        f"panorama inside the image) | {bare:.4f} | - | - | 1.00 |"
    )
    lines.append(
        f"| bare `cv2.remap` of one image to the panorama size, every pixel sampled | {bare_full:.4f} "
        f"| - | - | {bare_full / bare:.2f}x camera 0's map |"
    )
    lines.append(
        f"| `Panorama.restitch` of a new 5-image frame | {again:.4f} | - | - | "
        f"{again / bare_full:.2f}x the every-pixel remap, {again / bare:.2f}x camera 0's |"
    )
    text = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "speed.md").write_text(text + "\n")
    (args.out / "speed.json").write_text(
        json.dumps(
            {
                "stitch": rows,
                "bare_remap_s": bare,
                "bare_remap_every_pixel_s": bare_full,
                "restitch_s": again,
            },
            indent=1,
        )
    )
    print(text)


if __name__ == "__main__":
    main()

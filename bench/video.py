"""Video processing speed: 1280-px-wide 360-degree panoramas with every partner mesh-rendered.

Rows, all in the same run on the same frames (a synthetic 6-camera ring, five partners: two that
keep pace with the ego, three that pass it): ``chatstitch video`` (``write_video``, the frame
cache on), the same without the frame cache (every partner rendered afresh at its exact view:
the path before the cache), and the peer, the raw restitched frames written without partners
(read + restitch + encode on the same worker threads: the floor a video with partners can reach).
World generation and the one-off stitch are not timed. Each row is the best of ``--repeat`` runs
by wall clock; the machine is shared, so the process CPU seconds per frame are given too.
Writes bench/results/video.md (and video.json) and prints it.
Usage: nice -n 10 .venv/bin/python bench/video.py [--repeat 3] [--frames 30] [--width 1280]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2

WORK = Path("bench/work/video")


def raw_video(world: Path, panorama, out: Path) -> dict:
    """The peer: every frame read, restitched and encoded, with no partner drawn."""
    from chatstitch.rendering.video import _read_frame, _write_frame, load_sequence, lower_worker_priority

    seq = load_sequence(world / "sequence")

    def read_and_restitch(k: int):
        return panorama.restitch(_read_frame(seq, k, panorama.names)[1])

    height, width = panorama.size
    size = (width + width % 2, height + height % 2)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, size)
    n = len(seq.file.frames)
    start = time.perf_counter()
    # The same worker threads as write_video's, at the same priority.
    workers = dict(max_workers=1, initializer=lower_worker_priority)
    with ThreadPoolExecutor(**workers) as reader, ThreadPoolExecutor(**workers) as encoder:
        pending, written = reader.submit(read_and_restitch, 0), None
        for k in range(n):
            image = pending.result()
            if k + 1 < n:
                pending = reader.submit(read_and_restitch, k + 1)
            if written is not None:
                written.result()
            written = encoder.submit(_write_frame, writer, image, size)
        written.result()
    writer.release()
    return {"frames": n, "seconds_total": time.perf_counter() - start}


def timed(fn) -> tuple[dict, float]:
    cpu = time.process_time()
    result = fn()
    return result, time.process_time() - cpu


def best(runs: list[tuple[dict, float]]) -> tuple[dict, float]:
    return min(runs, key=lambda run: run[0]["seconds_total"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--out", type=Path, default=Path("bench/results"))
    args = parser.parse_args()
    from chatstitch.rendering.video import bench_world, write_video

    WORK.mkdir(parents=True, exist_ok=True)
    world, panorama, assets, _, _ = bench_world(WORK, args.width, args.frames, reuse=True)

    def video(cache: bool) -> dict:
        report = write_video(
            world / "sequence", WORK / "video.mp4", assets, panorama, progress=False, frame_cache=cache
        )
        return report.model_dump()

    variants = {
        "cached": lambda: video(True),
        "uncached": lambda: video(False),
        "raw": lambda: raw_video(world, panorama, WORK / "raw.mp4"),
    }
    variants["cached"]()  # warm-up: GL context, meshes, the restitch atlas
    load = os.getloadavg()
    runs: dict[str, list] = {name: [] for name in variants}
    for _ in range(args.repeat):  # interleaved, so a burst of other load hits every row alike
        for name, run in variants.items():
            runs[name].append(timed(run))
    cached, uncached, raw = (best(runs[k]) for k in variants)
    n = args.frames
    fps_raw = n / raw[0]["seconds_total"]
    height, width = panorama.size

    def row(name: str, run: tuple[dict, float]) -> str:
        report, cpu = run
        fps = n / report["seconds_total"]
        per = 1000.0 / n
        stages = [report.get(f"seconds_{s}") for s in ("read", "stitch", "render", "composite", "write")]
        cells = " | ".join("-" if v is None else f"{v * per:.1f}" for v in stages)
        return (
            f"| {name} | {fps:.1f} | {report['seconds_total'] * per:.1f} | {cells} | {cpu * per:.1f} | "
            f"{fps / fps_raw:.2f} |"
        )

    stats = cached[0]["cache"]
    lines = [
        f"{n} frames of a {width}x{height} panorama (6 cameras {panorama.source_sizes[0][1]}x"
        f"{panorama.source_sizes[0][0]}), {len(assets)} mesh-rendered partners; `bench/video.py`, "
        f"best of {args.repeat}, {os.cpu_count()} CPUs, load average {load[0]:.1f} before",
        "",
        "Stage columns are busy milliseconds per frame; read + stitch and write run on threads beside "
        "render + composite, so they overlap the total.",
        "",
        "| what | fps | ms/frame | read | stitch | render | composite | write | CPU ms/frame | fps / peer |",
        "|---|---|---|---|---|---|---|---|---|---|",
        row("`chatstitch video` (frame cache)", cached),
        row("no frame cache (each partner rendered afresh at its exact view)", uncached),
        row("peer: raw restitched frames, no partners", raw),
        "",
        f"Frame cache over the {n} x {len(assets)} partner-frames: renders {stats['render_hit']} "
        f"re-used / {stats['render_miss']} made, placements {stats['place_hit']} / {stats['place_miss']}, "
        f"projections {stats['project_hit']} / {stats['project_miss']}.",
    ]
    text = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "video.md").write_text(text + "\n")
    data = {k: [{"report": r, "cpu_s": c} for r, c in v] for k, v in runs.items()}
    (args.out / "video.json").write_text(json.dumps({"load_average": load, "runs": data}, indent=1))
    print(text)


if __name__ == "__main__":
    main()

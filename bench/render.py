"""Render-time benchmark: the radiance-field renderer against the mesh renderer, same asset and view.

For every bundled asset that ships a field, both renderers draw the same view (azimuth 30, elevation
15, the mesh renderer's default framing) at 128x128 and 256x256, best of ``--repeat`` after a warm-up,
on this machine's CPU threads (torch's default count; the mesh renderer is pyrender through EGL). The
mesh renderer is the peer: the ratio column is field time / mesh time. Writes bench/results/render.md.

    .venv/bin/python bench/render.py [--repeat 5] [--out bench/results]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from timing import best_of

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.rendering.field_renderer import render_field_asset
from chatstitch.rendering.mesh_renderer import default_focal, render_asset
from chatstitch.tools.view import View

SIZES = (128, 256)
VIEW = View(azimuth_deg=30.0, elevation_deg=15.0, distance_m=9.0)


def best_seconds(render, args: tuple, focal: float, repeat: int) -> float:
    render(*args, focal_px=focal)  # warm-up: field loaded, meshes parsed, EGL context made
    return best_of(lambda: render(*args, focal_px=focal), repeat)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("bench/results"))
    args = parser.parse_args()
    bank = AssetBank.load()
    lines = [
        f"best of {args.repeat} after a warm-up; view azimuth 30, elevation 15; torch threads "
        f"{torch.get_num_threads()}",
        "",
        "| asset | size | mesh render (s) | field render (s) | field / mesh |",
        "|---|---|---:|---:|---:|",
    ]
    worst_256 = 0.0
    for entry in bank.entries():
        if bank.field_path(entry.id) is None:
            continue
        for side in SIZES:
            size = (side, side)
            focal = default_focal(size, VIEW, entry.dims)
            call = (bank, entry.id, VIEW, size)
            mesh = best_seconds(render_asset, call, focal, args.repeat)
            field = best_seconds(render_field_asset, call, focal, args.repeat)
            if side == 256:
                worst_256 = max(worst_256, field)
            lines.append(f"| {entry.id} | {side}x{side} | {mesh:.3f} | {field:.3f} | {field / mesh:.1f}x |")
            print(lines[-1], flush=True)
    lines += [
        "",
        f"slowest 256x256 field render {worst_256:.2f} s (target <= 1 s): "
        f"{'OK' if worst_256 <= 1.0 else 'MISSED'}",
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "render.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

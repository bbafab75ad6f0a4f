"""Background Stitching agent's tool: stitch an allow-listed rig into the surround view.

The rig is named by its file-registry id (a bundled sample or a file the user passed), never by
a path from model text. The panorama is stored content-addressed (method + rig JSON + image
bytes), so stitching the same rig again is a load, and only its key enters the scene.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator

from chatstitch.graph.scene import RigRef
from chatstitch.graph.store import digest, file_digest
from chatstitch.stitching import load_images, load_rig, stitch
from chatstitch.stitching.stitcher import DEFAULT_METHOD, available_methods
from chatstitch.tools.agent_common import AgentArgs, Env, make_tool, patch, set_rig_op

AGENT = "background_stitching"
GROUND_TRUTH_FORMAT = "chatstitch-synthetic-scene/1"


class StitchArgs(AgentArgs):
    rig: str = Field(min_length=1, max_length=200, description="file registry id of the rig, e.g. 'street'")
    method: str = Field(
        default="auto",
        description="'auto' (SV-UDIS: calibration or the network, then test-time mesh adaptation), "
        + ", ".join(f"'{m}'" for m in available_methods()),
    )

    @field_validator("method")
    @classmethod
    def _known_method(cls, value: str) -> str:
        value = value.strip().lower()
        if value != "auto" and value not in available_methods():
            raise ValueError(f"unknown method {value!r}; choose auto, {', '.join(available_methods())}")
        return value


def panorama_key(rig, method: str) -> str:
    """Content address of a stitch: method, the rig JSON and every input image's bytes."""
    images = [file_digest(rig.image_path(camera)) for camera in rig.ordered]
    return digest("panorama/1", method, rig.to_json(), *images)


def ground_truth_path(rig_path: Path) -> str | None:
    """The synthetic ``scene.json`` next to a rig (ground truth of which cars are hidden), if any."""
    candidate = rig_path.parent / "scene.json"
    if not candidate.is_file():
        return None
    try:
        data = json.loads(candidate.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return str(candidate) if isinstance(data, dict) and data.get("format") == GROUND_TRUTH_FORMAT else None


def make_tools(env: Env) -> list:
    def stitch_surround_view(rig: str, method: str = "auto", runtime: Any = None) -> tuple[str, dict]:
        ctx = env.context(runtime)
        entry = ctx.files.get(rig, "rig")
        loaded = load_rig(entry.path)
        chosen = DEFAULT_METHOD if method == "auto" else method
        key = panorama_key(loaded, chosen)
        store = env.store(runtime)
        cached = store.has_panorama(key)
        env.emit(runtime, AGENT, f"{'loading' if cached else 'stitching'} {entry.id} ({chosen})")
        if cached:
            panorama = store.load_panorama(key)
        else:
            images, warnings = load_images(loaded)
            for warning in warnings:
                env.emit(runtime, AGENT, f"warning: {warning}")
            panorama = stitch(
                loaded, images, chosen, on_stage=lambda stage: env.emit(runtime, AGENT, f"stage {stage} done")
            )
            store.save_panorama(key, panorama)
        height, width = panorama.size
        ref = RigRef(
            id=entry.id,
            name=loaded.name,
            path=entry.path,
            cameras=len(loaded.cameras),
            ground_truth=ground_truth_path(Path(entry.path)),
        )
        ego = None if loaded.ego is None else loaded.ego.model_dump()
        psnr = panorama.report.get("mean_psnr")
        quality = f", mean seam PSNR {psnr:.1f} dB" if isinstance(psnr, int | float) else ""
        summary = (
            f"stitched rig {entry.id}: {len(loaded.cameras)} cameras, {width}x{height} px, "
            f"method {chosen}{quality}{' (from the store)' if cached else ''}"
        )
        return summary, patch(
            set_rig_op(ref, key, chosen, ego),
            changes=[
                f"stitched the {entry.id} surround view ({len(loaded.cameras)} cameras, {width}x{height}, "
                f"method {chosen})"
            ],
            panorama=str(store.panorama_dir(key) / "panorama.png"),
        )

    return [
        make_tool(
            stitch_surround_view,
            "stitch_surround_view",
            StitchArgs,
            "Stitch the cameras of an allow-listed rig into the surround-view panorama.",
        )
    ]

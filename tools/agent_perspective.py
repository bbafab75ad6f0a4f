"""Perspective Measurement agent's tool: a partner's 3D box (its size) seen in the panorama."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from chatstitch.tools.agent_common import (
    AgentArgs,
    Env,
    as_partner,
    make_tool,
    patch,
    put_partner,
    require_panorama,
    targets,
    updated,
)
from chatstitch.tools.perspective import project_box

AGENT = "perspective"


class BoxArgs(AgentArgs):
    partner_id: str = Field(min_length=1, max_length=40, description="partner id, or 'all'")
    length_m: float | None = Field(default=None, gt=0.5, le=30, description="metres; None keeps the size")
    width_m: float | None = Field(default=None, gt=0.3, le=10)
    height_m: float | None = Field(default=None, gt=0.3, le=10)


def make_tools(env: Env) -> list:
    def measure_box(
        partner_id: str,
        length_m: float | None = None,
        width_m: float | None = None,
        height_m: float | None = None,
        runtime: Any = None,
    ) -> tuple[str, dict]:
        scene = env.draft(runtime)
        panorama = require_panorama(env, runtime, scene)
        size = {k: v for k, v in (("length_m", length_m), ("width_m", width_m), ("height_m", height_m)) if v}
        ops, lines, changes = [], [], []
        for partner in targets(scene, partner_id):
            sized = updated(partner, **size)
            projection = project_box(panorama, as_partner(sized).box(scene.ego))
            boxed = updated(
                sized,
                bbox=None if projection.bbox is None else tuple(round(v, 2) for v in projection.bbox),
                pixel=projection.mark_pixel if projection.mark_pixel is not None else sized.pixel,
                visible=projection.visible,
                approximate=projection.approximate,
                boxed=True,
            )
            ops.append(put_partner(boxed))
            dims = (
                " x ".join(f"{round(v, 1):g}" for v in (boxed.length_m, boxed.width_m, boxed.height_m)) + " m"
            )
            if projection.bbox is None:
                lines.append(f"partner {boxed.id}: box {dims} is outside every camera")
            else:
                x0, y0, x1, y1 = projection.bbox
                lines.append(
                    f"partner {boxed.id}: box {dims} spans ({x0:.0f}, {y0:.0f})-({x1:.0f}, {y1:.0f})"
                )
            seen = ""  # the box can reach into a view its centre is out of (and the other way round)
            if boxed.visible != partner.visible:
                seen = ", its box partly in view" if boxed.visible else ", its box in no camera's view"
            changes.append(f"boxed {boxed.label()} ({dims}){seen}")
        if len(changes) > 3:
            changes = [f"boxed {len(changes)} partners"]
        return "; ".join(lines), patch(*ops, changes=changes)

    return [
        make_tool(
            measure_box,
            "measure_box",
            BoxArgs,
            "Project a partner's 3D box (optionally with a new size) onto the panorama and box it.",
        )
    ]

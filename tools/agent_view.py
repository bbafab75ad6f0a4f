"""3D Asset View Change agent's tool: from where the partner's asset must be rendered.

The view reproduces how the rig camera that sees the partner looks at it (``tools.view.asset_view``
with that camera's centre, the partner's box centre and its yaw in the ego frame).
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from chatstitch.graph.scene import ViewState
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
from chatstitch.tools.view import DEFAULT_CAMERA_POSITION, asset_view

AGENT = "view_change"


class ViewArgs(AgentArgs):
    partner_id: str = Field(min_length=1, max_length=40, description="partner id, or 'all'")


def make_tools(env: Env) -> list:
    def compute_view(partner_id: str, runtime: Any = None) -> tuple[str, dict]:
        scene = env.draft(runtime)
        panorama = require_panorama(env, runtime, scene)
        rig = panorama.rig
        ops, lines = [], []
        for partner in targets(scene, partner_id):
            box = as_partner(partner).box(scene.ego)
            camera_position, camera_name = DEFAULT_CAMERA_POSITION, None
            if rig is not None and rig.has_extrinsics and partner.camera is not None:
                camera = next((c for c in rig.ordered if c.name == partner.camera), None)
                if camera is not None:
                    camera_position, camera_name = tuple(camera.extrinsics[:3, 3]), camera.name
            frame = env.bank(runtime).get(partner.asset).frame if partner.asset else None
            view = asset_view(camera_position, box.center, box.yaw_deg, frame)
            state = ViewState(
                azimuth_deg=round(view.azimuth_deg, 3),
                elevation_deg=round(view.elevation_deg, 3),
                distance_m=round(view.distance_m, 3),
                roll_deg=view.roll_deg,
                camera=camera_name,
            )
            ops.append(put_partner(updated(partner, view=state)))
            lines.append(
                f"partner {partner.id}: azimuth {state.azimuth_deg:.0f}, "
                f"elevation {state.elevation_deg:.1f}, distance {state.distance_m:.1f} m"
            )
        return "; ".join(lines), patch(*ops)

    return [
        make_tool(
            compute_view,
            "compute_view",
            ViewArgs,
            "Compute the render view (azimuth, elevation, distance) of a partner's asset from its pose.",
        )
    ]

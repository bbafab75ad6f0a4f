"""The final image of a turn: the panorama with every marked partner drawn on it.

Boxed partners get ``tools.marks.draw_marks`` (3D wireframe, 2D box, marker, label); partners that
are only marked get a marker and label; partners the user hid (``shown`` False) are not drawn.
The image is stored under the digest of everything it depends on (panorama key + each drawn
partner's geometry), so a turn that changes only a colour, a model or an opacity reuses the same
file instead of drawing again.

When the mesh renderer and see-through compositing exist (``tools.agent_render.renderer_available``)
every partner shown see-through is first rendered with its 3D asset (colour, opacity) at its true
place (``tools.agent_render.render_scene``), then the marks go on top; without them (or if
rendering fails on this machine) the image is the marked panorama.
"""

from __future__ import annotations

import json

from chatstitch.graph.scene import PLACEMENT_FIELDS, PartnerState, Scene
from chatstitch.graph.store import ArtifactStore, digest
from chatstitch.tools.agent_common import as_partner

COMPOSITE_VERSION = "composite/2"


def _geometry(partner: PartnerState) -> dict:
    return partner.model_dump(mode="json", include=PLACEMENT_FIELDS | {"pixel", "marked", "boxed"})


def _rendered(partner: PartnerState) -> dict:
    return {**_geometry(partner), **partner.model_dump(mode="json", include={"asset", "rgb", "opacity"})}


def rendered_partners(scene: Scene) -> list[PartnerState]:
    from chatstitch.tools.agent_render import renderer_available

    return [p for p in scene.partners if p.drawn_through] if renderer_available() else []


def composite_key(scene: Scene) -> str | None:
    if scene.panorama_key is None:
        return None
    drawn = [_geometry(p) for p in scene.partners if (p.marked or p.boxed) and p.shown]
    renders = [_rendered(p) for p in rendered_partners(scene)]
    return digest(COMPOSITE_VERSION, scene.panorama_key, json.dumps([drawn, renders], sort_keys=True))


def compose(store: ArtifactStore, scene: Scene, bank_getter=None) -> tuple[str | None, bool]:
    """(path of the composite image, whether it was drawn now) for the scene; (None, False) if unstitched."""
    key = composite_key(scene)
    if key is None:
        return None, False
    path = store.keyed_path("composites", key, ".png")
    if path.is_file():
        return str(path), False
    import cv2

    from chatstitch.rendering.overlay import Style, draw_marker
    from chatstitch.tools.marks import PARTNER_COLOUR_BGR, draw_marks, measure_partners

    panorama = store.load_panorama(scene.panorama_key)
    image = panorama.image
    renders = rendered_partners(scene)
    if renders and bank_getter is not None:
        from chatstitch.tools.agent_render import scene_layer

        try:
            image, _ = scene_layer(panorama, scene, bank_getter())
        except Exception:  # the render tool already told the user why; the marks still go on
            image = panorama.image
    boxed = [p for p in scene.partners if p.boxed and p.shown]
    marks = measure_partners(panorama, [as_partner(p) for p in boxed], scene.ego)
    image = draw_marks(image, marks, wraps=panorama.wraps)
    for partner in scene.partners:
        if partner.shown and partner.marked and not partner.boxed and partner.pixel is not None:
            label = f"#{partner.id} {partner.category} {partner.distance_m or 0:.0f} m"
            image = draw_marker(
                image, partner.pixel, Style(color=PARTNER_COLOUR_BGR), label=label, wraps=panorama.wraps
            )
    ok, encoded = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:  # pragma: no cover - cv2 always encodes a uint8 image
        raise RuntimeError("could not encode the composite")
    return str(store.put_keyed("composites", key, ".png", encoded.tobytes())), True

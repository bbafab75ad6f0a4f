"""Foreground Rendering agent's tools: how partners are drawn over the background.

- ``set_render_style`` records a partner's see-through switch and opacity.
- ``render_partners`` renders partners shown see-through with their 3D asset (mesh renderer, or
  with ``renderer="field"`` the asset's trained radiance field, an error naming
  ``chatstitch assets build-field`` where it has none; + see-through compositing,
  ``chatstitch.rendering.composite.composite_scene``) on the current
  panorama and reports, per partner, whether it was drawn or why not. The graph schedules it
  itself (a derived step) after anything that changes how a see-through partner looks: its
  style, asset, colour, view or pose, or a new panorama.
- ``make_video`` writes an MP4 over the rig's time sequence (``chatstitch.rendering.video``).

The rendering tools exist only where the rendering modules do (:func:`renderer_available`,
:func:`video_available`); without them the final image is the panorama with the partners
marked and boxed, and the answer says so. The final compose step draws the same renders again
for the whole scene (:func:`render_scene`); meshes are cached by the renderer, so that is cheap.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import threading
from collections import OrderedDict
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from chatstitch.errors import InputError
from chatstitch.graph.scene import PLACEMENT_FIELDS, PartnerState, Scene
from chatstitch.tools.agent_common import (
    AgentArgs,
    Env,
    as_partner,
    cars_phrase,
    make_tool,
    model_for,
    no_model_words,
    patch,
    put_partner,
    require_panorama,
    targets,
    updated,
)

AGENT = "foreground_rendering"
RENDER_MODULES = ("chatstitch.rendering.mesh_renderer", "chatstitch.rendering.composite")
VIDEO_MODULE = "chatstitch.rendering.video"
MIN_OPACITY = 0.05
_RENDER_LOCK = threading.Lock()


def _exists(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


@functools.cache  # asked several times per turn; what is installed does not change while running
def renderer_available() -> bool:
    """Whether the mesh renderer and see-through compositing are installed (without importing them)."""
    return all(_exists(name) for name in RENDER_MODULES)


@functools.cache
def video_available() -> bool:
    return renderer_available() and _exists(VIDEO_MODULE)


class RenderStyleArgs(AgentArgs):
    partner_id: str = Field(min_length=1, max_length=40, description="partner id, or 'all'")
    see_through: bool | None = Field(default=None, description="draw it through what occludes it")
    opacity: float | None = Field(default=None, ge=MIN_OPACITY, le=1.0, description="absolute opacity")
    opacity_change: float | None = Field(
        default=None, ge=-1.0, le=1.0, description="add to the opacity (negative: more transparent)"
    )
    shown: bool | None = Field(
        default=None,
        description="false: hide it from the picture (it stays in the scene); true: draw it again",
    )

    @model_validator(mode="after")
    def _something(self) -> RenderStyleArgs:
        if all(v is None for v in (self.see_through, self.opacity, self.opacity_change, self.shown)):
            raise ValueError("give see_through, opacity, opacity_change or shown")
        if self.opacity is not None and self.opacity_change is not None:
            raise ValueError("give opacity or opacity_change, not both")
        return self


RENDERER_HELP = "mesh (fast default) or field (the asset's trained radiance field)"


class RenderArgs(AgentArgs):
    partner_id: str = Field(min_length=1, max_length=40, description="partner id, or 'all'")
    renderer: Literal["mesh", "field"] = Field(default="mesh", description=RENDERER_HELP)


class VideoArgs(AgentArgs):
    fps: float | None = Field(default=None, gt=0, le=120, description="frame rate; None: the sequence's own")
    renderer: Literal["mesh", "field"] = Field(default="mesh", description=RENDERER_HELP)


# ---------------------------------------------------------------------- rendering


def _asset_and_colour(bank, partner: PartnerState, renderer: str = "mesh") -> tuple[str | None, Any]:
    """The asset a partner is rendered with and its colour (None: the model keeps its own); the
    asset None for a kind the bank has no model for."""
    asset = model_for(bank, partner)
    if asset is None:
        return None, None
    entry = bank.get(asset)
    paintable = entry.recolourable and renderer == "mesh"  # a radiance field keeps its own colours
    colour = partner.rgb if (partner.rgb is not None and paintable) else None
    return asset, colour


_LAYERS: OrderedDict[str, tuple[np.ndarray, dict]] = OrderedDict()
LAYER_CACHE = 4
_CHOSEN: OrderedDict[str, str] = OrderedDict()
"""Layer key -> the renderer ``render_partners`` last drew that look with (the final compose asks for it)."""


def layer_key(scene: Scene, bank) -> str:
    """Digest of everything the rendered layer depends on (panorama + each see-through partner's look)."""
    from chatstitch.graph.store import digest

    looks = []
    for partner in scene.partners:
        if not partner.drawn_through:
            continue
        asset, colour = _asset_and_colour(bank, partner)
        looks.append(
            {
                **partner.model_dump(mode="json", include=PLACEMENT_FIELDS | {"opacity"}),
                "asset": asset,
                "colour": None if colour is None else list(colour),
            }
        )
    return digest("render-layer/1", scene.panorama_key or "", json.dumps(looks, sort_keys=True))


def scene_layer(panorama, scene: Scene, bank, renderer: str | None = None) -> tuple[np.ndarray, dict]:
    """The panorama with every see-through partner rendered; cached per :func:`layer_key` and renderer.

    The render tool and the final compose both ask for it, so a turn renders once; ``renderer``
    None (the compose) takes the one the render tool last used for this look, else ``mesh``.
    """
    look = layer_key(scene, bank)
    renderer = renderer or _CHOSEN.get(look, "mesh")
    key = f"{look}/{renderer}"
    if key in _LAYERS:
        _LAYERS.move_to_end(key)
        return _LAYERS[key]
    partners = [p for p in scene.partners if p.drawn_through]
    result = (panorama.image, {})
    if partners:
        result = render_scene(panorama, scene, bank, partners, renderer=renderer)
    _LAYERS[key] = result
    _CHOSEN[look] = renderer
    for table in (_LAYERS, _CHOSEN):
        while len(table) > LAYER_CACHE:
            table.popitem(last=False)
    return result


def render_scene(
    panorama,
    scene: Scene,
    bank,
    partners: list[PartnerState],
    image: np.ndarray | None = None,
    renderer: str = "mesh",
):
    """The panorama (or ``image``) with ``partners`` rendered see-through; (image, {id: reason or None}).

    Renders one job at a time (:func:`guarded_render`).
    """
    return guarded_render(lambda: _render_scene(panorama, scene, bank, partners, image, renderer))


def guarded_render(work):
    """Run ``work()`` (anything that renders) one render job at a time.

    The shared renderer itself is thread-safe (``rendering.offscreen``); the lock keeps one turn's
    partners from interleaving with another session's.
    """
    with _RENDER_LOCK:
        return work()


def _render_scene(
    panorama, scene: Scene, bank, partners: list[PartnerState], image: np.ndarray | None, renderer: str
):
    from chatstitch.rendering.composite import PartnerAsset, SeeThrough, composite_scene

    canvas = panorama.image if image is None else image
    outcomes: dict[str, str | None] = {}
    by_opacity: dict[float, list[PartnerState]] = {}
    for partner in partners:
        by_opacity.setdefault(round(partner.opacity, 3), []).append(partner)
    for opacity, group in sorted(by_opacity.items()):
        items = []
        for partner in group:
            asset, colour = _asset_and_colour(bank, partner, renderer)
            if asset is None:
                outcomes[partner.id] = no_model_words(partner)
                continue
            items.append(PartnerAsset.from_partner(as_partner(partner), scene.ego, asset, colour=colour))
        if not items:
            continue
        result = composite_scene(
            panorama,
            items,
            bank=bank,
            image=canvas,
            ego=scene.ego,
            style=SeeThrough(opacity=opacity),
            marks=False,
            labels=False,
            renderer=renderer,
        )
        canvas = result.image
        for outcome in result.partners:
            outcomes[str(outcome.id)] = None if outcome.drawn else (outcome.reason or "not drawn")
    return canvas, outcomes


def make_tools(env: Env) -> list:
    def set_render_style(
        partner_id: str,
        see_through: bool | None = None,
        opacity: float | None = None,
        opacity_change: float | None = None,
        shown: bool | None = None,
        runtime: Any = None,
    ) -> tuple[str, dict]:
        scene = env.draft(runtime)
        chosen = targets(scene, partner_id)
        ops, changes, notes = [], [], []
        alike: list[PartnerState] = []
        for partner in chosen:
            fields: dict[str, Any] = {}
            if see_through is not None:
                fields["see_through"] = see_through
            if shown is not None:
                fields["shown"] = shown
            elif see_through:  # to be seen through the buildings, it must be in the picture
                fields["shown"] = True
            if opacity is not None:
                fields["opacity"] = opacity
            if opacity_change is not None:
                new = round(partner.opacity + opacity_change, 3)
                if (new < MIN_OPACITY and partner.opacity <= MIN_OPACITY + 1e-9) or (
                    new > 1.0 and partner.opacity >= 1.0 - 1e-9
                ):
                    limit = "transparent" if new < MIN_OPACITY else "opaque"
                    raise InputError(
                        f"car {partner.id} is already at opacity {partner.opacity:.2f}, as {limit} as it gets"
                    )
                fields["opacity"] = min(1.0, max(MIN_OPACITY, new))
            after = updated(partner, **fields)
            if after == partner:
                alike.append(partner)
                continue
            ops.append(put_partner(after))
            words = []
            if after.shown != partner.shown:
                words.append("drawn in the picture again" if after.shown else "hidden from the picture")
            if after.see_through != partner.see_through:
                words.append(
                    "shown through occluders" if after.see_through else "no longer shown through occluders"
                )
            if after.opacity != partner.opacity:
                words.append(f"opacity {partner.opacity:.2f} -> {after.opacity:.2f}")
            changes.append(f"{partner.label()}: {', '.join(words)}")
        if len(changes) > 3:
            changes = [f"{len(changes)} partners: " + changes[0].split(": ", 1)[1]]
        if len(alike) == 1:
            notes.append(f"{alike[0].label()} already looks that way")
        elif alike:
            notes.append(f"{cars_phrase([p.id for p in alike])} already look that way")
        return "; ".join(changes + notes) or "no change", patch(*ops, changes=changes, notes=notes)

    def render_partners(partner_id: str, renderer: str = "mesh", runtime: Any = None) -> tuple[str, dict]:
        scene = env.draft(runtime)
        panorama = require_panorama(env, runtime, scene)
        picked = targets(scene, partner_id)
        chosen = [p for p in picked if p.drawn_through]
        if not chosen and any(p.see_through for p in picked):
            raise InputError(f"partner {partner_id} is hidden from the picture; ask to show it again first")
        if not chosen:
            raise InputError(
                f"partner {partner_id} is not shown see-through; ask to see it through the buildings first"
            )
        try:
            _, outcomes = scene_layer(panorama, scene, env.bank(runtime), renderer)
        except InputError:
            raise
        except Exception as error:  # no OpenGL here, a broken driver: say so, keep the scene's settings
            detail = (str(error).strip().splitlines() or [""])[0][:120]
            note = (
                f"3D rendering failed on this machine ({type(error).__name__}: {detail}); "
                "partners are shown boxed"
            )
            ops = [put_partner(updated(p, rendered=False, render_note=note[:200])) for p in chosen]
            return note, patch(*ops, notes=[note])
        ops, lines, notes = [], [], []
        for partner in chosen:
            reason = outcomes.get(partner.id, "not drawn")
            ops.append(put_partner(updated(partner, rendered=reason is None, render_note=reason)))
            if reason is None:
                lines.append(f"rendered car {partner.id} see-through at opacity {partner.opacity:.2f}")
            else:
                lines.append(f"car {partner.id} could not be rendered: {reason}")
                notes.append(f"car {partner.id} could not be rendered ({reason}); it is shown boxed")
        return "; ".join(lines), patch(*ops, notes=notes)

    def make_video(fps: float | None = None, renderer: str = "mesh", runtime: Any = None) -> tuple[str, dict]:
        from chatstitch.rendering.video import find_sequence_file, tracked_ids, write_video

        scene = env.draft(runtime)
        panorama = require_panorama(env, runtime, scene)
        from pathlib import Path

        rig_folder = Path(scene.rig.path).parent
        try:
            sequence = find_sequence_file(rig_folder)
        except InputError:
            raise InputError(
                f"rig {scene.rig.id} has no time sequence (no sequence/sequence.json beside its rig.json), "
                "so there is nothing to make a video of"
            ) from None
        shown = [p for p in scene.partners if p.shown]
        if not shown:
            raise InputError(
                "every partner is hidden from the picture; show one again first ('show car N again')"
                if scene.partners
                else "there are no partners to show in a video; place or load some first"
            )
        # the video places partners by their GPS tracks over time: one placed by hand has none
        tracked = tracked_ids(sequence.parent)
        wanted = [p for p in shown if p.id in tracked]
        untracked = [p.id for p in shown if p.id not in tracked]
        if not wanted:
            raise InputError(
                f"the sequence has no GPS track for car(s) {', '.join(untracked)}, so none of the partners "
                "shown can move through the video; load the sequence's partners first"
            )
        left_out = (
            [f"car(s) {', '.join(untracked)} have no GPS track in the sequence and are left out of the video"]
            if untracked
            else []
        )
        moved = [p.id for p in wanted if p.source == "relative"]  # moved (or placed) by an offset from us
        if moved:
            left_out.append(
                f"car(s) {', '.join(moved)} follow their recorded GPS tracks in the video, not the place "
                "given in this session"
            )
        bank = env.bank(runtime)
        assets = {p.id: _asset_and_colour(bank, p, renderer) for p in wanted}
        no_model = [p for p in wanted if assets[p.id][0] is None]
        if no_model:  # a motorbike: the video draws 3D models only
            if len(no_model) == len(wanted):
                raise InputError(f"{no_model_words(no_model[0])}, so there is nothing to draw in a video")
            left_out += [
                f"{p.label()} has no 3D model in the asset bank and is left out of the video"
                for p in no_model
            ]
            wanted = [p for p in wanted if assets[p.id][0] is not None]
            assets = {p.id: assets[p.id] for p in wanted}
        store = env.store(runtime)
        out = store.keyed_path("videos", f"{scene.panorama_key[:16]}-{len(wanted)}-{scene.revision}", ".mp4")
        env.emit(runtime, AGENT, f"writing a video over {sequence}")
        report = guarded_render(
            lambda: write_video(
                sequence.parent,
                out,
                assets,
                panorama,
                fps=fps,
                progress=False,
                partners=[as_partner(p) for p in wanted],
                bank=bank,
                renderer=renderer,
            )
        )
        return report.summary(), patch(
            changes=[f"wrote a {report.frames}-frame video ({report.fps:g} fps)"],
            notes=(["; ".join(left_out)] if left_out else report.notes)[:1],
            video=report.out,
        )

    tools = [
        make_tool(
            set_render_style,
            "set_render_style",
            RenderStyleArgs,
            "Set how a partner is rendered: see-through (visible behind buildings) and opacity.",
        )
    ]
    if renderer_available():
        tools.append(
            make_tool(
                render_partners,
                "render_partners",
                RenderArgs,
                "Render see-through partners with their 3D asset at their true place on the panorama.",
            )
        )
    if video_available():
        tools.append(
            make_tool(make_video, "make_video", VideoArgs, "Make an MP4 video over the rig's time sequence.")
        )
    return tools

"""Relative Pose Measurement agent's tools: where partners are, in the ego frame and on the panorama.

A partner's GPS (or its offset from the ego) and heading go through ``tools.pose`` into the ego
frame; the centre of its box goes through ``Panorama.project`` to a pixel, which marks it.
Partners files come from the file registry (allow-list) by id.
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from chatstitch.errors import InputError
from chatstitch.graph.scene import PartnerState, Scene
from chatstitch.tools.agent_common import (
    SIZES_WITHOUT_A_MODEL_M,
    AgentArgs,
    Env,
    as_partner,
    cars_phrase,
    drawn_as_box,
    find_partner,
    focus_op,
    make_tool,
    no_model_words,
    normalise_id,
    patch,
    put_partner,
    remove_partner_op,
    require_panorama,
    targets,
    updated,
)
from chatstitch.tools.partners import load_partners
from chatstitch.tools.pose import (
    PartnerPosition,
    bearing_deg,
    degrees_apart,
    heading_to_ego_yaw,
    partner_to_ego,
    wrap_deg_180,
)

AGENT = "relative_pose"
GROUND_TRUTH_MATCH_M = 2.0
"""A partner is matched to a ground-truth car whose centre is this close (horizontally)."""
EGO_SIZE_M = (4.7, 1.9)
"""Our car's footprint (length, width) for the overlap check; the rig does not say it."""


Facing = Literal["ego", "away"]
"""Which way a partner faces, said by our car: ``ego`` towards it, ``away`` with its back to it."""

HEADING_FIELD = Field(
    default=None,
    ge=-360,
    le=720,
    description="degrees clockwise from north (read modulo 360)",
)
FACING_FIELD = Field(default=None, description="'ego': it faces our car; 'away': its back is to our car")


def _one_way(model: AgentArgs, names: tuple[str, ...], *, required: bool) -> None:
    """At most one (``required``: exactly one) of the orientation fields ``names`` is given."""
    given = [name for name in names if getattr(model, name) is not None]
    if len(given) > 1 or (required and not given):
        raise ValueError(f"give {'exactly' if required else 'at most'} one of {', '.join(names)}")


class PartnerRef(AgentArgs):
    partner_id: str = Field(min_length=1, max_length=40, description="partner id, e.g. '7'")


class PlaceGpsArgs(PartnerRef):
    lat: float = Field(ge=-90, le=90, description="latitude, degrees (WGS84)")
    lon: float = Field(ge=-180, le=180, description="longitude, degrees (WGS84)")
    heading_deg: float | None = HEADING_FIELD
    facing: Facing | None = FACING_FIELD
    alt: float | None = Field(default=None, ge=-500, le=9000, description="metres; None: the ego's altitude")
    category: str | None = Field(default=None, min_length=1, max_length=40, description="e.g. 'suv'")
    colour: str | None = Field(default=None, min_length=1, max_length=40, description="e.g. 'red'")

    @model_validator(mode="after")
    def _one_orientation(self) -> PlaceGpsArgs:
        _one_way(self, ("heading_deg", "facing"), required=False)
        return self


MAX_OFFSET_M = 1000.0
"""The farthest, in metres along each axis, that a partner is placed from our car or moved in one step."""


class PlaceRelativeArgs(PartnerRef):
    ahead_m: float | None = Field(
        default=None,
        ge=-MAX_OFFSET_M,
        le=MAX_OFFSET_M,
        description="metres in front of the ego (negative: behind)",
    )
    left_m: float | None = Field(
        default=None,
        ge=-MAX_OFFSET_M,
        le=MAX_OFFSET_M,
        description="metres to the ego's left (negative: right)",
    )
    yaw_deg: float | None = Field(
        default=None,
        ge=-360,
        le=360,
        description="CCW from the ego's heading; default: 0 for a new partner, unchanged for one that moves",
    )
    heading_deg: float | None = HEADING_FIELD
    facing: Facing | None = FACING_FIELD
    category: str | None = Field(default=None, min_length=1, max_length=40)
    colour: str | None = Field(default=None, min_length=1, max_length=40)

    @model_validator(mode="after")
    def _a_place(self) -> PlaceRelativeArgs:
        if self.ahead_m is None and self.left_m is None:
            raise ValueError(
                "give ahead_m or left_m (an axis not given: 0 for a new partner, kept for one that moves)"
            )
        _one_way(self, ("yaw_deg", "heading_deg", "facing"), required=False)
        return self


class MoveArgs(PartnerRef):
    ahead_m: float = Field(
        default=0.0,
        ge=-MAX_OFFSET_M,
        le=MAX_OFFSET_M,
        description="metres further ahead of where it is (negative: back)",
    )
    left_m: float = Field(
        default=0.0,
        ge=-MAX_OFFSET_M,
        le=MAX_OFFSET_M,
        description="metres further to the left (negative: right)",
    )
    closer_m: float = Field(
        default=0.0,
        ge=-MAX_OFFSET_M,
        le=MAX_OFFSET_M,
        description="then metres closer to the ego (negative: further away)",
    )

    @model_validator(mode="after")
    def _a_move(self) -> MoveArgs:
        if self.ahead_m == self.left_m == self.closer_m == 0:
            raise ValueError("give ahead_m, left_m or closer_m")
        return self


class TurnArgs(PartnerRef):
    by_deg: float | None = Field(
        default=None,
        ge=-360,
        le=360,
        description="degrees to turn it in place, clockwise seen from above (negative: anticlockwise)",
    )
    heading_deg: float | None = Field(
        default=None, ge=-360, le=720, description="or: the heading to turn it to, clockwise from north"
    )
    yaw_deg: float | None = Field(
        default=None, ge=-360, le=360, description="or: the yaw to turn it to, anticlockwise from our heading"
    )
    facing: Facing | None = Field(
        default=None, description="or: 'ego' to face our car, 'away' to turn its back"
    )
    towards: str | None = Field(
        default=None, min_length=1, max_length=40, description="or: the id of another partner to face"
    )
    same_as: str | None = Field(
        default=None,
        min_length=1,
        max_length=40,
        description="or: the id of another partner to turn the same way as",
    )

    @model_validator(mode="after")
    def _a_turn(self) -> TurnArgs:
        _one_way(self, ("by_deg", "heading_deg", "yaw_deg", "facing", "towards", "same_as"), required=True)
        if self.by_deg == 0:
            raise ValueError("give by_deg, not 0")
        return self


class LoadPartnersArgs(AgentArgs):
    file: str = Field(min_length=1, max_length=200, description="file registry id of a partners file")


class LocateArgs(AgentArgs):
    partner_id: str = Field(min_length=1, max_length=40, description="partner id, or 'all'")


@functools.lru_cache(maxsize=8)
def _ground_truth_cars(path: str) -> tuple[tuple[float, float, bool], ...]:
    data = json.loads(open(path, encoding="utf-8").read())
    return tuple(
        (float(c["centre_ego"][0]), float(c["centre_ego"][1]), bool(c.get("hidden_behind_building")))
        for c in data.get("cars", [])
        if "centre_ego" in c
    )


def hidden_truth(scene: Scene, xyz: tuple[float, float, float]) -> bool | None:
    """Whether the synthetic ground truth has a car hidden behind a building at this place."""
    if scene.rig is None or scene.rig.ground_truth is None:
        return None
    best = None
    for x, y, hidden in _ground_truth_cars(scene.rig.ground_truth):
        distance = math.hypot(x - xyz[0], y - xyz[1])
        if distance <= GROUND_TRUTH_MATCH_M and (best is None or distance < best[0]):
            best = (distance, hidden)
    return None if best is None else best[1]


def colour_fields(colour: str | None) -> dict:
    if colour is None:
        return {}
    from chatstitch.asset_bank.selection import parse_colour

    named, _ = parse_colour(colour)
    if named is None:
        raise InputError(f"{colour!r} is not a colour I know (try red, blue, white, silver or #rrggbb)")
    return {"color": named.name, "rgb": tuple(named.rgb)}


def typical_size(env: Env, runtime: Any, category: str) -> dict:
    """Length, width and height of the bank's asset for a category, else of
    :data:`SIZES_WITHOUT_A_MODEL_M` (the Partner defaults, a car's, if neither has it)."""
    from chatstitch.asset_bank import select_asset

    bank = env.bank(runtime)
    chosen = select_asset(bank, category).asset_id
    if chosen is None:
        size = SIZES_WITHOUT_A_MODEL_M.get(category)
        return {} if size is None else dict(zip(("length_m", "width_m", "height_m"), size, strict=True))
    entry = bank.get(chosen)
    return {"length_m": entry.length_m, "width_m": entry.width_m, "height_m": entry.height_m}


def locate(env: Env, runtime: Any, scene: Scene, partner: PartnerState) -> PartnerState:
    """Ego position, pixel, camera and visibility of a partner on the draft scene's panorama."""
    panorama = require_panorama(env, runtime, scene)
    ego = scene.ego
    x, y, z = partner_to_ego(ego, partner.position)
    box = as_partner(partner).box(ego)
    result = panorama.project(np.asarray([box.center], dtype=np.float64), snap_to_shown=True)
    visible = bool(result.visible[0])
    pixel = tuple(float(v) for v in result.pixels[0]) if visible else None
    camera = int(result.camera[0])
    return updated(
        partner,
        ego_xyz=(x, y, z),
        distance_m=round(math.hypot(x, y), 3),
        pixel=pixel,
        camera=panorama.names[camera] if visible and camera >= 0 else None,
        visible=visible,
        approximate=bool(result.approximate),
        marked=True,
        hidden=hidden_truth(scene, (x, y, z)),
    )


EDITABLE = {"position", "color", "asset", "opacity", "shown", "see_through", "category"}
"""What a user may have changed on a partner since it was loaded."""


def _ego_point(scene: Scene, partner: PartnerState) -> tuple[float, float, float]:
    return partner.ego_xyz or partner_to_ego(scene.ego, partner.position)


def _reach(length_m: float, width_m: float, yaw_deg: float) -> tuple[float, float]:
    """Half the extent of a turned footprint along the ego's x and y axes."""
    along, across = abs(math.cos(math.radians(yaw_deg))), abs(math.sin(math.radians(yaw_deg)))
    return (along * length_m + across * width_m) / 2, (across * length_m + along * width_m) / 2


def _overlaps(scene: Scene, partner: PartnerState) -> list[str]:
    """What a partner's footprint overlaps, our car's or another partner's (a likely typo): said.
    Footprints are compared by their extents along the ego's axes, each turned by its yaw."""
    box = as_partner(partner).box(scene.ego)
    reach = _reach(box.length_m, box.width_m, box.yaw_deg)
    x, y = box.center[0], box.center[1]
    near = []
    if abs(x) < reach[0] + EGO_SIZE_M[0] / 2 and abs(y) < reach[1] + EGO_SIZE_M[1] / 2:
        near.append("our car")
    for other in scene.partners:
        if other.id == partner.id:
            continue
        other_box = as_partner(other).box(scene.ego)
        other_reach = _reach(other_box.length_m, other_box.width_m, other_box.yaw_deg)
        dx, dy = abs(x - other_box.center[0]), abs(y - other_box.center[1])
        if dx < reach[0] + other_reach[0] and dy < reach[1] + other_reach[1]:
            near.append(other.label())
    if not near:
        return []
    return [f"{partner.label()} overlaps {' and '.join(near)} (check its place)"]


def orientation(
    scene: Scene,
    position: PartnerPosition,
    *,
    yaw_deg: float | None = None,
    heading_deg: float | None = None,
    facing: Facing | None = None,
) -> dict | None:
    """The orientation fields of a partner at ``position`` turned one of three ways (a yaw from our
    heading, a heading from north, or towards / away from our car); None when none is given."""
    if heading_deg is not None:
        return {"heading_deg": heading_deg % 360, "yaw_deg": None}
    if yaw_deg is not None:
        return {"yaw_deg": wrap_deg_180(yaw_deg), "heading_deg": None}
    if facing is None:
        return None
    x, y, _ = partner_to_ego(scene.ego, position)
    if math.hypot(x, y) < 0.5:
        raise InputError("it would stand where our car is: give it a heading instead of facing us")
    towards_ego = bearing_deg((x, y), (0.0, 0.0))
    return {"yaw_deg": wrap_deg_180(towards_ego + (180 if facing == "away" else 0)), "heading_deg": None}


def as_another(
    scene: Scene, partner: PartnerState, other: PartnerState, same_way: bool
) -> tuple[dict, str, float]:
    """(orientation fields, how it is said, degrees it turns) for ``partner`` turned to face
    ``other`` or, ``same_way``, as ``other`` faces (its heading from north, when it has one)."""
    if other.id == partner.id:
        raise InputError(f"car {partner.id} cannot be turned {'as' if same_way else 'towards'} itself")
    if same_way:
        fields = (
            {"heading_deg": other.heading_deg, "yaw_deg": None}
            if other.heading_deg is not None
            else {"yaw_deg": yaw_now(scene, other), "heading_deg": None}
        )
        yaw, how = yaw_now(scene, other), f"the same way as {other.label()}"
    else:
        (x, y, _), (ox, oy, _) = (partner_to_ego(scene.ego, p.position) for p in (partner, other))
        if math.hypot(ox - x, oy - y) < 0.5:
            raise InputError(
                f"car {partner.id} and car {other.id} stand at the same place: give a heading instead"
            )
        yaw = bearing_deg((x, y), (ox, oy))
        fields, how = {"yaw_deg": wrap_deg_180(yaw), "heading_deg": None}, f"to face {other.label()}"
    return fields, how, degrees_apart(yaw_now(scene, partner), yaw)


FACING_WORDS = {"ego": "us", "away": "away from us"}
FACING_TOLERANCE_DEG = 30.0
"""A partner whose yaw is within this of pointing at our car (or straight away) faces us (away):
the answers say so, and turning it to face that way leaves it as it is."""


def yaw_now(scene: Scene, partner: PartnerState) -> float:
    """The partner's yaw in the ego frame (degrees, counter-clockwise from our heading)."""
    if partner.yaw_deg is not None:
        return partner.yaw_deg
    if partner.heading_deg is not None:
        return heading_to_ego_yaw(scene.ego.heading_deg, partner.heading_deg)
    return 0.0  # a partner given no orientation faces the way we do


def _way(
    yaw_deg: float | None = None, heading_deg: float | None = None, facing: Facing | None = None
) -> tuple[str, str] | None:
    """('heading', '90 degrees') or ('face', 'us' / 'the same way as us' / '30 degrees to our left'):
    an orientation as said; None when none is given."""
    if heading_deg is not None:
        return "heading", f"{heading_deg % 360:g} degrees"
    if facing is not None:
        return "face", FACING_WORDS[facing]
    if yaw_deg is None:
        return None
    yaw = wrap_deg_180(yaw_deg)
    if yaw == 0:
        return "face", "the same way as us"
    if abs(yaw) == 180:
        return "face", "the opposite way to us"
    return "face", f"{abs(yaw):g} degrees to our {'left' if yaw > 0 else 'right'}"


def facing_words(heading_deg: float | None, yaw_deg: float | None) -> str:
    """'faces 75 degrees from north, clockwise' / 'faces 30 degrees to the left of our heading' /
    'faces the way we do': a partner's orientation now, from north when it has a heading."""
    if heading_deg is not None:
        return f"faces {heading_deg % 360:.0f} degrees from north, clockwise"
    yaw = wrap_deg_180(yaw_deg or 0.0)
    if abs(yaw) < 0.5:
        return "faces the way we do"
    if abs(yaw) > 179.5:
        return "faces the opposite way to us"
    return f"faces {abs(yaw):.0f} degrees to the {'left' if yaw > 0 else 'right'} of our heading"


def _placed_facing_words(**turned: Any) -> str:
    """', heading 90 degrees' / ', facing us' / '': the orientation a placement was given."""
    way = _way(**turned)
    if way is None:
        return ""
    return f", heading {way[1]}" if way[0] == "heading" else f", facing {way[1]}"


def _where(partner: PartnerState) -> str:
    if partner.pixel is None:
        return "its centre in no camera's view"
    return f"at pixel ({partner.pixel[0]:.0f}, {partner.pixel[1]:.0f}) in camera {partner.camera}"


def make_tools(env: Env) -> list:
    def _place(runtime: Any, ident: str, position: dict, category, colour, source: str, **turned: Any):
        """``turned``: :func:`orientation`'s keywords; none given, a partner that moves keeps its
        own orientation and a new one faces the ego's way."""
        scene = env.draft(runtime)
        require_panorama(env, runtime, scene)
        existing = scene.partner(ident)
        parsed = PartnerPosition.parse(position)
        oriented = orientation(scene, parsed, **turned)
        if oriented is None:
            oriented = {} if existing is not None else {"yaw_deg": 0.0, "heading_deg": None}
        fields: dict[str, Any] = {"position": parsed, **oriented, **colour_fields(colour)}
        if category:
            fields["category"] = category.strip().lower()
        if existing is None:
            base = {
                "id": ident,
                "source": source,
                **typical_size(env, runtime, fields.get("category", "car")),
            }
            partner = PartnerState.model_validate({**base, **fields})
        else:
            if fields.get("category", existing.category) != existing.category:  # a bus now: a bus's size
                fields.update(typical_size(env, runtime, fields["category"]))
            partner = updated(existing, source=source, **fields)
        partner = locate(env, runtime, scene, partner)
        verb = "placed" if existing is None else "moved"
        unmodelled = existing is None and drawn_as_box(env.bank(runtime), partner)
        summary = f"{verb} partner {ident} {partner.distance_m:.1f} m from the ego, {_where(partner)}"
        return summary, patch(
            put_partner(partner),
            focus_op(ident),
            notes=_overlaps(scene, partner),
            changes=[
                f"{verb} and marked {partner.label()} {partner.distance_m:.0f} m away"
                f"{_placed_facing_words(**turned)}, "
                f"{_where(partner)}"
                # said in the change: a turn's answer says one of its notes, and an overlap may come first
                + (f" (drawn as its box: {no_model_words(partner)})" if unmodelled else "")
            ],
        )

    def place_partner_gps(
        partner_id: str,
        lat: float,
        lon: float,
        heading_deg: float | None = None,
        facing: Facing | None = None,
        alt: float | None = None,
        category: str | None = None,
        colour: str | None = None,
        runtime: Any = None,
    ) -> tuple[str, dict]:
        gps = {"lat": lat, "lon": lon, **({} if alt is None else {"alt": alt})}
        # no heading given: a partner placed again keeps its own (as one placed by an offset does)
        return _place(
            runtime,
            normalise_id(partner_id),
            {"gps": gps},
            category,
            colour,
            "user",
            heading_deg=heading_deg,
            facing=facing,
        )

    def place_partner_relative(
        partner_id: str,
        ahead_m: float | None = None,
        left_m: float | None = None,
        yaw_deg: float | None = None,
        heading_deg: float | None = None,
        facing: Facing | None = None,
        category: str | None = None,
        colour: str | None = None,
        runtime: Any = None,
    ) -> tuple[str, dict]:
        ident = normalise_id(partner_id)
        scene = env.draft(runtime)
        existing = scene.partner(ident)
        now = (0.0, 0.0, 0.0) if existing is None else _ego_point(scene, existing)
        ahead, left = (now[0] if ahead_m is None else ahead_m), (now[1] if left_m is None else left_m)
        position = {"ego": [ahead, left, 0.0]}
        return _place(
            runtime,
            ident,
            position,
            category,
            colour,
            "relative",
            yaw_deg=yaw_deg,
            heading_deg=heading_deg,
            facing=facing,
        )

    def move_partner(
        partner_id: str, ahead_m: float = 0.0, left_m: float = 0.0, closer_m: float = 0.0, runtime: Any = None
    ) -> tuple[str, dict]:
        """By an offset from where the partner is now (the ego's axes), then along the line to the
        ego; it keeps its orientation."""
        scene = env.draft(runtime)
        partner = find_partner(scene, partner_id)
        x, y, z = _ego_point(scene, partner)
        x, y = x + ahead_m, y + left_m
        distance = math.hypot(x, y)
        if closer_m >= distance:
            raise InputError(
                f"car {partner.id} is {distance:.0f} m away; it cannot come {closer_m:g} m closer"
            )
        scale = (distance - closer_m) / distance if distance > 0 else 1.0
        return _place(runtime, partner.id, {"ego": [x * scale, y * scale, z]}, None, None, "relative")

    def turn_partner(
        partner_id: str,
        by_deg: float | None = None,
        heading_deg: float | None = None,
        yaw_deg: float | None = None,
        facing: Facing | None = None,
        towards: str | None = None,
        same_as: str | None = None,
        runtime: Any = None,
    ) -> tuple[str, dict]:
        """In place, about its own centre: by degrees (a heading from north turns with it, or its
        ego-frame yaw), or to a heading or a yaw, towards / away from our car, towards another
        partner or the same way as another."""
        scene = env.draft(runtime)
        partner = find_partner(scene, partner_id)
        if towards is not None or same_as is not None:
            fields, how, off = as_another(
                scene, partner, find_partner(scene, towards or same_as), towards is None
            )
            if off <= (FACING_TOLERANCE_DEG if towards is not None else 0.5):
                said = f"{partner.label()} already faces {how.removeprefix('to face ')}"
                return f"partner {partner.id} already turned {how}", patch(
                    focus_op(partner.id), notes=[f"{said} (within {off:.0f} degrees); it was not turned"]
                )
        elif by_deg is None:
            aim = {"heading_deg": heading_deg, "yaw_deg": yaw_deg, "facing": facing}
            fields = orientation(scene, partner.position, **aim)
            kind, words = _way(**aim)
            how = f"to {kind} {words}"
            off = degrees_apart(yaw_now(scene, partner), fields["yaw_deg"]) if facing else 180.0
            if off <= FACING_TOLERANCE_DEG:  # it does already: a turn would put it across its road
                said = (
                    f"{partner.label()} already faces {words} (within {off:.0f} degrees); it was not turned"
                )
                return f"partner {partner.id} already faces {words}", patch(
                    focus_op(partner.id), notes=[said]
                )
        else:
            if partner.heading_deg is not None:
                fields = {"heading_deg": (partner.heading_deg + by_deg) % 360, "yaw_deg": None}
            else:  # the yaw is counter-clockwise
                fields = {"yaw_deg": wrap_deg_180((partner.yaw_deg or 0.0) - by_deg), "heading_deg": None}
            how = f"{abs(by_deg):g} degrees {'clockwise' if by_deg > 0 else 'anticlockwise'}"
        turned = locate(env, runtime, scene, updated(partner, **fields))
        return f"turned partner {turned.id} {how}", patch(
            put_partner(turned), focus_op(turned.id), changes=[f"turned {turned.label()} {how}"]
        )

    def load_partners_file(file: str, runtime: Any = None) -> tuple[str, dict]:
        ctx = env.context(runtime)
        entry = ctx.files.get(file, "partners")
        scene = env.draft(runtime)
        require_panorama(env, runtime, scene)
        ops, seen = [], []
        for item in load_partners(entry.path):
            state = PartnerState(
                id=str(item.id),
                category=item.category,
                position=item.position,
                heading_deg=item.heading_deg,
                yaw_deg=item.yaw_deg,
                length_m=item.length_m,
                width_m=item.width_m,
                height_m=item.height_m,
                source=entry.id,
                **colour_fields(item.colour),
            )
            located = locate(env, runtime, scene, state)
            ops.append(put_partner(located))
            seen.append(located)
        visible = sum(p.visible for p in seen)
        behind = sum(bool(p.visible and p.hidden) for p in seen)
        in_view = f"{visible} in view" + (f", {behind} of them behind a building" if behind else "")
        ids = ", ".join(p.id for p in seen)
        replaced = [  # loading again puts back what the file says: say so, not silently
            p.id
            for p in seen
            if (old := scene.partner(p.id)) is not None
            and old.model_dump(include=EDITABLE) != p.model_dump(include=EDITABLE)
        ]
        notes = []
        if replaced:
            verb = "is" if len(replaced) == 1 else "are"
            notes.append(
                f"{cars_phrase(replaced)} {verb} as the file says again ('undo' brings back your changes)"
            )
        return f"loaded {len(seen)} partners ({ids}) from {entry.id}; {visible} in view", patch(
            *ops,
            focus_op(None),
            changes=[f"loaded {len(seen)} partners from {entry.id} ({in_view})"],
            notes=notes,
        )

    def remove_partner(partner_id: str, runtime: Any = None) -> tuple[str, dict]:
        scene = env.draft(runtime)
        partner = find_partner(scene, partner_id)
        return f"removed partner {partner.id}", patch(
            remove_partner_op(partner.id), changes=[f"removed {partner.label()}"]
        )

    def locate_partner(partner_id: str, runtime: Any = None) -> tuple[str, dict]:
        scene = env.draft(runtime)
        moved = [locate(env, runtime, scene, p) for p in targets(scene, partner_id)]
        text = "; ".join(f"partner {p.id} {_where(p)}" for p in moved)
        return f"re-measured {text}", patch(*[put_partner(p) for p in moved])

    return [
        make_tool(
            place_partner_gps,
            "place_partner_gps",
            PlaceGpsArgs,
            "Place (or move) a partner from its GPS position and heading, and mark it on the panorama.",
        ),
        make_tool(
            place_partner_relative,
            "place_partner_relative",
            PlaceRelativeArgs,
            "Place (or move) a partner by its offset from the ego (metres ahead, metres to the left).",
        ),
        make_tool(
            move_partner,
            "move_partner",
            MoveArgs,
            "Move a partner by metres ahead and to the left of where it is now (it keeps its heading).",
        ),
        make_tool(
            turn_partner,
            "turn_partner",
            TurnArgs,
            "Turn a partner in place: by degrees clockwise seen from above (negative: anticlockwise), "
            "or to a heading from north, or to face our car (or turn its back to it).",
        ),
        make_tool(
            load_partners_file,
            "load_partners_file",
            LoadPartnersArgs,
            "Load the partners of an allow-listed partners file and mark them all.",
        ),
        make_tool(remove_partner, "remove_partner", PartnerRef, "Remove a partner from the scene."),
        make_tool(
            locate_partner,
            "locate_partner",
            LocateArgs,
            "Re-measure where an existing partner (or 'all') appears on the current panorama.",
        ),
    ]

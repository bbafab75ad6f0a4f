"""3D Asset Management agent's tools: pick a partner's model from the asset bank, change its colour."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from chatstitch.errors import InputError
from chatstitch.graph.scene import Scene
from chatstitch.tools.agent_common import (
    AgentArgs,
    Env,
    drawn_as_box,
    focus_op,
    make_tool,
    no_model_words,
    patch,
    put_partner,
    targets,
    updated,
)
from chatstitch.tools.agent_pose import colour_fields

AGENT = "asset_management"


class ChooseAssetArgs(AgentArgs):
    partner_id: str = Field(min_length=1, max_length=40, description="partner id")
    description: str = Field(
        min_length=1, max_length=200, description="what the model should be, e.g. 'red SUV', 'milk truck'"
    )
    asset_id: str | None = Field(default=None, max_length=60, description="an exact asset id, if known")


class ColourArgs(AgentArgs):
    partner_id: str = Field(min_length=1, max_length=40, description="partner id, or 'all'")
    colour: str = Field(min_length=1, max_length=40, description="a colour name or #rrggbb")


def make_tools(env: Env) -> list:
    def choose_asset(
        partner_id: str, description: str, asset_id: str | None = None, runtime: Any = None
    ) -> tuple[str, dict]:
        from chatstitch.asset_bank import select_asset, validate_asset_id

        bank = env.bank(runtime)
        scene = env.draft(runtime)
        (partner,) = targets(scene, partner_id)
        selection = select_asset(bank, description)
        chosen = validate_asset_id(bank, asset_id) if asset_id else selection.asset_id
        if chosen is None:
            if drawn_as_box(bank, partner):  # "a blue motorbike": placed and boxed, drawn as its box
                committed = (getattr(runtime, "state", None) or {}).get("scene")
                placed_now = isinstance(committed, Scene) and committed.partner(partner.id) is None
                said = (
                    []
                    if placed_now
                    else [f"{no_model_words(partner)}: {partner.label()} is drawn as its box"]
                )
                return f"partner {partner.id}: no asset", patch(focus_op(partner.id), notes=said)
            raise InputError(selection.reason)
        entry = bank.get(chosen)
        fields: dict[str, Any] = {"asset": chosen, "asset_reason": selection.reason if not asset_id else None}
        if partner.category in ("", "car"):  # the model says what a partner of no known kind is
            fields["category"] = entry.category  # (a reported kind stays: the model only draws it)
        notes = []
        if selection.colour is not None:
            fields.update(color=selection.colour.name, rgb=tuple(selection.colour.rgb))
            if selection.colour_applies is False:
                notes.append(f"the {chosen} model cannot be repainted; it keeps its own colours")
        new = updated(partner, **fields)
        summary = f"partner {partner.id}: asset {chosen} ({selection.reason})"
        if new == partner:  # say so, rather than report a change that did not happen
            return summary, patch(
                focus_op(partner.id), notes=[f"{partner.label()} already uses the {entry.name} model", *notes]
            )
        change = f"{partner.label()} now uses the {entry.name} model"
        return summary, patch(put_partner(new), focus_op(partner.id), changes=[change], notes=notes)

    def set_colour(partner_id: str, colour: str, runtime: Any = None) -> tuple[str, dict]:
        scene = env.draft(runtime)
        fields = colour_fields(colour)
        ops, changes, notes = [], [], []
        chosen = targets(scene, partner_id)
        for partner in chosen:
            entry = env.bank(runtime).get(partner.asset) if partner.asset is not None else None
            new = updated(partner, **fields)
            if new == partner:
                notes.append(f"car {partner.id} is already {fields['color']}")
                continue
            ops.append(put_partner(new))
            if entry is not None and not entry.recolourable:  # say so in the change itself, not after it
                changes.append(
                    f"car {partner.id} is noted as {fields['color']}, but its {entry.name} model cannot be "
                    "repainted and keeps its own colours"
                )
            else:
                changes.append(f"car {partner.id} is now {fields['color']}")
        focus = [focus_op(chosen[0].id)] if len(chosen) == 1 else []
        return "; ".join(changes + notes), patch(*ops, *focus, changes=changes, notes=notes)

    return [
        make_tool(
            choose_asset,
            "choose_asset",
            ChooseAssetArgs,
            "Choose the 3D model of a partner from the asset bank by a description (and its colour).",
        ),
        make_tool(set_colour, "set_colour", ColourArgs, "Change the colour of a partner's 3D model."),
    ]

"""What every agent's tools share: the argument base class, the environment, scene patches.

A tool never edits the state. It reads the turn's draft scene (``runtime.state['draft']``),
computes, and returns ``(summary, patch)``: ``summary`` is the text its agent's LLM reads back,
``patch`` a list of operations on the scene that the graph (``Agents.apply``, in the agent's step)
merges into the draft (see :func:`apply_patch`). A tool that cannot do its job raises
``InputError`` with one line saying why; the ToolNode turns that into an error ToolMessage the LLM
may react to.
"""

from __future__ import annotations

import functools
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Annotated, Any

from langchain_core.runnables import RunnableConfig
from langchain_core.tools import InjectedToolArg, StructuredTool
from langchain_core.tools.base import FILTERED_ARGS
from pydantic import BaseModel, ConfigDict

from chatstitch.errors import InputError
from chatstitch.graph.context import Context
from chatstitch.graph.scene import PartnerState, RigRef, Scene
from chatstitch.graph.store import ArtifactStore

_BANKS: dict[str, Any] = {}


class AgentArgs(BaseModel):
    """Base of every tool's argument schema: unknown fields and NaN/inf are refused."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, arbitrary_types_allowed=True)

    runtime: Annotated[Any, InjectedToolArg] = None  # the ToolRuntime, injected by the ToolNode


@dataclass
class Env:
    """Where tools find their context, artifact store, asset bank and progress stream."""

    default: Context
    _stores: dict[str, ArtifactStore] = field(default_factory=dict)

    def context(self, runtime: Any) -> Context:
        ctx = getattr(runtime, "context", None)
        return ctx if isinstance(ctx, Context) else self.default

    def store(self, runtime: Any) -> ArtifactStore:
        root = str(self.context(runtime).artifact_dir)
        if root not in self._stores:
            self._stores[root] = ArtifactStore(root)
        return self._stores[root]

    def bank(self, runtime: Any):
        ctx = self.context(runtime)
        if ctx.bank is not None:
            return ctx.bank
        if "default" not in _BANKS:
            from chatstitch.asset_bank import AssetBank

            _BANKS["default"] = AssetBank.default()
        return _BANKS["default"]

    def draft(self, runtime: Any) -> Scene:
        state = getattr(runtime, "state", None) or {}
        scene = state.get("draft") or state.get("scene")
        return scene if isinstance(scene, Scene) else Scene()

    def emit(self, runtime: Any, agent: str, message: str, **extra: Any) -> None:
        writer = getattr(runtime, "stream_writer", None)
        if writer is not None:
            writer({"agent": agent, "message": message, **extra})


class AgentTool(StructuredTool):
    """A ``StructuredTool`` that does once what langchain works out again on every call.

    For each call langchain re-reads the type hints of the argument schema (to leave the injected
    ``runtime`` out of the callback inputs) and of ``_run`` (a string annotation, compiled again
    each time, to find a ``RunnableConfig`` parameter). Both are fixed when the tool is made, so
    here they are computed once (a ToolNode call of ``choose_asset``: 0.63 -> 0.52 ms). Our tool
    functions take neither ``config`` nor ``callbacks``, so ``_run`` just calls them.
    """

    @functools.cached_property
    def _hidden_keys(self) -> frozenset[str]:
        probe = dict.fromkeys([*self.args_schema.model_fields, "runtime", *FILTERED_ARGS])
        return frozenset(probe) - frozenset(super()._filter_injected_args(probe))

    def _filter_injected_args(self, tool_input: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in tool_input.items() if k not in self._hidden_keys}

    def _run(self, *args: Any, config: RunnableConfig, run_manager: Any = None, **kwargs: Any) -> Any:
        return self.func(*args, **kwargs)


AgentTool._run.__annotations__ = typing.get_type_hints(AgentTool._run)


def make_tool(
    func: Callable[..., tuple[str, dict]], name: str, schema: type[AgentArgs], description: str
) -> AgentTool:
    # langchain reads the function's type hints on every call; with postponed annotations
    # (``from __future__ import annotations``) that compiles each one again: resolve them once
    func.__annotations__ = typing.get_type_hints(func, include_extras=True)
    return AgentTool.from_function(
        func, name=name, description=description, args_schema=schema, response_format="content_and_artifact"
    )


def patch(
    *ops: dict, changes: list[str] | None = None, notes: list[str] | None = None, **artifacts: str
) -> dict:
    return {"ops": list(ops), "changes": changes or [], "notes": notes or [], "artifacts": artifacts}


def put_partner(partner: PartnerState) -> dict:
    return {"op": "put_partner", "partner": partner.model_dump(mode="json")}


def remove_partner_op(partner_id: str) -> dict:
    return {"op": "remove_partner", "id": partner_id}


def focus_op(partner_id: str | None) -> dict:
    return {"op": "focus", "id": partner_id}


def set_rig_op(rig: RigRef, panorama_key: str, method: str, ego: dict | None) -> dict:
    return {
        "op": "set_rig",
        "rig": rig.model_dump(),
        "panorama_key": panorama_key,
        "method": method,
        "ego": ego,
    }


def apply_patch(scene: Scene, ops: list[dict]) -> Scene:
    """The scene after the operations (a new object; ``scene`` is not changed)."""
    partners = list(scene.partners)
    update: dict[str, Any] = {}
    for op in ops:
        kind = op["op"]
        if kind == "put_partner":
            new = PartnerState.model_validate(op["partner"])
            index = next((i for i, p in enumerate(partners) if p.id == new.id), None)
            if index is None:
                partners.append(new)
            else:
                partners[index] = new
        elif kind == "remove_partner":
            partners = [p for p in partners if p.id != op["id"]]
            if (update.get("focus", scene.focus)) == op["id"]:
                update["focus"] = None
        elif kind == "focus":
            update["focus"] = op["id"]
        elif kind == "set_rig":
            update.update(
                rig=RigRef.model_validate(op["rig"]),
                panorama_key=op["panorama_key"],
                method=op["method"],
                ego=op["ego"],
            )
        else:  # pragma: no cover - a programming error, not a user one
            raise ValueError(f"unknown scene operation {kind!r}")
    data = scene.model_dump()
    data.update({k: (v.model_dump() if isinstance(v, BaseModel) else v) for k, v in update.items()})
    data["partners"] = [p.model_dump() for p in partners]
    return Scene.model_validate(data)


# ---------------------------------------------------------------------- shared partner helpers


def cars_phrase(ids: list[str]) -> str:
    """'car 3', 'cars 1, 2 and 4'."""
    if len(ids) == 1:
        return f"car {ids[0]}"
    return "cars " + ", ".join(ids[:-1]) + f" and {ids[-1]}"


def normalise_id(partner_id: object) -> str:
    text = str(partner_id).strip().lstrip("#")
    for prefix in ("car ", "partner ", "vehicle "):
        if text.lower().startswith(prefix):
            text = text[len(prefix) :].strip()
    if not text:
        raise InputError("partner id is empty")
    return text


def find_partner(scene: Scene, partner_id: object) -> PartnerState:
    ident = normalise_id(partner_id)
    partner = scene.partner(ident)
    if partner is None:
        known = ", ".join(scene.partner_ids()) or "none yet"
        raise InputError(f"there is no partner {ident} in the scene (partners: {known})")
    return partner


def targets(scene: Scene, partner_id: object) -> list[PartnerState]:
    """``'all'`` -> every partner; otherwise the one partner (InputError if unknown)."""
    if str(partner_id).strip().lower() in ("all", "*", "every", "everyone"):
        if not scene.partners:
            raise InputError("there are no partners in the scene yet")
        return list(scene.partners)
    return [find_partner(scene, partner_id)]


def require_panorama(env: Env, runtime: Any, scene: Scene):
    """The stitched panorama of the draft scene, or an InputError asking to stitch first."""
    if scene.panorama_key is None:
        raise InputError(
            "there is no surround view yet: stitch one first (e.g. 'stitch the surround view from the "
            "sample street')"
        )
    return env.store(runtime).load_panorama(scene.panorama_key)


def as_partner(state: PartnerState):
    """The :class:`chatstitch.tools.partners.Partner` for a scene partner."""
    from chatstitch.tools.partners import Partner

    ident: int | str = int(state.id) if state.id.isdigit() else state.id
    return Partner(
        id=ident,
        category=state.category,
        position=state.position,
        heading_deg=state.heading_deg,
        yaw_deg=state.yaw_deg,
        length_m=state.length_m,
        width_m=state.width_m,
        height_m=state.height_m,
        colour=state.color,
    )


def updated(partner: PartnerState, **fields: Any) -> PartnerState:
    """A validated copy of ``partner`` with ``fields`` changed."""
    data = partner.model_dump()
    data.update(fields)
    return PartnerState.model_validate(data)


SIZES_WITHOUT_A_MODEL_M = {
    "motorbike": (2.2, 0.8, 1.4),
    "scooter": (1.8, 0.7, 1.2),
    "bicycle": (1.8, 0.6, 1.1),
}
"""Two-wheelers, which the bundled bank has no 3D model for: their typical length, width and height
(m), so that their box is not a car's, and they are drawn as that box rather than as some car."""


def model_for(bank, partner: PartnerState) -> str | None:
    """The asset a partner is drawn with: its chosen one, else the bank's best for its kind, else the
    sedan (any other kind is drawn as a car); None for a two-wheeler the bank has no model for,
    which is drawn as its box."""
    from chatstitch.asset_bank import select_asset

    if partner.asset is not None:
        return partner.asset
    found = select_asset(bank, partner.category).asset_id
    if found is not None:
        return found
    return None if partner.category in SIZES_WITHOUT_A_MODEL_M else "sedan"


def drawn_as_box(bank, partner: PartnerState) -> bool:
    """Whether ``partner`` has no 3D model (a two-wheeler the bank lacks); decided by its kind first,
    so a car costs no asset selection."""
    return partner.category in SIZES_WITHOUT_A_MODEL_M and model_for(bank, partner) is None


def no_model_words(partner: PartnerState) -> str:
    return f"the asset bank has no 3D model for a {partner.category}"

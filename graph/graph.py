"""``build_graph()``: the ChatStitch multi-agent graph (LangGraph), with its checkpointer wiring.

::

    START -> task_manager --(plan)--> <specialist> --(next sub-task)--> <specialist> ...
                 |  ^   |                 |  ^  (its model's tool calls run through its ToolNode
                 |  |   |                 |  |   and are applied, all in the agent's one step)
                 |  |   |                 +--+ (a tool error: back to its model once)
                 |  +--- clarify <-(ask)  |
                 |      +--(empty plan)--> compose (and answer) --> END  <--(plan done)
                 +--(undo/redo, errors)--> history / respond --> END

A specialist's step is its model's answer, its tool calls (through the agent's ``ToolNode``) and
their application (``Agents.apply``), and composing ends with the answer: every graph step costs
LangGraph's bookkeeping, and a turn with three sub-tasks takes 5 steps instead of 12.

``build_graph("rules")`` runs offline with :class:`chatstitch.graph.rules_model.RulesChatModel`;
any ``init_chat_model`` string (``"openai:gpt-4.1-mini"``, ``"anthropic:claude-sonnet-4-5"``, ...)
selects a real LLM, for every agent or per agent (``model={"task_management": "...", "*":
"rules"}``). Provider packages are imported only when such a model is chosen.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from langchain_core.language_models import BaseChatModel
from langgraph.graph import END, START, StateGraph

from chatstitch.errors import InputError
from chatstitch.graph.context import Context
from chatstitch.graph.nodes import Agents, tool_error_text
from chatstitch.graph.routing import route_after_apply, route_after_planning
from chatstitch.graph.run_input import checked
from chatstitch.graph.state import AGENTS, ALL_AGENTS, InputState, OutputState, State
from chatstitch.graph.tool_node import SerialToolNode
from chatstitch.tools import (
    agent_assets,
    agent_perspective,
    agent_pose,
    agent_render,
    agent_stitching,
    agent_view,
)
from chatstitch.tools.agent_common import Env

TOOL_MODULES = {
    "background_stitching": agent_stitching,
    "relative_pose": agent_pose,
    "perspective": agent_perspective,
    "asset_management": agent_assets,
    "view_change": agent_view,
    "foreground_rendering": agent_render,
}


RETRYING_PROVIDERS = frozenset({"openai", "azure_openai", "anthropic"})
"""Providers whose langchain client takes ``timeout=`` and ``max_retries=``. The graph makes their
clients with its deadline as the timeout and no retries, and retries transient errors itself
within the deadline (``nodes.invoke_with_retries``): a call it gave up on stops instead of trying
again in the background. Other providers keep their clients' own timeout and retries."""


def owns_retries(name: str) -> bool:
    """Whether the graph makes model ``name``'s client without retries, and retries it itself."""
    return ":" in name and name.split(":", 1)[0] in RETRYING_PROVIDERS


def init_model(name: str, timeout_s: float | None = None) -> BaseChatModel:
    """A chat model from a name: ``"rules"`` or any ``init_chat_model`` string (needs ``langchain``);
    ``timeout_s``: the graph's deadline for one call, which a retrying provider's client gets."""
    if name == "rules":
        from chatstitch.graph.rules_model import RulesChatModel

        return RulesChatModel()
    try:
        from langchain.chat_models import init_chat_model
    except ImportError:
        raise InputError(
            f"model {name!r} needs the 'langchain' package and its provider package "
            "(pip install 'chatstitch[llm]' langchain-openai, or your provider's package); "
            "or use --model rules (offline)"
        ) from None
    options = {"timeout": timeout_s, "max_retries": 0} if timeout_s is not None and owns_retries(name) else {}
    try:
        return init_chat_model(name, **options)
    except Exception as error:  # an unknown provider, a missing package or API key: one line
        lines = str(error).strip().splitlines() or [type(error).__name__]
        raise InputError(f"model {name!r}: {lines[0]}") from None


def session_types() -> list[type]:
    """Every class the graph's state holds, for the checkpoint serializer's msgpack allowlist."""
    from chatstitch.graph import scene, state
    from chatstitch.tools.pose import GeoPose, GpsPoint, PartnerPosition

    return [
        scene.Scene,
        scene.RigRef,
        scene.ViewState,
        scene.PartnerState,
        state.Task,
        state.CallRecord,
        state.TurnReport,
        state.History,
        state.Clarify,
        GeoPose,
        GpsPoint,
        PartnerPosition,
    ]


def session_serde():
    """A strict checkpoint serializer: LangGraph's safe types plus the state's own classes only."""
    from langgraph.checkpoint.serde.jsonplus import JsonPlusSerializer

    return JsonPlusSerializer(allowed_msgpack_modules=session_types())


def with_session_serde(checkpointer: Any) -> Any:
    """The checkpointer, serializing with :func:`session_serde` (a shallow clone; same storage)."""
    from langgraph.checkpoint.serde.jsonplus import JsonPlusSerializer

    if checkpointer is None or not isinstance(getattr(checkpointer, "serde", None), JsonPlusSerializer):
        return checkpointer
    clone = copy.copy(checkpointer)
    clone.serde = session_serde()
    return clone


def sqlite_checkpointer(path: str | Path):
    """A SQLite session store on disk (``langgraph-checkpoint-sqlite``), created if missing."""
    import sqlite3

    try:
        from langgraph.checkpoint.sqlite import SqliteSaver
    except ImportError:
        raise InputError(
            "sessions on disk need langgraph-checkpoint-sqlite (pip install langgraph-checkpoint-sqlite)"
        ) from None
    path = Path(path).expanduser()
    connection = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        connection = sqlite3.connect(str(path), check_same_thread=False)
        saver = SqliteSaver(connection, serde=session_serde())
        saver.setup()
    except (OSError, sqlite3.Error) as error:  # a folder, another kind of file, a place we cannot write
        if connection is not None:
            connection.close()
        raise InputError(f"{path}: cannot keep sessions there ({type(error).__name__}: {error})") from None
    return saver


def _models(model: Any, context: Context) -> tuple[Context, dict[str, BaseChatModel]]:
    """Split ``model`` (a name, a model, or a per-agent mapping) into context names and instances."""
    instances: dict[str, BaseChatModel] = {}
    names: dict[str, str] = dict(context.models)
    default = context.model
    items = model.items() if isinstance(model, Mapping) else [("*", model)]
    for agent, value in items:
        if agent != "*" and agent not in ALL_AGENTS:
            raise InputError(f"unknown agent {agent!r} in model=; agents: {', '.join(ALL_AGENTS)}")
        if isinstance(value, BaseChatModel):
            instances[agent] = value
        elif isinstance(value, str):
            if agent == "*":
                default = value
            else:
                names[agent] = value
        elif value is not None:
            raise InputError(
                f"model for {agent}: give a model name or a chat model, not {type(value).__name__}"
            )
    return replace(context, model=default, models=names), instances


def build_graph(
    model: str | BaseChatModel | Mapping[str, str | BaseChatModel] = "rules",
    checkpointer: Any = "memory",
    context: Context | None = None,
    *,
    artifact_dir: str | Path | None = None,
    files: list[str | Path] | None = None,
    durability: str = "exit",
):
    """The compiled ChatStitch graph.

    ``model``: ``"rules"`` (offline default), an ``init_chat_model`` string, a chat model object,
    or a mapping agent -> either (``"*"`` for the rest). ``checkpointer``: a LangGraph saver
    (``SqliteSaver`` for sessions on disk); the default ``"memory"`` keeps each thread in this
    process (``InMemorySaver``); ``None`` compiles without one, for a host that brings its own
    (LangGraph Server), and then there is no multi-turn memory and no undo.
    ``context``: the default :class:`Context` (a run may pass its own with ``context=``);
    ``artifact_dir`` / ``files`` are shortcuts for its artifact folder and extra allow-listed files.
    ``durability``: when LangGraph writes checkpoints; ``"exit"`` (default) writes one per turn
    (and one at each interrupt), which is all undo/redo and restarts need: the scene changes only
    when a turn completes. ``"async"``/``"sync"`` checkpoint every step (about 5x slower on SQLite).
    A run may still pass ``durability=`` to ``invoke``.
    """
    if isinstance(checkpointer, str) and checkpointer == "memory":
        from langgraph.checkpoint.memory import InMemorySaver

        checkpointer = InMemorySaver()
    if durability not in ("exit", "async", "sync"):
        raise InputError(f"durability must be 'exit', 'async' or 'sync', not {durability!r}")
    context = context or Context()
    if artifact_dir is not None:
        context = replace(context, artifact_dir=Path(artifact_dir))
    if files:
        registry = context.files.copy()
        for path in files:
            registry.add(path)
        context = replace(context, files=registry)
    context, instances = _models(model, context)
    env = Env(default=context)
    agents = Agents(env=env, instances=instances)
    for agent in ALL_AGENTS:  # fail now, not mid-conversation, on a model that cannot be made
        agents.model(agent, context)
    agents.tools = {name: module.make_tools(env) for name, module in TOOL_MODULES.items()}
    agents.tool_nodes = {
        name: SerialToolNode(
            tools, name=f"{name}_tools", messages_key="work", handle_tool_errors=tool_error_text
        )
        for name, tools in agents.tools.items()
    }

    builder = StateGraph(State, input_schema=InputState, output_schema=OutputState, context_schema=Context)
    builder.add_node("task_manager", agents.task_manager)
    builder.add_node("clarify", agents.clarify)
    builder.add_node("history", agents.history)
    for agent in AGENTS:
        builder.add_node(agent, agents.specialist(agent))
    builder.add_node("compose", agents.compose)
    builder.add_node("respond", agents.respond)

    builder.add_edge(START, "task_manager")
    builder.add_conditional_edges(
        "task_manager", route_after_planning, ["clarify", "history", *AGENTS, "compose", "respond"]
    )
    builder.add_edge("clarify", "task_manager")
    builder.add_edge("history", "respond")
    after_apply = {name: name for name in [*AGENTS, "compose", "respond"]}
    for agent in AGENTS:
        builder.add_conditional_edges(agent, route_after_apply, after_apply)
    builder.add_edge("compose", END)
    builder.add_edge("respond", END)
    graph = checked(builder.compile(checkpointer=with_session_serde(checkpointer), name="chatstitch"))
    if checkpointer is not None:
        try:
            from langgraph._internal._constants import CONFIG_KEY_DURABILITY
        except ImportError:  # pragma: no cover - another LangGraph layout: keep its default
            CONFIG_KEY_DURABILITY = None
        if CONFIG_KEY_DURABILITY is not None:
            graph = graph.with_config(configurable={CONFIG_KEY_DURABILITY: durability})
    agents.graph = graph
    return graph


def make_graph(config: Mapping[str, Any] | None = None):
    """Factory for ``langgraph.json`` / LangGraph Server: the rules model, the server's own saver."""
    configurable = dict((config or {}).get("configurable") or {})
    return build_graph(model=str(configurable.get("model", "rules")), checkpointer=None)

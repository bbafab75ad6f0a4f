"""Routers: each reads the state and names the next node (a ``Literal``, as LangGraph draws it)."""

from __future__ import annotations

from typing import Literal

from chatstitch.graph.state import AgentName

NextStep = AgentName | Literal["compose"]
AfterPlanning = NextStep | Literal["clarify", "history", "respond"]
AfterApply = NextStep | Literal["respond"]


def next_step(state: dict) -> NextStep:
    """The specialist of the current sub-task, or ``compose`` when the plan is done."""
    current = state.get("current")
    return "compose" if current is None else current.agent


def route_after_planning(state: dict) -> AfterPlanning:
    route = state.get("route")
    if route in ("clarify", "history"):
        return route  # type: ignore[return-value]
    if route == "dispatch":
        return next_step(state)
    return "respond"


def route_after_apply(state: dict) -> AfterApply:
    route = state.get("route")
    if route == "dispatch":
        return next_step(state)
    current = state.get("current")
    if route is not None and current is not None and route == current.agent:
        return current.agent
    return "respond"

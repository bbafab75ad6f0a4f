"""The ChatStitch LangGraph graph: state, agents as nodes, routing, checkpointed sessions.

``from chatstitch.graph import build_graph`` (imported lazily, so ``import chatstitch.graph.scene``
does not pull in LangGraph's graph machinery).
"""

from __future__ import annotations

from typing import Any

__all__ = ["Context", "Scene", "build_graph"]


def __getattr__(name: str) -> Any:
    if name == "build_graph":
        from chatstitch.graph.graph import build_graph

        return build_graph
    if name == "Context":
        from chatstitch.graph.context import Context

        return Context
    if name == "Scene":
        from chatstitch.graph.scene import Scene

        return Scene
    raise AttributeError(f"module 'chatstitch.graph' has no attribute {name!r}")

"""ChatStitch: surround-view human-machine co-perception.

The repository root is this package (see pyproject's package-dir): ``chatstitch.stitching``,
``chatstitch.rendering``, ``chatstitch.tools``, ``chatstitch.graph`` ...

``from chatstitch import build_graph`` is resolved lazily (module ``__getattr__``), so
``import chatstitch`` does not import LangGraph.
"""

from typing import Any

from chatstitch.errors import ChatStitchError, InputError, StitchingError

__all__ = ["ChatStitchError", "InputError", "StitchingError", "build_graph"]
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    if name == "build_graph":
        from chatstitch.graph.graph import build_graph

        return build_graph
    raise AttributeError(f"module 'chatstitch' has no attribute {name!r}")

"""``SerialToolNode``: results, errors and order, every call in the caller's own thread."""

from __future__ import annotations

import threading
from typing import Annotated

from langchain_core.messages import AIMessage, AnyMessage, ToolMessage
from langchain_core.tools import tool
from langgraph.graph import START, StateGraph
from langgraph.graph.message import add_messages
from typing_extensions import TypedDict

from chatstitch.graph.nodes import tool_error_text
from chatstitch.graph.tool_node import SerialToolNode


class Work(TypedDict):
    work: Annotated[list[AnyMessage], add_messages]


def test_a_step_runs_its_calls_in_order_in_the_calling_thread():
    threads: list[int] = []

    @tool
    def echo(text: str) -> str:
        """Echo the text."""
        threads.append(threading.get_ident())
        if text == "boom":
            raise ValueError("no boom")
        return text.upper()

    builder = StateGraph(Work)
    builder.add_node("tools", SerialToolNode([echo], messages_key="work", handle_tool_errors=tool_error_text))
    builder.add_edge(START, "tools")
    graph = builder.compile()
    calls = [
        {"name": "echo", "args": {"text": text}, "id": f"c{i}", "type": "tool_call"}
        for i, text in enumerate(["a", "boom", "c", "d"])
    ]
    out = graph.invoke({"work": [AIMessage(content="", tool_calls=calls)]})

    results = [m for m in out["work"] if isinstance(m, ToolMessage)]
    assert [m.tool_call_id for m in results] == ["c0", "c1", "c2", "c3"]
    assert [m.content for m in results if m.status != "error"] == ["A", "C", "D"]
    assert results[1].status == "error" and "no boom" in results[1].content
    assert threads == [threading.get_ident()] * 4  # no thread pool: the graph's own (only) thread
    assert len(out["work"]) == 5  # the AI message and its four results

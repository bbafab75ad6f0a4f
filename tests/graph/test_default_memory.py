"""build_graph() with no checkpointer argument still remembers each thread within the process."""

from __future__ import annotations

from chatstitch import build_graph


def test_threads_are_remembered_by_default(tmp_path):
    graph = build_graph(model="rules", artifact_dir=tmp_path)
    first = {"configurable": {"thread_id": "a"}}
    graph.invoke({"messages": [("user", "Stitch the surround view from the sample street")]}, first)
    later = graph.invoke({"messages": [("user", "hello")]}, first)
    assert later["artifacts"].get("panorama")
    other = graph.invoke({"messages": [("user", "hello")]}, {"configurable": {"thread_id": "b"}})
    assert not other["artifacts"].get("panorama")

"""A real provider's client stack (``"openai:gpt-4o-mini"`` through langchain-openai and HTTP)
against the strict local stub: what the graph sends a real LLM, and what the stub refuses."""

from __future__ import annotations

import json

import pytest
from langchain_core.messages import AIMessage
from langgraph.checkpoint.memory import InMemorySaver
from openai_stub import OpenAIStub, Refuse, request_problems

from chatstitch.graph.context import Context
from chatstitch.graph.graph import build_graph

TOOL = {"type": "function", "function": {"name": "plan_tasks", "parameters": {"type": "object"}}}


STITCH_PLAN = {"tasks": [{"agent": "background_stitching", "instruction": "stitch"}]}


def _call(name: str, args: dict, call_id: str) -> AIMessage:
    call = {"name": name, "args": args, "id": call_id, "type": "tool_call"}
    return AIMessage(content="", tool_calls=[call])


STITCH = {"messages": [("user", "Stitch the surround view from the sample street")]}


@pytest.fixture
def stitch_turn(monkeypatch, artifact_dir, stitched_store):
    """``stitch_turn(stub, thread, **context)``: one stitch command to a graph whose model is
    ``"openai:gpt-4o-mini"`` and whose client calls ``stub``; returns ``(graph, config, output)``."""

    def run(stub: OpenAIStub, thread: str, **context):
        stub.point_clients_here(monkeypatch)
        context = Context(artifact_dir=artifact_dir, **context)
        graph = build_graph("openai:gpt-4o-mini", checkpointer=InMemorySaver(), context=context)
        config = {"configurable": {"thread_id": thread}}
        return graph, config, graph.invoke(STITCH, config)

    return run


def test_stub_refuses_what_openai_refuses():
    call = {"id": "c1", "type": "function", "function": {"name": "plan_tasks", "arguments": "{}"}}
    asked = [{"role": "user", "content": "hi"}, {"role": "assistant", "content": None, "tool_calls": [call]}]
    answered = [*asked, {"role": "tool", "tool_call_id": "c1", "content": "done"}]
    assert request_problems({"model": "m", "messages": answered, "tools": [TOOL]}) == []
    unanswered = request_problems({"model": "m", "messages": [*asked, {"role": "user", "content": "again"}]})
    assert any("must be followed by tool messages" in p and "c1" in p for p in unanswered)
    stray = request_problems({"model": "m", "messages": [asked[0], answered[-1]]})
    assert any("must respond to a preceding message" in p for p in stray)
    bad_tool = {"type": "function", "function": {"name": "plan tasks!", "parameters": {"type": "string"}}}
    problems = request_problems({"model": "m", "messages": asked[:1], "tools": [bad_tool]})
    assert any("not a valid name" in p for p in problems) and any("type 'object'" in p for p in problems)


def test_planner_retry_answers_the_rejected_call(stitch_turn):
    """A schema-violating planner call gets its validation error back as that call's tool result."""
    script = [
        _call("plan_tasks", {"tasks": [{"agent": "painting", "instruction": "paint"}]}, "call_bad"),
        _call("plan_tasks", STITCH_PLAN, "call_ok"),
        _call("stitch_surround_view", {"rig": "street"}, "call_stitch"),
    ]
    with OpenAIStub(script) as stub:
        _, _, out = stitch_turn(stub, "openai-retry")
    assert stub.problems == [] and stub.leftover() == 0
    assert out["turn"].error is None and out["scene"].rig.id == "street"
    retry = stub.requests[1]["messages"]
    assert retry[-2]["role"] == "assistant" and retry[-2]["tool_calls"][0]["id"] == "call_bad"
    assert retry[-1]["role"] == "tool" and retry[-1]["tool_call_id"] == "call_bad"
    assert "painting" in retry[-1]["content"] and "Tool call error" in retry[-1]["content"]
    # every agent was offered its own tools, in OpenAI's format, with JSON-schema parameters
    assert stub.offered[0] == ["plan_tasks", "ask_user", "undo", "redo", "reply"]
    stitching = next(t for t in stub.requests[2]["tools"] if t["function"]["name"] == "stitch_surround_view")
    assert "rig" in json.dumps(stitching["function"]["parameters"])


def test_malformed_specialist_call_is_answered_and_reported_in_one_line(stitch_turn):
    """Arguments that are not JSON: the model gets the decoder's error as the call's result, the
    user one line, and the scene stays as it was."""
    bad = {"name": "stitch_surround_view", "args": '{"rig": ', "id": "call_x", "error": None}
    broken = AIMessage(content="", invalid_tool_calls=[bad])
    plan = _call("plan_tasks", STITCH_PLAN, "p")
    with OpenAIStub([plan, broken, broken]) as stub:
        _, _, out = stitch_turn(stub, "openai-malformed")
    assert stub.problems == [] and stub.leftover() == 0
    error = out["turn"].error
    assert error.startswith("Background Stitching: malformed tool call: arguments are not valid JSON (")
    assert "\n" not in error and "troubleshooting" not in error
    assert out["scene"].rig is None
    answer = stub.requests[2]["messages"][-1]
    assert answer["role"] == "tool" and answer["tool_call_id"] == "call_x"
    assert "stitch_surround_view: malformed tool call" in answer["content"]


def test_hung_provider_calls_do_not_block_later_turns(stitch_turn):
    """Calls that outlive the timeout keep running in the background (the client cannot be
    interrupted); however many hang, the next turn's call starts at once and can succeed."""
    from scripted_model import Sleep

    hung = 6
    script = [Sleep(4.0)] * hung + [
        _call("plan_tasks", STITCH_PLAN, "p"),
        _call("stitch_surround_view", {"rig": "street"}, "s"),
    ]
    with OpenAIStub(script) as stub:
        graph, config, out = stitch_turn(stub, "openai-hung", llm_timeout_s=0.3)
        for turn in range(hung):
            assert "did not answer within 0.3 s" in out["turn"].error, turn
            out = graph.invoke(STITCH, config)
    assert out["turn"].error is None and out["scene"].rig.id == "street"
    assert stub.problems == [] and stub.leftover() == 0
    assert len(stub.requests) == hung + 2  # a call given up on is not tried again in the background


def test_the_clients_own_timeout_is_told_as_the_graphs(stitch_turn, monkeypatch):
    """The client has the graph's deadline as its timeout, so either may give up first; when the
    client does, the user reads the same line as when the graph does."""
    from scripted_model import Sleep

    from chatstitch.graph import nodes

    watchdog = nodes.call_with_deadline
    monkeypatch.setattr(nodes, "call_with_deadline", lambda call, seconds: watchdog(call, seconds + 5))
    with OpenAIStub([Sleep(2.0)]) as stub:
        _, _, out = stitch_turn(stub, "openai-client-timeout", llm_timeout_s=0.3)
    assert out["turn"].error == "the Task Management model did not answer within 0.3 s"
    assert len(stub.requests) == 1


def test_a_rate_limited_call_is_tried_again_within_the_deadline(stitch_turn):
    """The client has the graph's deadline and no retries of its own; the graph retries a 429 or a
    503 (after 0.5 s, then 1 s) and the turn succeeds. A 400 is not retried."""
    script = [
        Refuse(429),
        Refuse(503),
        _call("plan_tasks", STITCH_PLAN, "p"),
        _call("stitch_surround_view", {"rig": "street"}, "s"),
    ]
    with OpenAIStub(script) as stub:
        _, _, out = stitch_turn(stub, "openai-busy", llm_timeout_s=20)
    assert out["turn"].error is None and out["scene"].rig.id == "street"
    assert len(stub.requests) == 4 and stub.leftover() == 0
    with OpenAIStub([Refuse(400)]) as stub:
        _, _, out = stitch_turn(stub, "openai-bad", llm_timeout_s=20)
    assert out["turn"].error.startswith("the Task Management model failed ("), out["turn"].error
    assert "Error code: 400" in out["turn"].error
    assert len(stub.requests) == 1


def test_the_client_is_made_with_the_graph_deadline_and_no_retries(monkeypatch):
    from chatstitch.graph.graph import init_model

    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    client = init_model("openai:gpt-4o-mini", 2.5)
    assert (client.request_timeout, client.max_retries) == (2.5, 0)

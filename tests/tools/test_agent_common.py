"""The agents' tool wrapper: what the LLM sees, what callbacks see, what the function gets."""

from __future__ import annotations

from typing import Any

import pytest
from langchain_core.callbacks import BaseCallbackHandler
from pydantic import Field, ValidationError

from chatstitch.tools.agent_common import AgentArgs, AgentTool, make_tool


class EchoArgs(AgentArgs):
    partner_id: str
    metres: float = Field(default=1.0, gt=0)


def _echo(partner_id: str, metres: float = 1.0, runtime: Any = None) -> tuple[str, dict]:
    return f"{partner_id}:{metres}", {"runtime": runtime}


class Inputs(BaseCallbackHandler):
    def __init__(self) -> None:
        self.seen: list[dict] = []

    def on_tool_start(self, serialized, input_str, *, inputs=None, **kwargs) -> None:
        self.seen.append(inputs)


def test_the_runtime_is_injected_but_hidden_from_the_llm_and_the_callbacks() -> None:
    tool = make_tool(_echo, "echo", EchoArgs, "Echo a partner.")
    assert isinstance(tool, AgentTool)
    assert set(tool.tool_call_schema.model_fields) == {"partner_id", "metres"}
    handler = Inputs()
    runtime = object()
    for _ in range(2):  # the second call uses the cached keys
        result = tool.invoke({"partner_id": "7", "metres": 2.5, "runtime": runtime}, {"callbacks": [handler]})
        assert result == "7:2.5"
    assert handler.seen == [{"partner_id": "7", "metres": 2.5}] * 2
    message = tool.invoke(
        {
            "type": "tool_call",
            "id": "c1",
            "name": "echo",
            "args": {"partner_id": "7", "runtime": runtime},
        }
    )
    assert message.content == "7:1.0" and message.artifact == {"runtime": runtime}


def test_arguments_are_still_validated() -> None:
    tool = make_tool(_echo, "echo", EchoArgs, "Echo a partner.")
    with pytest.raises(ValidationError, match="metres"):
        tool.invoke({"partner_id": "7", "metres": -1})
    with pytest.raises(ValidationError, match="colour"):
        tool.invoke({"partner_id": "7", "colour": "red"})

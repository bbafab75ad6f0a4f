"""A scripted tool-calling chat model for wiring tests: langchain-core's fake chat model + bind_tools.

``GenericFakeChatModel`` replays messages but has no ``bind_tools``; this subclass binds tools the
way provider models do (OpenAI-format schemas in the ``tools`` kwarg), records which tools each
call was offered, and understands a few script items besides a message:

- ``Sleep(seconds)``: answer only after sleeping (an LLM timeout);
- an ``AIMessage`` with ``invalid_tool_calls`` (a malformed call) passes through as is.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from langchain_core.language_models.fake_chat_models import GenericFakeChatModel
from langchain_core.messages import AIMessage
from langchain_core.outputs import ChatGeneration, ChatResult
from langchain_core.utils.function_calling import convert_to_openai_tool
from pydantic import Field


@dataclass(frozen=True)
class Sleep:
    seconds: float


class ScriptedToolModel(GenericFakeChatModel):
    offered: list[list[str]] = Field(default_factory=list)
    mismatches: list[str] = Field(default_factory=list)
    used: int = 0

    def bind_tools(self, tools: Any, **kwargs: Any):
        return self.bind(tools=[convert_to_openai_tool(t) for t in tools], **kwargs)

    def _generate(self, messages, stop=None, run_manager=None, **kwargs) -> ChatResult:
        names = [t["function"]["name"] for t in kwargs.get("tools") or []]
        self.offered.append(names)
        try:
            item = next(self.messages)
        except StopIteration:
            self.mismatches.append(f"script exhausted; the graph asked again with tools {names}")
            return ChatResult(generations=[ChatGeneration(message=AIMessage(content="(script exhausted)"))])
        self.used += 1
        if isinstance(item, Sleep):
            time.sleep(item.seconds)
            item = AIMessage(content="(too late)")
        intentional = bool(getattr(item, "additional_kwargs", {}).get("intentional"))
        for call in getattr(item, "tool_calls", None) or []:
            if call["name"] not in names and not intentional:
                self.mismatches.append(f"scripted call {call['name']} went to an agent offering {names}")
        return ChatResult(generations=[ChatGeneration(message=item)])

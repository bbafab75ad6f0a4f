"""What one run of the graph is given, checked before LangGraph starts: one clear ``InputError``.

LangGraph takes a run's input and config as they come, and here that went wrong quietly:

- an input with no new user message (``{}``, ``None``, ``{"messages": []}``, an assistant's
  message last) started a turn that planned the previous command again, and ran it again:
  after "add a white sedan 30 m ahead", ``graph.invoke({}, config)`` added a second sedan;
- a key other than ``messages`` (``{"scene": ...}``) was dropped without a word;
- ``Command(resume=answer)`` with no question pending ran nothing and returned the last answer,
  which reads as the answer to this one;
- a config without a ``thread_id`` failed as a bare ``KeyError`` inside the checkpointer;
- a message whose content is not text failed in langchain's message coercion, as two pydantic
  errors about ``HumanMessage``.

:class:`ChatStitchGraph` (what ``build_graph`` returns) checks every ``stream`` / ``astream``
(``invoke``, ``ainvoke`` and ``batch`` go through them) with :func:`check_run`.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterator, Mapping
from typing import Any

from langchain_core.messages import BaseMessage, HumanMessage, convert_to_messages
from langgraph.graph.state import CompiledStateGraph
from langgraph.types import Command
from pydantic import ValidationError

from chatstitch.errors import InputError

EXAMPLE_INPUT = "{'messages': [('user', 'make it red')]}"
TEXT_BLOCK_TYPES = frozenset({"text"})


def user_command(messages: Any) -> HumanMessage:
    """The new user message of a run's ``messages`` (a list, or one message as LangGraph allows).

    Raises ``InputError`` unless the messages coerce to langchain messages and the last one is the
    user's, with text content (a string, or text blocks)."""
    items = list(messages) if isinstance(messages, list) else [messages]
    if not items:
        raise InputError(f"no message to answer: give the user's message, {EXAMPLE_INPUT}")
    coerced = [_message(item, index, len(items)) for index, item in enumerate(items)]
    last: BaseMessage = coerced[-1]
    if not isinstance(last, HumanMessage):
        raise InputError(
            f"the last message must be the user's (role 'user'), not {last.type!r}: "
            "it is the command this turn answers"
        )
    content = last.content
    if isinstance(content, list):
        for block in content:
            kind = block.get("type") if isinstance(block, Mapping) else None
            if not isinstance(block, str) and kind not in TEXT_BLOCK_TYPES:
                raise InputError(
                    f"the user's message must be text; it has a {kind or type(block).__name__!r} part"
                )
    return last


def _message(item: Any, index: int, count: int) -> BaseMessage:
    where = f"message {index + 1} of {count}" if count > 1 else "the message"
    content = item.get("content") if isinstance(item, Mapping) else None
    if isinstance(item, tuple) and len(item) == 2:
        content = item[1]
    if content is not None and not isinstance(content, str | list):
        raise InputError(f"{where}: its content must be text, not {type(content).__name__}")
    try:
        return convert_to_messages([item])[0]
    except (ValidationError, ValueError, TypeError, NotImplementedError) as error:
        first = str(error).splitlines()[0]
        raise InputError(
            f"{where}: not a chat message ({first}); give (role, text) pairs, {EXAMPLE_INPUT}"
        ) from None


def _thread_id(config: Mapping[str, Any] | None, graph_config: Mapping[str, Any] | None) -> Any:
    for source in (config, graph_config):
        thread = ((source or {}).get("configurable") or {}).get("thread_id")
        if thread is not None:
            return thread
    return None


def check_run(graph: CompiledStateGraph, input: Any, config: Mapping[str, Any] | None) -> None:
    """Raise ``InputError`` for a run the graph cannot answer truly (see the module docstring).

    ``input``: ``{"messages": ...}`` whose last message is the user's text, or
    ``Command(resume=answer)`` (whether a question is pending is :func:`resumes_nothing`'s to
    say: it reads the thread's checkpoint). With the graph's own checkpointer the
    config must name a ``thread_id`` (a host that brings its own saver, as LangGraph Server does,
    compiles without one and keeps its threads itself)."""
    saves_threads = graph.checkpointer is not None
    thread = _thread_id(config, graph.config)
    if saves_threads and thread is None:
        raise InputError(
            "a conversation needs a thread: pass config={'configurable': {'thread_id': 'my-session'}}"
        )
    if isinstance(input, Command):
        if input.update is not None or input.goto:
            raise InputError(
                "only Command(resume=answer) is taken, to answer a question the graph asked; "
                f"changes come as messages, {EXAMPLE_INPUT}"
            )
        if input.resume is None:
            raise InputError("Command(resume=...) needs the answer")
        return
    if not isinstance(input, Mapping):
        raise InputError(
            f"the graph takes {EXAMPLE_INPUT} or Command(resume=answer), not {type(input).__name__}"
        )
    unknown = sorted(str(key) for key in input if key != "messages")
    if unknown:
        raise InputError(
            f"unknown input {', '.join(map(repr, unknown))}: a turn takes only 'messages' "
            "(the scene changes through commands)"
        )
    if "messages" not in input:
        raise InputError(f"no message to answer: give the user's message, {EXAMPLE_INPUT}")
    user_command(input["messages"])


def resumes(graph: CompiledStateGraph, input: Any) -> bool:
    """Whether ``input`` answers a question of a thread that the graph's checkpointer keeps."""
    return isinstance(input, Command) and graph.checkpointer is not None


def resumes_nothing(config: Mapping[str, Any] | None, graph_config: Mapping[str, Any] | None) -> InputError:
    return InputError(
        f"no question is waiting for an answer in thread {_thread_id(config, graph_config)!r}: "
        f"send the answer as a message, {EXAMPLE_INPUT}"
    )


class ChatStitchGraph(CompiledStateGraph):
    """The compiled ChatStitch graph: LangGraph's, with each run's input checked first."""

    def stream(self, input: Any, config: Any = None, **kwargs: Any) -> Iterator[Any]:  # type: ignore[override]
        check_run(self, input, config)
        if resumes(self, input) and not self.get_state(config).interrupts:
            raise resumes_nothing(config, self.config)
        return super().stream(input, config, **kwargs)

    async def astream(self, input: Any, config: Any = None, **kwargs: Any) -> AsyncIterator[Any]:  # type: ignore[override]
        check_run(self, input, config)
        if resumes(self, input) and not (await self.aget_state(config)).interrupts:
            raise resumes_nothing(config, self.config)
        async for chunk in super().astream(input, config, **kwargs):
            yield chunk


def checked(compiled: CompiledStateGraph) -> ChatStitchGraph:
    """``compiled`` as a :class:`ChatStitchGraph` (the same object; LangGraph's ``copy`` and
    ``with_config`` keep the class)."""
    compiled.__class__ = ChatStitchGraph
    return compiled  # type: ignore[return-value]

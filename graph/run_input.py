"""What one run of the graph is given, checked before LangGraph starts: one clear ``InputError``.

LangGraph takes a run's input and config as they come, and here that went wrong quietly:

- an input with no new user message (``{}``, ``None``, ``{"messages": []}``, an assistant's
  message last) started a turn that planned the previous command again, and ran it again:
  after "add a white sedan 30 m ahead", ``graph.invoke({}, config)`` added a second sedan;
- a key other than ``messages`` (``{"scene": ...}``) was dropped without a word;
- ``Command(resume=answer)`` with no question pending ran nothing and returned the last answer,
  which reads as the answer to this one;
- a message with the id of one already in the conversation replaced that one where it stood, so
  the turn planned the previous command again;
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
from langgraph.types import Command, StateSnapshot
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
            if isinstance(block, Mapping) and not isinstance(block.get("text"), str):
                raise InputError("the user's message must be text; a text part has no text")
    return last


def _message(item: Any, index: int, count: int) -> BaseMessage:
    where = f"message {index + 1} of {count}" if count > 1 else "the message"
    if isinstance(item, Mapping) and "content" in item:
        said, content = True, item["content"]
    else:
        said = isinstance(item, tuple) and len(item) == 2
        content = item[1] if said else None
    if said and not isinstance(content, str | list):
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


def check_run(graph: CompiledStateGraph, input: Any, config: Mapping[str, Any] | None) -> HumanMessage | None:
    """Raise ``InputError`` for a run the graph cannot answer truly (see the module docstring).

    ``input``: ``{"messages": ...}`` whose last message is the user's text, or
    ``Command(resume=answer)`` (whether a question is pending is :func:`check_against_thread`'s
    to say: it reads the thread's checkpoint). With the graph's own checkpointer the
    config must name a ``thread_id`` (a host that brings its own saver, as LangGraph Server does,
    compiles without one and keeps its threads itself)."""
    saves_threads = graph.checkpointer is not None
    thread = _thread_id(config, graph.config)
    if saves_threads and thread is None:
        raise InputError(
            "a conversation needs a thread: pass config={'configurable': {'thread_id': 'my-session'}}"
        )
    if isinstance(input, Command):
        if input.update is not None or input.goto or input.graph is not None:
            raise InputError(
                "only Command(resume=answer) is taken, to answer a question the graph asked; "
                f"changes come as messages, {EXAMPLE_INPUT}"
            )
        answer = input.resume
        if isinstance(answer, Mapping):  # {"answer": text}, or LangGraph's {interrupt id: answer}
            answer = answer.get("answer", next(iter(answer.values())) if len(answer) == 1 else None)
        if answer is None:
            raise InputError("Command(resume=...) needs the answer")
        if not isinstance(answer, str | int | float):
            raise InputError(
                f"Command(resume=...) takes the answer as text ('car 3') or {{'answer': text}}, "
                f"not {type(answer).__name__}"
            )
        return None
    if input is None and ((config or {}).get("configurable") or {}).get("checkpoint_id"):
        return None  # LangGraph's replay or fork from a checkpoint (LangGraph Studio's time travel)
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
    return user_command(input["messages"])


def reads_the_thread(graph: CompiledStateGraph, input: Any, message: HumanMessage | None) -> bool:
    """Whether :func:`check_against_thread` must see the thread: an answer (is a question
    pending?) or a message with its own id (is the id taken?), with the graph's own checkpointer."""
    return graph.checkpointer is not None and (
        isinstance(input, Command) or getattr(message, "id", None) is not None
    )


def check_against_thread(state: StateSnapshot, input: Any, message: HumanMessage | None, thread: Any) -> None:
    """Raise ``InputError`` for an answer with no question pending, or a message whose id the
    conversation has: LangGraph's reducer replaces that message where it stands, so the newest one
    stays the assistant's and the turn planned the previous command again."""
    if isinstance(input, Command) and not state.interrupts:
        raise InputError(
            f"no question is waiting for an answer in thread {thread!r}: "
            f"send the answer as a message, {EXAMPLE_INPUT}"
        )
    taken = {m.id for m in (state.values or {}).get("messages") or []}
    if message is not None and message.id in taken:
        raise InputError(f"message id {message.id!r} is already in the conversation: give a new id, or none")


def _with_configurable(config: Mapping[str, Any] | None) -> dict:
    """``config`` with a ``configurable`` mapping (``get_state`` needs one; the thread may be the
    graph's own, from ``with_config``)."""
    return {**(config or {}), "configurable": dict((config or {}).get("configurable") or {})}


class ChatStitchGraph(CompiledStateGraph):
    """The compiled ChatStitch graph: LangGraph's, with each run's input checked first."""

    def stream(self, input: Any, config: Any = None, **kwargs: Any) -> Iterator[Any]:  # type: ignore[override]
        message = check_run(self, input, config)
        if reads_the_thread(self, input, message):
            state = self.get_state(_with_configurable(config))
            check_against_thread(state, input, message, _thread_id(config, self.config))
        return super().stream(input, config, **kwargs)

    async def astream(self, input: Any, config: Any = None, **kwargs: Any) -> AsyncIterator[Any]:  # type: ignore[override]
        message = check_run(self, input, config)
        if reads_the_thread(self, input, message):
            state = await self.aget_state(_with_configurable(config))
            check_against_thread(state, input, message, _thread_id(config, self.config))
        async for chunk in super().astream(input, config, **kwargs):
            yield chunk


def checked(compiled: CompiledStateGraph) -> ChatStitchGraph:
    """``compiled`` as a :class:`ChatStitchGraph` (the same object; LangGraph's ``copy`` and
    ``with_config`` keep the class)."""
    compiled.__class__ = ChatStitchGraph
    return compiled  # type: ignore[return-value]

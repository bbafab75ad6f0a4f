"""A local stand-in for OpenAI's Chat Completions endpoint: scripted answers, strict requests.

The graph talks to it through the real client stack (``init_chat_model("openai:...")``,
langchain-openai, the ``openai`` SDK, HTTP), so what a real provider sees is checked here: the
tool schemas and the shape of the conversation. It refuses (HTTP 400, as OpenAI does) what OpenAI
refuses, and records why:

- a tool whose name or parameters OpenAI would reject;
- a conversation where an assistant message with ``tool_calls`` is not followed by one ``tool``
  message per call id, or a ``tool`` message that answers no pending call.

Each accepted request gets the next scripted item (a langchain ``AIMessage``, a ``Sleep`` from
``scripted_model``, or a ``Refuse``: an error status such as a rate limit), sent as a
``chat.completion``; a malformed call (``invalid_tool_calls``)
goes out with its raw, unparsable arguments, as a model that wrote broken JSON would send it.
"""

from __future__ import annotations

import json
import re
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from langchain_core.messages import AIMessage
from scripted_model import Sleep


@dataclass(frozen=True)
class Refuse:
    """A script item: answer this request with an HTTP error (429: rate limited, 503: overloaded)."""

    status: int


TOOL_NAME = re.compile(r"^[a-zA-Z0-9_-]{1,64}$")
ROLES = {"system", "developer", "user", "assistant", "tool"}


def request_problems(body: dict) -> list[str]:
    """What OpenAI's Chat Completions API would refuse in this request body (empty when valid)."""
    problems: list[str] = []
    if not isinstance(body.get("model"), str) or not body["model"]:
        problems.append("model: a non-empty string is required")
    for i, tool in enumerate(body.get("tools") or []):
        function = tool.get("function") or {}
        if tool.get("type") != "function":
            problems.append(f"tools[{i}].type: must be 'function'")
        if not TOOL_NAME.match(str(function.get("name", ""))):
            problems.append(f"tools[{i}].function.name: {function.get('name')!r} is not a valid name")
        parameters = function.get("parameters", {"type": "object"})
        if not isinstance(parameters, dict) or parameters.get("type") != "object":
            problems.append(f"tools[{i}].function.parameters: must be a JSON schema of type 'object'")
    messages = body.get("messages")
    if not isinstance(messages, list) or not messages:
        return [*problems, "messages: a non-empty list is required"]
    pending: list[str] = []  # call ids of the last assistant message not yet answered
    for i, message in enumerate(messages):
        role = message.get("role")
        if role not in ROLES:
            problems.append(f"messages[{i}].role: {role!r} is not a role")
            continue
        if role == "tool":
            call_id = message.get("tool_call_id")
            if call_id not in pending:
                problems.append(
                    f"messages[{i}]: a 'tool' message must respond to a preceding message with "
                    f"'tool_calls' (tool_call_id {call_id!r})"
                )
            else:
                pending.remove(call_id)
            continue
        if pending:
            problems.append(
                f"messages[{i}]: an assistant message with 'tool_calls' must be followed by tool messages "
                f"responding to each 'tool_call_id'; not answered: {pending}"
            )
            pending = []
        if role == "assistant" and not message.get("tool_calls") and message.get("content") in (None, ""):
            problems.append(f"messages[{i}].content: an assistant message needs content or tool_calls")
        if role == "assistant":
            for j, call in enumerate(message.get("tool_calls") or []):
                function = call.get("function") or {}
                if not call.get("id") or call.get("type") != "function":
                    problems.append(f"messages[{i}].tool_calls[{j}]: needs an id and type 'function'")
                if not isinstance(function.get("arguments"), str):
                    problems.append(f"messages[{i}].tool_calls[{j}].function.arguments: must be a string")
                pending.append(call.get("id"))
        elif message.get("content") in (None, ""):
            problems.append(f"messages[{i}].content: a {role} message needs content")
    if pending:
        problems.append(f"the conversation ends with unanswered tool calls {pending}")
    return problems


def completion(item: AIMessage, model: str, index: int) -> dict:
    """The ``chat.completion`` JSON that carries a scripted answer."""
    arguments = [(c, json.dumps(c["args"])) for c in item.tool_calls]
    arguments += [(c, str(c["args"])) for c in item.invalid_tool_calls]  # as broken as scripted
    calls = [
        {"id": c["id"], "type": "function", "function": {"name": c["name"], "arguments": raw}}
        for c, raw in arguments
    ]
    message: dict[str, Any] = {"role": "assistant", "content": str(item.content) or None}
    if calls:
        message["tool_calls"] = calls
    return {
        "id": f"chatcmpl-stub-{index}",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": model,
        "choices": [{"index": 0, "message": message, "finish_reason": "tool_calls" if calls else "stop"}],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }


class OpenAIStub:
    """``with OpenAIStub(script) as stub:`` serves ``stub.base_url`` until the block ends.

    ``offered``: the tool names of each accepted request; ``problems``: every refusal and every
    scripted call sent to a request that did not offer that tool (as ``ScriptedToolModel``)."""

    def __init__(self, script: Iterator[Any]) -> None:
        self.script = iter(script)
        self.offered: list[list[str]] = []
        self.problems: list[str] = []
        self.requests: list[dict] = []
        self._lock = threading.Lock()
        self._server = ThreadingHTTPServer(("127.0.0.1", 0), self._handler())
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)

    @property
    def base_url(self) -> str:
        host, port = self._server.server_address[:2]
        return f"http://{host}:{port}/v1"

    def point_clients_here(self, monkeypatch) -> None:
        """Make OpenAI clients created from now on (``init_chat_model("openai:...")``) call the stub."""
        monkeypatch.setenv("OPENAI_BASE_URL", self.base_url)
        monkeypatch.setenv("OPENAI_API_KEY", "sk-local-stub")
        monkeypatch.delenv("OPENAI_API_BASE", raising=False)  # langchain-openai would prefer it

    def leftover(self) -> int:
        return sum(1 for _ in self.script)

    def __enter__(self) -> OpenAIStub:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._server.shutdown()
        self._server.server_close()

    def answer(self, body: dict) -> tuple[int, dict]:
        """(HTTP status, JSON body) for one request."""
        with self._lock:
            self.requests.append(body)
            problems = request_problems(body)
            if problems:
                self.problems += [f"refused (400): {p}" for p in problems]
                error = {"message": "; ".join(problems), "type": "invalid_request_error", "param": None}
                return 400, {"error": {**error, "code": None}}
            names = [t["function"]["name"] for t in body.get("tools") or []]
            self.offered.append(names)
            index = len(self.offered)
            item = next(self.script, None)
            if item is None:
                self.problems.append(f"script exhausted; the graph asked again with tools {names}")
                return 200, completion(AIMessage(content="(script exhausted)"), body["model"], index)
            intentional = bool(getattr(item, "additional_kwargs", {}).get("intentional"))
            for call in getattr(item, "tool_calls", None) or []:
                if call["name"] not in names and not intentional:
                    self.problems.append(f"scripted call {call['name']} went to an agent offering {names}")
        if isinstance(item, Refuse):
            refusal = {"message": "scripted refusal", "type": "server_error", "code": None}
            return item.status, {"error": refusal}
        if isinstance(item, Sleep):  # outside the lock: a late answer does not hold up the next request
            time.sleep(item.seconds)
            item = AIMessage(content="(too late)")
        return 200, completion(item, body["model"], index)

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        stub = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:  # noqa: N802 - the http.server hook's name
                if not self.path.endswith("/chat/completions"):
                    error = {"message": f"no route {self.path}", "type": "not_found"}
                    status, payload = 404, {"error": error}
                else:
                    length = int(self.headers.get("Content-Length") or 0)
                    status, payload = stub.answer(json.loads(self.rfile.read(length) or b"{}"))
                data = json.dumps(payload).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):  # the client gave up (a timeout test)
                    pass

            def log_message(self, format: str, *args: Any) -> None:  # quiet
                pass

        return Handler

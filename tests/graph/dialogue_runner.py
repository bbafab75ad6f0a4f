"""Replay a scripted dialogue (``tests/dialogues/*.yaml``) against the graph.

A dialogue is a list of turns. Each turn is one of

- ``user: TEXT`` -- a user message;
- ``resume: TEXT`` -- the answer to the interrupt the previous turn ended in;
- ``restart: true`` -- throw the graph and its checkpointer away and build fresh ones on the same
  SQLite file (and forget the in-memory panorama cache): the scene must come back intact;

with ``calls`` (the tool calls the models make in this turn, in order: ``{tool, args}``,
``{text}``, and for the scripted model only ``{malformed, raw}`` / ``{sleep}``) and ``expect``
(what the turn must do; see :func:`check_turn`). A turn's ``rules: {calls, expect}`` replaces them
for the rules model where it rightly does otherwise than the script (it refuses an unknown partner
id itself, where the script shows the tool refusing it).

``mode="fake"`` replays ``calls`` through :class:`ScriptedToolModel` (graph wiring: routing,
ToolNodes, state updates, errors); ``mode="openai"`` replays them through a real provider's client
stack (``"openai:gpt-4o-mini"``, langchain-openai, HTTP) against :class:`OpenAIStub`, which refuses
what OpenAI refuses (the conversations and tool schemas a real LLM is sent); ``mode="rules"`` uses
the offline rules model and checks that it makes those same calls (understanding). All modes check
the same ``expect``.
"""

from __future__ import annotations

import math
import sqlite3
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml
from langchain_core.messages import AIMessage
from langgraph.checkpoint.memory import InMemorySaver
from langgraph.types import Command
from openai_stub import OpenAIStub
from scripted_model import ScriptedToolModel, Sleep

from chatstitch.graph.context import Context
from chatstitch.graph.graph import build_graph, sqlite_checkpointer
from chatstitch.graph.scene import Scene
from chatstitch.graph.store import forget_cached_panoramas

DIALOGUES = Path(__file__).resolve().parents[1] / "dialogues"
FAKE_ONLY = ("malformed", "sleep")
SCRIPTED_MODES = ("fake", "openai")  # the modes that replay ``calls`` instead of understanding
OPENAI_MODEL = "openai:gpt-4o-mini"  # any chat-completions model name: the stub answers for it


def runs_in(dialogue: dict, mode: str) -> bool:
    """Whether a dialogue is replayed in ``mode``: its ``models`` name "fake" for both scripted modes."""
    listed = dialogue.get("models", ["fake", "rules"])
    return ("fake" if mode in SCRIPTED_MODES else mode) in listed


def load_dialogues() -> list[dict]:
    out = []
    for path in sorted(DIALOGUES.glob("*.yaml")):
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        data.setdefault("name", path.stem)
        data["file"] = path.name
        out.append(data)
    return out


# ---------------------------------------------------------------------------- the script


def _script_item(entry: dict, index: int) -> Any:
    if "sleep" in entry:
        return Sleep(float(entry["sleep"]))
    if "text" in entry:
        return AIMessage(content=str(entry["text"]))
    if "malformed" in entry:
        bad = {
            "name": entry["malformed"],
            "args": entry.get("raw", "{"),
            "id": f"bad-{index}",
            "error": "bad JSON",
        }
        return AIMessage(content="", invalid_tool_calls=[{**bad, "type": "invalid_tool_call"}])
    args = {
        k: (v[1:] if isinstance(v, str) and v.startswith("~") else v)
        for k, v in (entry.get("args") or {}).items()
    }
    if entry["tool"] == "plan_tasks" and "tasks" in args:
        args["tasks"] = [{"instruction": "(scripted step)", **t} for t in args["tasks"]]
    extra = {"intentional": True} if entry.get("intentional") else {}
    return AIMessage(
        content="",
        tool_calls=[{"name": entry["tool"], "args": args, "id": f"call-{index}", "type": "tool_call"}],
        additional_kwargs=extra,
    )


def script_for(dialogue: dict) -> list[Any]:
    items = []
    for turn in dialogue["turns"]:
        for entry in turn.get("calls") or []:
            items.append(_script_item(entry, len(items)))
    return items


# ---------------------------------------------------------------------------- comparisons


def matches(expected: Any, actual: Any, path: str = "") -> list[str]:
    """Subset match: dict keys in expected must match; lists elementwise; floats to 1e-6."""
    if isinstance(expected, dict):
        if not isinstance(actual, dict):
            return [f"{path}: expected a mapping, got {actual!r}"]
        problems = []
        for key, value in expected.items():
            if key not in actual:
                problems.append(f"{path}.{key}: missing (have {sorted(actual)})")
            else:
                problems += matches(value, actual[key], f"{path}.{key}")
        return problems
    if isinstance(expected, list):
        if not isinstance(actual, list | tuple) or len(actual) != len(expected):
            return [f"{path}: expected {expected!r}, got {actual!r}"]
        problems = []
        for i, (e, a) in enumerate(zip(expected, actual)):
            problems += matches(e, a, f"{path}[{i}]")
        return problems
    if isinstance(expected, str) and expected.startswith("~"):
        ok = isinstance(actual, str) and expected[1:].lower() in actual.lower()
        return [] if ok else [f"{path}: expected text containing {expected[1:]!r}, got {actual!r}"]
    if expected == "not_null":
        return [] if actual is not None else [f"{path}: expected a value, got None"]
    if isinstance(expected, float) or (isinstance(expected, int) and isinstance(actual, float)):
        ok = isinstance(actual, int | float) and math.isclose(float(expected), float(actual), abs_tol=1e-6)
        return [] if ok else [f"{path}: expected {expected!r}, got {actual!r}"]
    return [] if expected == actual else [f"{path}: expected {expected!r}, got {actual!r}"]


def _llm_calls(turn_report) -> list[dict]:
    out = []
    for call in turn_report.calls:
        if call.derived:
            continue
        out.append(
            {"text": call.args.get("text", "")}
            if call.name == "(text)"
            else {"tool": call.name, "args": call.args}
        )
    return out


def compare_calls(expected: list[dict], actual: list[dict]) -> list[str]:
    wanted = [e for e in expected if not any(k in e for k in FAKE_ONLY)]
    if len(wanted) != len(actual):
        return [
            f"calls: expected {[e.get('tool', 'text') for e in wanted]}, "
            f"got {[a.get('tool', 'text') for a in actual]} ({actual})"
        ]
    problems = []
    for i, (e, a) in enumerate(zip(wanted, actual)):
        if "text" in e:
            if "text" not in a:
                problems.append(f"calls[{i}]: expected a text answer, got {a}")
            continue
        if a.get("tool") != e["tool"]:
            problems.append(f"calls[{i}]: expected {e['tool']}, got {a.get('tool')} {a.get('args')}")
            continue
        problems += matches(e.get("args") or {}, a.get("args") or {}, f"calls[{i}].{e['tool']}")
    return problems


# ---------------------------------------------------------------------------- checks


def _available(names: list[str]) -> list[str]:
    """Expected tool names, without the rendering ones when the renderer is not installed."""
    from chatstitch.tools.agent_render import renderer_available, video_available

    dropped = set() if renderer_available() else {"render_partners"}
    dropped |= set() if video_available() else {"make_video"}
    return [n for n in names if n not in dropped]


def check_turn(
    expect: dict, values: dict, previous: dict | None, interrupts: list, history: list[dict]
) -> list[str]:
    problems: list[str] = []
    turn = values.get("turn")
    scene = values.get("scene")
    reply = ""
    messages = values.get("messages") or []
    if messages and messages[-1].type == "ai":
        reply = str(messages[-1].content)
    if "interrupt" in expect:
        if not interrupts:
            return [f"expected an interrupt, the turn answered {reply!r}"]
        value = interrupts[0].value
        question = " ".join([str(value.get("question", "")), *map(str, value.get("options", []))])
        for fragment in expect["interrupt"]:
            if fragment.lower() not in question.lower():
                problems.append(f"interrupt question {question!r} lacks {fragment!r}")
        return problems
    if interrupts:
        return [f"unexpected interrupt: {interrupts[0].value}"]
    for fragment in expect.get("reply", []):
        if fragment.lower() not in reply.lower():
            problems.append(f"reply {reply!r} lacks {fragment!r}")
    plain = reply.replace("...", "").replace("e.g. ", "eg ").replace("i.e. ", "ie ")
    sentences = [s for s in plain.split(". ") if s.strip()]
    if len(sentences) > 2 and not expect.get("long_reply"):
        problems.append(f"reply has {len(sentences)} sentences: {reply!r}")
    if "error" in expect:
        if bool(turn.error) != bool(expect["error"]):
            problems.append(f"error: expected {expect['error']}, got {turn.error!r}")
    executed = turn.tool_names()
    if "executed" in expect and executed != _available(expect["executed"]):
        problems.append(f"executed: expected {expect['executed']}, got {executed}")
    for name in expect.get("not_executed", []):
        if name in executed:
            problems.append(f"{name} ran but must not")
    if "tool_calls_count" in expect and len(executed) != expect["tool_calls_count"] - (
        len(expect.get("executed", [])) - len(_available(expect.get("executed", [])))
    ):
        problems.append(f"expected {expect['tool_calls_count']} tool calls, got {executed}")
    if expect.get("scene_unchanged"):
        before = (previous or {}).get("scene") or Scene()
        if before.content() != (scene or Scene()).content():
            problems.append("the scene changed but must not")
        if ((previous or {}).get("artifacts") or {}) != (values.get("artifacts") or {}):
            problems.append(f"artifacts changed: {previous.get('artifacts')} -> {values.get('artifacts')}")
    if "scene_equals_turn" in expect:
        other = history[expect["scene_equals_turn"]]["scene"]
        if other.content() != scene.content():
            problems.append(f"scene differs from the scene after turn {expect['scene_equals_turn']}")
    if "rig" in expect:
        actual_rig = None if scene is None or scene.rig is None else scene.rig.id
        if actual_rig != expect["rig"]:
            problems.append(f"rig: expected {expect['rig']!r}, got {actual_rig!r}")
    if "partner_ids" in expect:
        ids = [] if scene is None else scene.partner_ids()
        if ids != [str(i) for i in expect["partner_ids"]]:
            problems.append(f"partner ids: expected {expect['partner_ids']}, got {ids}")
    for pid, fields in (expect.get("partners") or {}).items():
        partner = None if scene is None else scene.partner(str(pid))
        if partner is None:
            problems.append(f"partner {pid}: missing")
            continue
        problems += matches(fields, partner.model_dump(mode="json"), f"partner {pid}")
    for name in expect.get("artifacts", []):
        path = (values.get("artifacts") or {}).get(name)
        if not path or not Path(path).is_file():
            problems.append(f"artifact {name}: {path!r} is not a file")
    if "focus" in expect and (scene.focus if scene else None) != expect["focus"]:
        problems.append(f"focus: expected {expect['focus']!r}, got {scene.focus if scene else None!r}")
    if "error_contains" in expect:
        for fragment in expect["error_contains"]:
            if fragment.lower() not in (turn.error or "").lower():
                problems.append(f"error {turn.error!r} lacks {fragment!r}")
    return problems


# ---------------------------------------------------------------------------- the replay


class Replay:
    """``stub``: the running :class:`OpenAIStub` of ``mode="openai"`` (the provider's environment
    variables must point at it while the replay builds its graphs)."""

    def __init__(
        self, dialogue: dict, mode: str, artifact_dir: Path, workdir: Path, stub: OpenAIStub | None = None
    ):
        if (mode == "openai") != (stub is not None):
            raise ValueError("mode 'openai' replays through a stub, and only it")
        self.dialogue, self.mode, self.stub = dialogue, mode, stub
        self.context = replace(Context(), artifact_dir=artifact_dir, **(dialogue.get("context") or {}))
        self.sqlite_path = workdir / "sessions.sqlite" if dialogue.get("checkpointer") == "sqlite" else None
        self.fake = ScriptedToolModel(messages=iter(script_for(dialogue))) if mode == "fake" else None
        self.saver = None
        self.graph = self._build()
        self.config = {"configurable": {"thread_id": f"{dialogue['name']}-{mode}"}}

    def _build(self):
        if self.saver is not None and self.sqlite_path is not None:
            self.saver.conn.close()
        self.saver = (
            sqlite_checkpointer(self.sqlite_path) if self.sqlite_path else (self.saver or InMemorySaver())
        )
        model = self.fake if self.fake is not None else OPENAI_MODEL if self.stub is not None else "rules"
        return build_graph(model=model, checkpointer=self.saver, context=self.context)

    def run(self) -> list[str]:
        problems: list[str] = []
        history: list[dict] = []
        previous: dict | None = None
        seen_calls = 0
        for index, turn in enumerate(self.dialogue["turns"]):
            where = f"{self.dialogue['file']} turn {index} ({self.mode})"
            if self.mode == "rules" and "rules" in turn:
                turn = {**turn, **turn["rules"]}
            if turn.get("restart"):
                before = self.graph.get_state(self.config).values
                self.graph = self._build()
                forget_cached_panoramas()
                after = self.graph.get_state(self.config).values
                if before.get("scene") != after.get("scene") or before.get("artifacts") != after.get(
                    "artifacts"
                ):
                    problems.append(f"{where}: the scene did not survive the restart")
                history.append(after)
                previous = after
                continue
            if "resume" in turn:
                payload: Any = Command(resume=turn["resume"])
            else:
                payload = {"messages": [("user", turn["user"])]}
                seen_calls = 0
            self.graph.invoke(payload, self.config)
            snapshot = self.graph.get_state(self.config)
            values = snapshot.values
            interrupts = list(snapshot.interrupts)
            report = values.get("turn")
            actual = _llm_calls(report)[seen_calls:] if report is not None else []
            seen_calls += len(actual)
            if self.mode == "rules" and "calls" in turn:
                problems += [f"{where}: {p}" for p in compare_calls(turn["calls"], actual)]
            problems += [
                f"{where}: {p}"
                for p in check_turn(turn.get("expect") or {}, values, previous, interrupts, history)
            ]
            history.append(values)
            if not interrupts:
                previous = values
        if self.fake is not None or self.stub is not None:
            mismatches, leftover = (
                (self.fake.mismatches, len(list(self.fake.messages)))
                if self.fake is not None
                else (self.stub.problems, self.stub.leftover())
            )
            problems += [f"{self.dialogue['file']} ({self.mode}): {m}" for m in mismatches]
            if leftover:
                problems.append(
                    f"{self.dialogue['file']} ({self.mode}): {leftover} scripted answers were never asked for"
                )
        if self.sqlite_path is not None:
            self.saver.conn.close()
        return problems


def sqlite_rows(path: Path) -> int:
    with sqlite3.connect(path) as connection:
        return connection.execute("select count(*) from checkpoints").fetchone()[0]

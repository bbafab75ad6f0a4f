"""The graph's nodes: the paper's seven agents, plus dispatch, apply, undo/redo and the answer.

- ``task_manager``: the Task Management agent. Its LLM turns the user's command into one call of
  ``plan_tasks`` / ``ask_user`` / ``undo`` / ``redo`` / ``reply`` (validated against the pydantic
  schemas of ``tools.agent_tasks``; a malformed or schema-violating call is shown to the LLM
  once, then reported); its function sorts the sub-tasks by dependency (stitch, pose, box,
  asset, view, render), starts the turn on a draft copy of the scene and hands the first
  sub-task to its specialist (:func:`next_task`).
- one node per specialist (``background_stitching`` ... ``foreground_rendering``): its LLM turns
  the one instruction into typed tool arguments, and the calls run through that agent's
  ``ToolNode`` in the same step (every graph step costs LangGraph's bookkeeping).
- ``apply`` (run at the end of the specialist's step) merges the tool's scene patch into the draft, schedules
  the steps its change makes stale (a partner that moved is re-boxed, a re-stitch re-measures
  everyone) and hands on the next sub-task, or sends the error back to the LLM once, or fails the
  turn.
- ``clarify`` asks back with ``interrupt`` (resumed by ``Command(resume=answer)``).
- ``history`` undoes / redoes by restoring a scene from the thread's checkpoint history.
- ``compose`` draws the final image, commits the draft as the new scene revision and answers
  (``respond``, also a node of its own for turns that end before composing): one or two
  sentences, and the turn's working channels cleared.
"""

from __future__ import annotations

import contextvars
import functools
import json
import re
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from langchain_core.language_models import BaseChatModel
from langchain_core.messages import (
    AIMessage,
    BaseMessage,
    HumanMessage,
    RemoveMessage,
    SystemMessage,
    ToolMessage,
)
from langgraph.graph.message import REMOVE_ALL_MESSAGES
from langgraph.types import interrupt
from pydantic import ValidationError

from chatstitch.errors import ChatStitchError, validation_message
from chatstitch.graph.compose import compose
from chatstitch.graph.context import Context
from chatstitch.graph.rules_model import RulesChatModel
from chatstitch.graph.scene import Scene
from chatstitch.graph.state import (
    STAGE,
    CallRecord,
    Clarify,
    History,
    Task,
    TurnReport,
)
from chatstitch.graph.titles import AGENT_TITLES
from chatstitch.graph.tool_node import SerialToolNode
from chatstitch.tools.agent_common import Env, apply_patch, cars_phrase, drawn_as_box, no_model_words
from chatstitch.tools.agent_pose import facing_words
from chatstitch.tools.agent_render import renderer_available, video_available
from chatstitch.tools.agent_tasks import PLANNER_SCHEMAS, PlanArgs, planner_tools

FEEDBACK_PREFIX = "Tool call error:"
PLANNER_TOOLS = planner_tools()
CLEAR_WORK = [RemoveMessage(id=REMOVE_ALL_MESSAGES)]


class ModelError(ChatStitchError):
    """The LLM did not answer (timeout, network, provider error)."""


TRANSIENT_STATUS = frozenset({408, 409, 429, 500, 502, 503, 504, 529})
"""HTTP statuses of a provider error worth another try: timeouts, rate limits, overload, 5xx."""
TRANSIENT_ERRORS = frozenset({"APIConnectionError", "APITimeoutError"})  # the OpenAI and Anthropic SDKs
TIMEOUT_ERRORS = frozenset({"APITimeoutError", "TimeoutException", "TimeoutError"})  # the SDKs, httpx, Python
RETRY_DELAYS_S = (0.5, 1.0, 2.0)
"""Waits before each further try of a call whose retries the graph owns (see ``init_model``)."""


def transient(error: BaseException) -> bool:
    """Whether a provider error may pass on its own (a rate limit, an overloaded server, a dropped link)."""
    return getattr(error, "status_code", None) in TRANSIENT_STATUS or any(
        kind.__name__ in TRANSIENT_ERRORS for kind in type(error).__mro__
    )


def timed_out(error: BaseException) -> bool:
    """Whether a provider error is its client giving up waiting (its own timeout, not the graph's)."""
    return any(kind.__name__ in TIMEOUT_ERRORS for kind in type(error).__mro__)


def call_with_deadline(function: Callable[[threading.Event], Any], seconds: float) -> Any:
    """``function(abandoned)`` in this context, or ``TimeoutError`` after ``seconds``.

    A provider's client cannot be interrupted, so a call past its deadline runs on, abandoned, in
    its own daemon thread (a pool would queue the next calls behind the ones that hang, and make
    the process wait for them at exit); ``abandoned`` is set then, so that it tries no more.
    """
    outcome: dict[str, Any] = {}
    done, abandoned = threading.Event(), threading.Event()

    def run() -> None:
        try:
            outcome["value"] = function(abandoned)
        except BaseException as error:  # noqa: BLE001 - handed to the caller, which re-raises it
            outcome["error"] = error
        finally:
            done.set()

    thread = threading.Thread(target=contextvars.copy_context().run, args=(run,), daemon=True)
    thread.name = "chatstitch-llm"
    thread.start()
    if not done.wait(seconds):
        abandoned.set()
        raise TimeoutError(f"no answer within {seconds:g} s")
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def invoke_with_retries(
    call: Callable[[], Any], abandoned: threading.Event, *, deadline: float, delays: tuple[float, ...]
) -> Any:
    """``call()``, tried again after each of ``delays`` seconds following a transient error, while
    there is time before ``deadline`` (``time.monotonic()``) and the caller still waits."""
    for delay in (*delays, None):
        try:
            return call()
        except Exception as error:
            last_try = delay is None or time.monotonic() + delay >= deadline
            if last_try or not transient(error) or abandoned.is_set():
                raise
        if abandoned.wait(delay):
            raise TimeoutError("the caller stopped waiting")
    raise AssertionError("unreachable: the last try returns or raises")


def malformed_problem(bad: dict) -> str:
    """One line on a malformed tool call (an ``InvalidToolCall``), for the user and for the model's retry.

    Providers' parsers explain a call whose arguments are not JSON in paragraphs (langchain-openai:
    the raw arguments, the decoder's error, a troubleshooting link); the decoder's error is what
    helps the model write the call again."""
    error = str(bad.get("error") or "")
    decoder = re.search(r"JSONDecodeError:? ([^\n]+)", error)
    if not error or "not valid JSON" in error or decoder:
        detail = f" ({decoder.group(1).strip()[:160]})" if decoder else ""
        return f"malformed tool call: arguments are not valid JSON{detail}"
    return f"malformed tool call: {_first_line(error)}"


def feedback(problems: list[tuple[str | None, str]]) -> list[BaseMessage]:
    """Tell a model why its answer failed, where its provider expects it: each ``(call id, problem)``
    becomes that call's tool result with status "error" (OpenAI and Anthropic refuse a conversation
    that leaves a call of the model unanswered); problems of no call go in one user message."""
    answers: list[BaseMessage] = [
        ToolMessage(f"{FEEDBACK_PREFIX} {problem}", tool_call_id=call_id, status="error")
        for call_id, problem in problems
        if call_id
    ]
    loose = [problem for call_id, problem in problems if not call_id]
    return answers + ([HumanMessage(f"{FEEDBACK_PREFIX} {'; '.join(loose)}")] if loose else [])


@functools.cache
def load_prompt(agent: str) -> str:
    return (resources.files("chatstitch.prompts") / f"{agent}.md").read_text(encoding="utf-8")


def next_task(plan: list[Task]) -> dict:
    """The update that hands the plan's first sub-task to its specialist (``current`` None: compose).

    Planning and ``apply`` end with it instead of passing through a separate dispatch node: one
    graph step less per sub-task.
    """
    if not plan:
        return {"current": None, "plan": []}
    return {"current": plan[0], "plan": plan[1:], "work": CLEAR_WORK, "attempts": 0}


def hidden_partners(scene: Scene) -> dict:
    """Which partners count as 'hidden behind buildings', and the definition used (honestly)."""
    if scene.rig is not None and scene.rig.ground_truth is not None:
        return {
            "ids": [p.id for p in scene.partners if p.hidden],
            "definition": "partners that the rig's synthetic ground truth (scene.json, from rendered depth "
            "and segmentation) shows hidden behind a building; partners it does not know are not counted",
        }
    return {
        "ids": [p.id for p in scene.partners if p.visible],
        "definition": "this rig has no depth or segmentation to measure occlusion, so every partner whose "
        "box falls in a camera's field of view counts as possibly hidden",
    }


def with_own_colours(summary: dict, scene: Scene, bank: Callable[[], Any]) -> dict:
    """``summary`` (the scene's, for the prompts) with ``keeps_own_colours`` (the model's name) on each
    partner whose chosen model cannot be repainted: its colour is noted, not drawn."""
    chosen = {p.id: p.asset for p in scene.partners if p.asset is not None}
    if not chosen:  # no bank to load
        return summary
    assets = bank()
    known = set(assets.ids)  # an asset an older session chose may be gone from this bank
    entries = {asset: assets.get(asset) for asset in set(chosen.values()) if asset in known}
    kept = {i: entries[a].name for i, a in chosen.items() if a in entries and not entries[a].recolourable}
    partners = [
        {**p, "keeps_own_colours": kept[p["id"]]} if p["id"] in kept else p for p in summary["partners"]
    ]
    return {**summary, "partners": partners}


def context_block(ctx: Context, scene: Scene, history: History, bank: Callable[[], Any]) -> str:
    data = {
        "scene": with_own_colours(scene.summary(), scene, bank),
        "files": ctx.files.listing(),
        "capabilities": {"renderer": renderer_available(), "video": video_available()},
        "hidden": hidden_partners(scene),
        "last_tasks": [
            t.model_dump(include={"agent", "instruction", "partner_id"}) for t in history.last_tasks
        ],
        # after an undo (or a redo to another revision) the last change is no longer the newest one
        "last_change_correctable": correctable(history),
        "last_change": history.notes.get(history.lineage[-1]),
        "last_step": history.last_step,
    }
    if history.asked_about:
        data["asked_about"] = history.asked_about
    return "<context>\n" + json.dumps(data, separators=(",", ":")) + "\n</context>"


def returned_words(before: Scene, after: Scene, only: set[str] | None = None) -> list[str]:
    """What an undo, a redo or a correction gave back, said against the scene it left ('car 6 is white
    again', 'car 2 is back'); ``only``: about those partners alone."""
    old = {p.id: p for p in before.partners}
    out = []
    for partner in after.partners:
        if only is not None and partner.id not in only:
            continue
        was = old.pop(partner.id, None)
        name = f"car {partner.id}"
        if was is None:
            out.append(f"{partner.label()} is back")
            continue
        if partner.color != was.color:
            out.append(f"{name} is {partner.color or 'of no set colour'} again")
        if partner.asset != was.asset:
            out.append(f"{name} uses {'the ' + partner.asset if partner.asset else 'no'} model again")
        if partner.opacity != was.opacity:
            out.append(f"{name} has opacity {partner.opacity:.2f} again")
        if partner.shown != was.shown:
            out.append(f"{name} is {'in the picture' if partner.shown else 'out of the picture'} again")
        if partner.see_through != was.see_through:
            out.append(f"{name} is {'' if partner.see_through else 'no longer '}shown through the buildings")
        if partner.position != was.position:  # where it is now (a redo of one of several moves: not "back")
            out.append(f"{name} is {partner.distance_m or 0:.0f} m away")
        if (partner.heading_deg, partner.yaw_deg) != (was.heading_deg, was.yaw_deg):
            out.append(f"{name} {facing_words(partner.heading_deg, partner.yaw_deg)}")
    out += [f"{p.label()} is gone" for i, p in old.items() if only is None or i in only]
    return out


def _changes_words(count: int) -> str:
    """'the last change', 'the last 3 changes': what an undo or redo says it went through (the
    changes' own words follow in brackets: what they did, not what the scene is now)."""
    return "the last change" if count == 1 else f"the last {count} changes"


def taken_back_words(history: History, tasks: list[Task]) -> str:
    """What a correction says it took back: the whole last change, or (when it plans the rest of it
    again, as 'not car 4' after a change to two partners does) the part for some partners."""
    again = {(t.agent, t.instruction, t.partner_id) for t in tasks}
    last = {t.partner_id for t in history.last_tasks} - {None}
    kept = {t.partner_id for t in history.last_tasks if (t.agent, t.instruction, t.partner_id) in again}
    if kept and last - kept and "all" not in last:
        return f"took back the last change for {cars_phrase(sorted(last - kept))} (the rest of it stays)"
    return f"took back the last change ({history.notes.get(history.lineage[-1], 'the previous change')})"


def correctable(history: History) -> bool:
    """Whether the last tasks made the scene as it is now (what a correction takes back and re-aims)."""
    return bool(history.last_tasks) and history.last_tasks_revision == history.lineage[-1]


def tool_error_text(error: Exception) -> str:
    """One line for the LLM (and, if it gives up, the user) from any tool failure."""
    from langgraph.prebuilt.tool_node import ToolInvocationError

    if isinstance(error, ToolInvocationError):
        source = error.source
        if isinstance(source, ValidationError):
            parts = []
            for item in source.errors():
                loc = ".".join(str(p) for p in item.get("loc", ()) if p != "runtime")
                if loc == "" and item.get("loc") == ("runtime",):
                    continue
                message = str(item.get("msg", "invalid")).removeprefix("Value error, ")
                shown = (
                    f" = {item['input']!r}" if "input" in item and not isinstance(item["input"], dict) else ""
                )
                parts.append(f"{loc}{shown}: {message}" if loc else message)
            return f"Error: invalid arguments for {error.tool_name}: " + "; ".join(parts)
        return f"Error: {error.tool_name}: {source}"
    if isinstance(error, ValidationError):
        return "Error: " + validation_message(error, "arguments")
    if isinstance(error, ChatStitchError):
        return f"Error: {error}"
    return f"Error: internal error in the tool ({type(error).__name__}: {error})"


def _text(message: BaseMessage) -> str:
    content = message.content
    if isinstance(content, list):
        return " ".join(str(c.get("text", "")) if isinstance(c, dict) else str(c) for c in content)
    return str(content)


def _first_line(text: str) -> str:
    text = text.strip().removeprefix("Error:").strip()
    return text.splitlines()[0] if text else "no reason given"


@dataclass
class Agents:
    """Everything the nodes share: the environment, the models and the tools of each agent."""

    env: Env
    instances: dict[str, BaseChatModel] = field(default_factory=dict)
    tools: dict[str, list] = field(default_factory=dict)
    tool_nodes: dict[str, SerialToolNode] = field(default_factory=dict)  # one per specialist, over its tools
    graph: Any = None  # the compiled graph, for the checkpoint history (set by build_graph)
    _by_name: dict[tuple[str, float], BaseChatModel] = field(default_factory=dict)
    _bound: dict[tuple[str, int], Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ models
    def _given(self, agent: str, ctx: Context) -> BaseChatModel | None:
        """The model object the caller gave for this agent, if any (else the agent's model is named)."""
        if agent in self.instances:
            return self.instances[agent]
        if "*" in self.instances and agent not in ctx.models:
            return self.instances["*"]
        return None

    def model(self, agent: str, ctx: Context) -> BaseChatModel:
        given = self._given(agent, ctx)
        if given is not None:
            return given
        key = (ctx.model_name(agent), ctx.llm_timeout_s)  # the client's timeout is the graph's deadline
        if key not in self._by_name:
            from chatstitch.graph.graph import init_model

            self._by_name[key] = init_model(*key)
        return self._by_name[key]

    def owns_retries(self, agent: str, ctx: Context) -> bool:
        """Whether the graph retries this agent's model itself (a named model of a provider whose
        client it made with its deadline and no retries of its own)."""
        from chatstitch.graph.graph import owns_retries

        return self._given(agent, ctx) is None and owns_retries(ctx.model_name(agent))

    def bound(self, agent: str, ctx: Context, tools: list):
        """The agent's model with its tools bound (bound once per model: schemas are costly)."""
        model = self.model(agent, ctx)
        key = (agent, id(model))
        if key not in self._bound:
            self._bound[key] = model.bind_tools(tools)
        return self._bound[key]

    def call_model(
        self, agent: str, ctx: Context, messages: list[BaseMessage], tools: list, config
    ) -> AIMessage:
        model = self.bound(agent, ctx, tools)
        no_answer = f"the {AGENT_TITLES[agent]} model did not answer within {ctx.llm_timeout_s:g} s"
        try:
            if isinstance(self.model(agent, ctx), RulesChatModel):
                # the offline model is a few regexes in this process and cannot hang: no watchdog
                # thread, whose hand-off costs milliseconds per call on a busy machine
                result = model.invoke(messages, config)
            else:
                # retried here when the client was made without retries of its own
                call = functools.partial(
                    invoke_with_retries,
                    functools.partial(model.invoke, messages, config),
                    deadline=time.monotonic() + ctx.llm_timeout_s,
                    delays=RETRY_DELAYS_S if self.owns_retries(agent, ctx) else (),
                )
                try:
                    result = call_with_deadline(call, ctx.llm_timeout_s)
                except TimeoutError:
                    raise ModelError(no_answer) from None
        except ChatStitchError:
            raise
        except Exception as error:  # provider / network errors become one line for the user
            if timed_out(error) and self.owns_retries(agent, ctx):
                # its client has the graph's deadline as its timeout and may give up a moment
                # before the graph does: the same wait, told the same way
                raise ModelError(no_answer) from None
            raise ModelError(
                f"the {AGENT_TITLES[agent]} model failed ({type(error).__name__}: {error})"
            ) from None
        if not isinstance(result, AIMessage):
            raise ModelError(
                f"the {AGENT_TITLES[agent]} model returned {type(result).__name__}, not a message"
            )
        return result

    # ------------------------------------------------------------------ Task Management
    def task_manager(self, state: dict, config, runtime) -> dict:
        ctx = self.env.context(runtime)
        writer = runtime.stream_writer
        clarify: Clarify | None = state.get("clarify")
        continuing = clarify is not None and clarify.answer is not None
        scene: Scene = state.get("scene") or Scene()
        history: History = state.get("history") or History()
        artifacts = dict(state.get("artifacts") or {})
        update: dict[str, Any] = {}
        if continuing:
            turn: TurnReport = state["turn"]
            update["history"] = history.model_copy(update={"asked_about": []})  # read once, as below
        else:
            humans = [m for m in state.get("messages", []) if isinstance(m, HumanMessage)]
            command = _text(humans[-1]) if humans else ""
            turn = TurnReport(command=command)
            update.update(
                scene=scene,
                history=history.model_copy(update={"asked_about": []}),  # this command reads it, once
                artifacts=artifacts,
                draft=scene,
                draft_artifacts=dict(artifacts),
                plan=[],
                work=CLEAR_WORK,
                current=None,
                attempts=0,
                clarify=None,
            )
        writer({"agent": "task_management", "message": f"planning: {turn.command[:80]!r}"})
        if not turn.command.strip():
            return {
                **update,
                "turn": turn.model_copy(update={"notes": ["Please type a command."]}),
                "route": "respond",
            }
        messages: list[BaseMessage] = [
            SystemMessage(
                load_prompt("task_management")
                + "\n\n"
                + context_block(ctx, scene, history, functools.partial(self.env.bank, runtime))
            ),
            HumanMessage(turn.command),
        ]
        if continuing:
            messages += [AIMessage(clarify.question), HumanMessage(clarify.answer)]
            update["clarify"] = None
        calls = list(turn.calls)
        parsed = None
        for attempt in range(ctx.tool_retries + 1):
            try:
                response = self.call_model("task_management", ctx, messages, PLANNER_TOOLS, config)
            except ModelError as error:
                return {
                    **update,
                    "turn": turn.model_copy(update={"calls": calls, "error": str(error)}),
                    "route": "respond",
                }
            parsed, problems = self._parse_planner(response)
            for name, args, problem, _ in problems:
                calls.append(
                    CallRecord(agent="task_management", name=name, args=args, ok=False, error=problem)
                )
            if parsed is not None:
                calls.append(CallRecord(agent="task_management", name=parsed[0], args=parsed[2]))
                break
            retry = "Call exactly one of your tools, correctly."
            messages += [response, *feedback([(call_id, f"{p}. {retry}") for *_, p, call_id in problems])]
            summary = "; ".join(p for _, _, p, _ in problems)
            writer(
                {"agent": "task_management", "message": f"invalid answer ({summary}); attempt {attempt + 2}"}
            )
        if parsed is None:
            error = (
                f"the Task Management model gave no valid tool call ({calls[-1].error if calls else 'none'})"
            )
            return {
                **update,
                "turn": turn.model_copy(update={"calls": calls, "error": error}),
                "route": "respond",
            }
        name, args_model, _ = parsed
        turn = turn.model_copy(update={"calls": calls})
        if name == "reply":
            # "what colour is car 2?" then "make it yellow", "where are the trucks?" then "hide them":
            # what the question was about, with no revision to undo (nothing changed)
            about = [i for i in dict.fromkeys(args_model.about) if scene.partner(i) is not None]
            if len(about) == 1 and about[0] != scene.focus:
                update["scene"] = scene.model_copy(update={"focus": about[0]})
            if about:
                update["history"] = history.model_copy(update={"asked_about": about})
            return {
                **update,
                "turn": turn.model_copy(update={"notes": [args_model.text]}),
                "route": "respond",
            }
        if name == "ask_user":
            question = Clarify(question=args_model.question, options=list(args_model.options))
            # the command is planned again with the answer, from what it read the first time
            update["history"] = history
            return {**update, "turn": turn, "clarify": question, "route": "clarify"}
        if name in ("undo", "redo"):
            return {
                **update,
                "turn": turn.model_copy(update={"history": f"{name} {args_model.steps}"}),
                "route": "history",
            }
        assert isinstance(args_model, PlanArgs)
        tasks = sorted(
            (
                Task(agent=t.agent, instruction=t.instruction, partner_id=t.partner_id)
                for t in args_model.tasks
            ),
            key=lambda t: STAGE[t.agent],
        )
        draft, draft_artifacts = (
            update.get("draft", state.get("draft") or scene),
            update.get("draft_artifacts", state.get("draft_artifacts") or artifacts),
        )
        if args_model.revert_last:
            if len(history.lineage) < 2 or not correctable(history):
                error = "there is no earlier change to correct (an undo or redo ends what can be corrected)"
                return {**update, "turn": turn.model_copy(update={"error": error}), "route": "respond"}
            found = self._revision(config, history.lineage[-2])
            if found is None:
                error = "the previous scene is not in this session's history (no checkpointer?)"
                return {**update, "turn": turn.model_copy(update={"error": error}), "route": "respond"}
            draft, draft_artifacts = found
            named = {t.partner_id for t in tasks}  # what came back for the partners the tasks leave alone
            untouched = set() if "all" in named else {p.id for p in scene.partners} - named
            back = returned_words(scene, draft, only=untouched)
            said = taken_back_words(history, tasks) + ("; now " + "; ".join(back) if back else "")
            turn = turn.model_copy(update={"changes": [said]})
        writer(
            {
                "agent": "task_management",
                "message": "plan: " + " | ".join(f"{t.agent}: {t.instruction}" for t in tasks),
            }
        )
        turn = turn.model_copy(
            update={"tasks": tasks, "revert_last": args_model.revert_last, "answer": args_model.answer}
        )
        return {
            **update,
            "turn": turn,
            "draft": draft,
            "draft_artifacts": dict(draft_artifacts),
            **next_task(tasks),
            "route": "dispatch",
        }

    @staticmethod
    def _parse_planner(response: AIMessage):
        """((name, validated args, raw args) or None, [(name, args, problem, call id or None), ...])."""
        problems = []
        for bad in response.invalid_tool_calls or []:
            problems.append(
                (
                    bad.get("name") or "?",
                    {"raw": str(bad.get("args"))[:200]},
                    malformed_problem(bad),
                    bad.get("id"),
                )
            )
        for call in response.tool_calls or []:
            schema = PLANNER_SCHEMAS.get(call["name"])
            if schema is None:
                problems.append(
                    (
                        call["name"],
                        call.get("args") or {},
                        f"unknown tool {call['name']!r}; use one of " + ", ".join(PLANNER_SCHEMAS),
                        call.get("id"),
                    )
                )
                continue
            try:
                return (
                    call["name"],
                    schema.model_validate(call.get("args") or {}),
                    call.get("args") or {},
                ), problems
            except ValidationError as error:
                problems.append(
                    (
                        call["name"],
                        call.get("args") or {},
                        validation_message(error, call["name"]),
                        call.get("id"),
                    )
                )
        if not problems and not response.tool_calls:
            text = _text(response).strip()
            if text:  # a plain answer is a reply
                return (
                    "reply",
                    PLANNER_SCHEMAS["reply"].model_validate({"text": text[:1000]}),
                    {"text": text},
                ), problems
            problems.append(("(text)", {}, "the answer had neither a tool call nor text", None))
        return None, problems

    # ------------------------------------------------------------------ ask back
    def clarify(self, state: dict) -> dict:
        question: Clarify = state["clarify"]
        answer = interrupt({"question": question.question, "options": question.options})
        if isinstance(answer, dict):
            answer = answer.get("answer", "")
        return {"clarify": question.model_copy(update={"answer": str(answer)})}

    # ------------------------------------------------------------------ undo / redo
    def _snapshots(self, config) -> dict[int, tuple[Scene, dict]]:
        if self.graph is None or self.graph.checkpointer is None:
            return {}
        thread = {"configurable": {"thread_id": config["configurable"]["thread_id"], "checkpoint_ns": ""}}
        found: dict[int, tuple[Scene, dict]] = {}
        for snapshot in list(self.graph.get_state_history(thread)):
            scene = snapshot.values.get("scene")
            if isinstance(scene, Scene) and scene.revision not in found:
                found[scene.revision] = (scene, dict(snapshot.values.get("artifacts") or {}))
        return found

    def _revision(self, config, revision: int) -> tuple[Scene, dict] | None:
        return self._snapshots(config).get(revision)

    def history(self, state: dict, config, runtime) -> dict:
        turn: TurnReport = state["turn"]
        history: History = state.get("history") or History()
        verb, steps_text = (turn.history or "undo 1").split()
        steps = int(steps_text)
        lineage, redo = list(history.lineage), list(history.redo)
        if verb == "undo":
            steps = min(steps, len(lineage) - 1)
            if steps <= 0:
                return {"turn": turn.model_copy(update={"notes": ["There is nothing to undo."]})}
            undone = lineage[-steps:]
            lineage, redo = lineage[:-steps], redo + undone[::-1]
            target = lineage[-1]
            described = [history.notes.get(r, f"revision {r}") for r in undone[::-1]]
            change = f"undid {_changes_words(len(described))} ({'; '.join(described)})"
        else:
            steps = min(steps, len(redo))
            if steps <= 0:
                return {"turn": turn.model_copy(update={"notes": ["There is nothing to redo."]})}
            again = redo[-steps:][::-1]
            lineage, redo = lineage + again, redo[:-steps]
            target = lineage[-1]
            done = [history.notes.get(r, f"revision {r}") for r in again]
            change = f"redid {_changes_words(len(done))} ({'; '.join(done)})"
        # revision 0 is the empty scene a session starts from: no checkpoint holds it (one per turn)
        found = (Scene(), {}) if target == 0 else self._revision(config, target)
        if found is None:
            error = (
                "undo/redo needs a session store: build the graph with a checkpointer"
                if self.graph is None or self.graph.checkpointer is None
                else f"revision {target} is not in this session's checkpoints"
            )
            return {"turn": turn.model_copy(update={"error": error})}
        scene, artifacts = found
        current: Scene = state.get("scene") or Scene()
        now = returned_words(current, scene)
        if now:
            change += "; now " + "; ".join(now)
        before = {p.id: p for p in current.partners}
        touched = [p.id for p in scene.partners if before.get(p.id) != p]
        if len(touched) == 1:  # "it" is now the partner the undo or redo gave back or changed
            scene = scene.model_copy(update={"focus": touched[0]})
        runtime.stream_writer({"agent": "task_management", "message": f"{verb}: back to revision {target}"})
        return {
            "scene": scene,
            "artifacts": artifacts,
            "history": history.model_copy(update={"lineage": lineage, "redo": redo, "last_step": change}),
            "turn": turn.model_copy(update={"changes": [change]}),
        }

    # ------------------------------------------------------------------ specialists
    def specialist(self, agent: str):
        def run(state: dict, config, runtime) -> dict:
            ctx = self.env.context(runtime)
            task: Task = state["current"]
            runtime.stream_writer({"agent": agent, "message": task.instruction})
            if task.call is not None:  # a derived step: the calls are known exactly (no LLM)
                calls = [
                    {
                        "name": c["name"],
                        "args": dict(c["args"]),
                        "id": f"derived-{uuid.uuid4().hex[:8]}",
                        "type": "tool_call",
                    }
                    for c in task.call["calls"]
                ]
                return self.run_tools(agent, state, AIMessage(content="", tool_calls=calls), config, runtime)
            draft: Scene = state.get("draft") or Scene()
            known = context_block(
                ctx, draft, state.get("history") or History(), functools.partial(self.env.bank, runtime)
            )
            messages = [
                SystemMessage(load_prompt(agent) + "\n\n" + known),
                HumanMessage(task.instruction),
                *[m for m in state.get("work") or []],
            ]
            try:
                response = self.call_model(agent, ctx, messages, self.tools[agent], config)
            except ModelError as error:
                turn: TurnReport = state["turn"]
                return {"turn": turn.model_copy(update={"error": str(error)}), "route": "respond"}
            if response.tool_calls:
                return self.run_tools(agent, state, response, config, runtime)
            work = [*(state.get("work") or []), response]
            return self.after_tools({**state, "work": work}, [response], runtime)

        run.__name__ = agent
        return run

    def run_tools(self, agent: str, state: dict, ai: AIMessage, config, runtime) -> dict:
        """Run ``ai``'s tool calls through the agent's ToolNode and apply the results, in this step."""
        work = [*(state.get("work") or []), ai]
        results = self.tool_nodes[agent].results({**state, "work": work}, config, runtime)
        return self.after_tools({**state, "work": [*work, *results]}, [ai, *results], runtime)

    def after_tools(self, state: dict, new_work: list[BaseMessage], runtime) -> dict:
        """The update of a step that added ``new_work`` (already in ``state``) and then applied it."""
        # apply's work replaces the step's: cleared for a next sub-task, or with feedback for a retry
        return {"work": new_work, **self.apply(state, new_work, runtime)}

    def apply(self, state: dict, new_work: list[BaseMessage], runtime) -> dict:
        ctx = self.env.context(runtime)
        task: Task = state["current"]
        turn: TurnReport = state["turn"]
        work = list(state.get("work") or [])
        start = max(i for i, m in enumerate(work) if isinstance(m, AIMessage))
        ai: AIMessage = work[start]
        results = work[start + 1 :]
        calls = list(turn.calls)
        errors: list[str] = []
        by_id = {r.tool_call_id: r for r in results if isinstance(r, ToolMessage)}
        for call in ai.tool_calls:
            result = by_id.get(call["id"])
            ok = result is not None and result.status != "error"
            problem = None if ok else (_first_line(_text(result)) if result is not None else "no result")
            args = {k: v for k, v in (call.get("args") or {}).items() if k != "runtime"}
            calls.append(
                CallRecord(
                    agent=task.agent, name=call["name"], args=args, ok=ok, derived=task.derived, error=problem
                )
            )
            if not ok:
                errors.append(problem)
        malformed: list[tuple[str | None, str]] = []  # (call id, problem): answered if the model retries
        for bad in ai.invalid_tool_calls or []:
            problem = malformed_problem(bad)
            malformed.append((bad.get("id"), f"{bad.get('name') or '?'}: {problem}. Call the tool again."))
            calls.append(
                CallRecord(
                    agent=task.agent,
                    name=bad.get("name") or "?",
                    args={"raw": str(bad.get("args"))[:200]},
                    ok=False,
                    error=problem,
                )
            )
            errors.append(problem)
        title = AGENT_TITLES[task.agent]
        if not ai.tool_calls and not ai.invalid_tool_calls:  # the agent declined in words
            text = _text(ai).strip() or "it made no tool call"
            calls.append(
                CallRecord(agent=task.agent, name="(text)", args={"text": text[:300]}, ok=False, error=text)
            )
            previous = next(
                (c.error for c in reversed(turn.calls) if c.agent == task.agent and not c.ok), None
            )
            reason = previous or _first_line(text.removeprefix("I cannot do that:"))
            return {
                "turn": turn.model_copy(update={"calls": calls, "error": f"{title}: {reason}"}),
                "route": "respond",
                "plan": [],
            }
        if errors:
            attempts = int(state.get("attempts") or 0) + 1
            if attempts <= ctx.tool_retries and not task.derived:
                runtime.stream_writer(
                    {"agent": task.agent, "message": f"tool error, back to its model once: {errors[0]}"}
                )
                return {
                    "turn": turn.model_copy(update={"calls": calls}),
                    "attempts": attempts,
                    "route": task.agent,
                    "work": [*new_work, *feedback(malformed)],
                }
            return {
                "turn": turn.model_copy(update={"calls": calls, "error": f"{title}: {errors[0]}"}),
                "route": "respond",
                "plan": [],
            }
        draft: Scene = state.get("draft") or Scene()
        before = draft
        draft_artifacts = dict(state.get("draft_artifacts") or {})
        changes, notes = list(turn.changes), list(turn.notes)
        for call in ai.tool_calls:
            result = by_id[call["id"]]
            payload = result.artifact or {}
            draft = apply_patch(draft, payload.get("ops", []))
            draft_artifacts.update(payload.get("artifacts", {}))
            if not task.derived:  # derived steps are summed up once, in compose
                changes += [c for c in payload.get("changes", []) if c not in changes]
            notes += [n for n in payload.get("notes", []) if n not in notes]
        plan = self._stale_steps(list(state.get("plan") or []), before, draft)
        plan, skipped = self._past_removals(plan, calls, draft)
        notes += [n for n in skipped if n not in notes]
        return {
            "turn": turn.model_copy(update={"calls": calls, "changes": changes, "notes": notes}),
            "draft": draft,
            "draft_artifacts": draft_artifacts,
            **next_task(plan),
            "route": "dispatch",
        }

    @staticmethod
    def _past_removals(
        plan: list[Task], calls: list[CallRecord], draft: Scene
    ) -> tuple[list[Task], list[str]]:
        """The plan without its next steps for partners this turn removed, and a note for each.

        A plan may ask for a removal and, later in stage order, for another change to the same
        partner ("make car 3 yellow and remove it"): the removal runs first, and the rest cannot be
        done. Checked step by step, so a partner placed again in the same turn keeps its steps.
        """
        removed = {str(c.args.get("partner_id")) for c in calls if c.ok and c.name == "remove_partner"}
        notes = []
        while plan and plan[0].partner_id in removed and draft.partner(plan[0].partner_id) is None:
            notes.append(f"not done, as car {plan[0].partner_id} was removed: {plan[0].instruction}")
            plan = plan[1:]
        return plan, notes

    @staticmethod
    def _stale_steps(plan: list[Task], before: Scene, after: Scene) -> list[Task]:
        """The plan plus the derived steps the last change made necessary (in dependency order)."""
        added: list[Task] = []

        def covers(task: Task, pid: str) -> bool:
            ids = {task.partner_id} | {
                str(c["args"].get("partner_id")) for c in (task.call or {}).get("calls", [])
            }
            return bool(ids & {pid, "all"})

        def planned(agent: str, pid: str) -> bool:
            return any(t.agent == agent and covers(t, pid) for t in plan + added)

        def derive(agent: str, pid: str, name: str, why: str) -> None:
            """Schedule ``name(partner_id=pid)``; calls of one tool share one step (one AIMessage)."""
            if planned(agent, pid):
                return
            call = {"name": name, "args": {"partner_id": pid}}
            for index, task in enumerate(added):
                if task.agent == agent and task.call and task.call["calls"][0]["name"] == name:
                    calls = [*task.call["calls"], call]
                    ids = ", ".join(str(c["args"]["partner_id"]) for c in calls)
                    added[index] = task.model_copy(
                        update={
                            "call": {"calls": calls},
                            "instruction": f"{why.split(' partner')[0]} partners {ids}.",
                        }
                    )
                    return
            added.append(Task(agent=agent, instruction=why, partner_id=pid, call={"calls": [call]}))

        if after.panorama_key != before.panorama_key and before.panorama_key is not None:
            for partner in after.partners:  # a new panorama: every measurement on the old one is stale
                if partner.marked:
                    derive(
                        "relative_pose",
                        partner.id,
                        "locate_partner",
                        f"Re-measure partner {partner.id} (new panorama).",
                    )
                if partner.boxed:
                    derive(
                        "perspective",
                        partner.id,
                        "measure_box",
                        f"Re-box partner {partner.id} (new panorama).",
                    )
                if partner.view is not None:
                    derive(
                        "view_change",
                        partner.id,
                        "compute_view",
                        f"Re-compute the view of partner {partner.id}.",
                    )
        old = {p.id: p for p in before.partners}
        for partner in after.partners:
            if partner.source not in ("user", "relative") and not partner.boxed:  # loaded from a file
                derive(
                    "perspective",
                    partner.id,
                    "measure_box",
                    f"Box partner {partner.id} (from {partner.source}).",
                )
            was = old.get(partner.id)
            if was is None:
                continue
            pose = (was.position, was.heading_deg, was.yaw_deg) != (
                partner.position,
                partner.heading_deg,
                partner.yaw_deg,
            )
            if pose and partner.boxed:
                derive("perspective", partner.id, "measure_box", f"Re-box partner {partner.id} (it moved).")
            if pose and partner.view is not None:
                derive(
                    "view_change", partner.id, "compute_view", f"Re-compute the view of partner {partner.id}."
                )
        if renderer_available():
            for partner in after.partners:
                if not partner.drawn_through:
                    continue
                was = old.get(partner.id)
                looks = (
                    "shown",
                    "see_through",
                    "asset",
                    "rgb",
                    "opacity",
                    "view",
                    "position",
                    "heading_deg",
                    "yaw_deg",
                    "length_m",
                    "width_m",
                    "height_m",
                )
                changed = (
                    was is None
                    or after.panorama_key != before.panorama_key
                    or any(getattr(was, name) != getattr(partner, name) for name in looks)
                )
                if changed:
                    derive(
                        "foreground_rendering", partner.id, "render_partners", f"Render partner {partner.id}."
                    )
        return sorted(plan + added, key=lambda t: STAGE[t.agent])

    # ------------------------------------------------------------------ the end of a turn
    def compose(self, state: dict, runtime) -> dict:
        turn: TurnReport = state["turn"]
        scene: Scene = state.get("scene") or Scene()
        draft: Scene = state.get("draft") or scene
        history: History = state.get("history") or History()
        artifacts = dict(state.get("draft_artifacts") or state.get("artifacts") or {})
        store = self.env.store(runtime)
        try:
            path, drawn = compose(store, draft, lambda: self.env.bank(runtime))
        except Exception as error:  # the scene is not committed: the turn fails as a whole
            detail = error if isinstance(error, ChatStitchError) else f"{type(error).__name__}: {error}"
            failed = turn.model_copy(update={"error": f"composing the image failed ({detail})"})
            return self.respond({"turn": failed})
        if path is not None:
            artifacts["composite"] = path
            if drawn:
                runtime.stream_writer({"agent": "foreground_rendering", "message": f"composed {path}"})
        notes = list(turn.notes)
        # how a look change shows is worth saying only when something did change
        touched = {c.agent for c in turn.calls if c.ok and turn.changes} & {
            "asset_management",
            "view_change",
            "foreground_rendering",
        }
        if touched and not renderer_available():
            notes.append(
                "3D rendering is not available in this build, so the image shows the partners marked and "
                "boxed; model, colour, view and see-through settings are kept for the renderer"
            )
        elif touched and not any(c.ok and c.name in PLACING_TOOLS for c in turn.calls):
            # said when the user asked for a look a box cannot show, not for each new partner's model
            changed_ids = {str(c.args.get("partner_id")) for c in turn.calls if c.ok and _asks_a_look(c)}
            everyone = "all" in changed_ids
            plain = [
                p.id
                for p in draft.partners
                if (everyone or p.id in changed_ids) and p.shown and not p.see_through
            ]
            bank, by_id = self.env.bank(runtime), {p.id: p for p in draft.partners}
            boxed = [i for i in plain if drawn_as_box(bank, by_id[i])]  # a motorbike: a box even so
            plain = [i for i in plain if i not in boxed]
            if plain:
                notes.append(
                    f"{cars_phrase(plain)} {'is' if len(plain) == 1 else 'are'} drawn as a box; the 3D "
                    "model, colour and opacity show when shown through the buildings"
                )
            notes += [f"{cars_phrase([i])} is drawn as its box: {no_model_words(by_id[i])}" for i in boxed]
        taken_out = [  # changed while out of the picture: the user would see nothing change
            p.id
            for p in draft.partners
            if not p.shown
            and any(
                c.ok and str(c.args.get("partner_id")) == p.id and "shown" not in c.args for c in turn.calls
            )
        ]
        if taken_out:  # the first note: the answer says one, and a change nobody sees matters most
            verb = "is" if len(taken_out) == 1 else "are"
            notes.insert(
                0,
                f"{cars_phrase(taken_out)} {verb} out of the picture, so this does not show; 'show car "
                f"{taken_out[0]} again' draws it",
            )
        named = {t.partner_id for t in turn.tasks if t.partner_id and t.partner_id != "all"}
        if len(named) == 1 and draft.partner(next(iter(named))) is not None:
            draft = draft.model_copy(update={"focus": next(iter(named))})  # "it" is now that partner
        changes = list(turn.changes) + derived_summary(turn, draft)
        update: dict[str, Any] = {
            "artifacts": artifacts,
            "turn": turn.model_copy(update={"notes": notes, "changes": changes}),
        }
        unfocused = {"revision", "focus"}
        if draft.model_dump(exclude=unfocused) != scene.model_dump(exclude=unfocused) or turn.revert_last:
            revision = history.next_revision
            lineage = history.lineage[:-1] if turn.revert_last else list(history.lineage)
            own = changes[1:] if turn.revert_last else changes  # a correction's note is its own change
            more = f"; and {len(own) - 2} more" if len(own) > 2 else ""
            summary = ("; ".join(own[:2]) + more) or turn.command[:60]
            update["scene"] = draft.model_copy(update={"revision": revision})
            update["history"] = history.model_copy(
                update={
                    "lineage": [*lineage, revision],
                    "redo": [],
                    "next_revision": revision + 1,
                    "last_tasks": [t for t in turn.tasks if not t.derived],
                    "last_tasks_revision": revision,
                    "notes": {**history.notes, revision: summary},
                    "last_step": None,
                }
            )
        elif draft.focus != scene.focus:  # only what "it" means changed: no new revision to undo
            update["scene"] = scene.model_copy(update={"focus": draft.focus})
        return {**update, **self.respond(update)}

    def respond(self, state: dict) -> dict:
        turn: TurnReport = state["turn"]
        text = answer_text(turn)
        return {
            "messages": [AIMessage(content=text, name="chatstitch")],
            "plan": [],
            "work": CLEAR_WORK,
            "current": None,
            "draft": None,
            "draft_artifacts": None,
            "clarify": None,
            "turn": turn,
        }


PLACING_TOOLS = frozenset({"place_partner_gps", "place_partner_relative", "load_partners_file"})


def _asks_a_look(call: CallRecord) -> bool:
    """A colour, a model or an opacity: what only a partner drawn with its 3D model shows."""
    opacity = call.name == "set_render_style" and bool({"opacity", "opacity_change"} & set(call.args))
    return call.name in ("set_colour", "choose_asset") or opacity


DERIVED_VERBS = {
    "locate_partner": "re-measured",
    "measure_box": "boxed",
    "compute_view": "updated the view of",
    "render_partners": "rendered",
}


def derived_summary(turn: TurnReport, scene: Scene | None = None) -> list[str]:
    """One phrase per kind of derived step this turn ran ('boxed cars 1, 2 and 3')."""
    done: dict[str, list[str]] = {}
    for call in turn.calls:
        if call.derived and call.ok and call.name in DERIVED_VERBS:
            ident = str(call.args.get("partner_id"))
            partner = None if scene is None else scene.partner(ident)
            if call.name == "render_partners" and partner is not None and not partner.rendered:
                continue  # its note says why it was not drawn
            if ident not in done.setdefault(call.name, []):
                done[call.name].append(ident)
    return [f"{DERIVED_VERBS[name]} {cars_phrase(ids)}" for name, ids in done.items()]


def _sentence(parts: list[str]) -> str:
    text = "; ".join(p.rstrip(".") for p in parts if p)
    return (text[:1].upper() + text[1:] + ".") if text else ""


def answer_text(turn: TurnReport) -> str:
    """One or two sentences: what changed (or why nothing did), then the most useful note; the
    answer to a question asked with the command first ('what colour is car 2? make it red')."""
    if turn.error:
        return f"That did not work: {turn.error.rstrip('.')}. Nothing was changed."
    said = _what_changed(turn)
    return f"{turn.answer.rstrip()} {said}" if turn.answer else said


def _what_changed(turn: TurnReport) -> str:
    if turn.changes:
        # five are said in full: "and 1 more change" would hide one that fits in the same words; of
        # more, the first two and the last two (the see-through and render a command ends with)
        shown = (
            turn.changes
            if len(turn.changes) <= 5
            else [*turn.changes[:2], *turn.changes[-2:], f"and {len(turn.changes) - 4} more changes"]
        )
        first = _sentence(shown)
        return first if not turn.notes else f"{first} {_sentence(turn.notes[:1])}"
    if turn.notes:
        if len(turn.notes) > 1:
            return _sentence(turn.notes[:2])
        note = turn.notes[0]  # often the model's own words (a question, several sentences): kept
        return note[:1].upper() + note[1:] + ("" if note.rstrip().endswith((".", "?", "!")) else ".")
    return "Nothing changed: the scene already looks like that."

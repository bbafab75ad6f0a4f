"""Task Management agent's tools: decompose a command, ask back, undo / redo, or just answer.

These schemas are bound to the Task Management LLM; the graph validates its calls against them
(a schema violation goes back to the LLM once) and then routes: ``plan_tasks`` to the
specialists in dependency order, ``ask_user`` to an interrupt, ``undo``/``redo`` to the
checkpoint history, ``reply`` straight to the answer.
"""

from __future__ import annotations

from langchain_core.tools import StructuredTool
from pydantic import BaseModel, ConfigDict, Field

from chatstitch.graph.state import AgentName


class _Args(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class SubTask(_Args):
    agent: AgentName = Field(description="the specialist that does this step")
    instruction: str = Field(min_length=1, max_length=400, description="one concise instruction for it")
    partner_id: str | None = Field(default=None, max_length=40, description="the partner it is about, if any")


class PlanArgs(_Args):
    tasks: list[SubTask] = Field(min_length=1, max_length=60, description="the sub-tasks, any order")
    answer: str | None = Field(
        default=None,
        max_length=1000,
        description="the answer to a question asked together with the command ('what colour is car 2? make "
        "it red'), read from the context; said before the changes",
    )
    revert_last: bool = Field(
        default=False, description="true for a correction: undo the previous turn first, then run these"
    )


class AskArgs(_Args):
    question: str = Field(min_length=1, max_length=300)
    options: list[str] = Field(default_factory=list, max_length=30)


class StepsArgs(_Args):
    steps: int = Field(default=1, ge=1, le=50)


class ReplyArgs(_Args):
    text: str = Field(min_length=1, max_length=1000)
    about: list[str] = Field(
        default_factory=list,
        max_length=60,
        description="the ids of the partners the answer is about: 'it' (one) or 'them' (several) next",
    )


def _noop(**_: object) -> str:  # the graph acts on the validated arguments, not on a return value
    return "ok"


PLANNER_SCHEMAS: dict[str, type[_Args]] = {
    "plan_tasks": PlanArgs,
    "ask_user": AskArgs,
    "undo": StepsArgs,
    "redo": StepsArgs,
    "reply": ReplyArgs,
}

_DESCRIPTIONS = {
    "plan_tasks": "Split the user's command into sub-tasks for the specialist agents.",
    "ask_user": "Ask the user a question back when the command is ambiguous (e.g. which partner).",
    "undo": "Undo the last change(s) to the scene.",
    "redo": "Redo change(s) that were undone.",
    "reply": "Answer the user without changing the scene (help, unsupported requests, nonsense).",
}


def planner_tools() -> list[StructuredTool]:
    return [
        StructuredTool.from_function(_noop, name=name, description=_DESCRIPTIONS[name], args_schema=schema)
        for name, schema in PLANNER_SCHEMAS.items()
    ]

"""The graph's state: the conversation, the scene, the plan of the current turn and the artifacts.

``messages`` is what the user sees (user turns and one answer per turn); ``work`` is the current
specialist's scratch conversation (its instruction, its tool calls, the tool results), emptied
for every sub-task. ``draft`` is the scene the specialists edit during a turn: it becomes
``scene`` only when the whole turn succeeded, so a failed turn leaves the scene exactly as it was.
Arrays and images never enter the state: ``artifacts`` holds paths in the content-addressed
store and the scene holds the panorama's content address.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from langchain_core.messages import AnyMessage
from langgraph.graph.message import add_messages
from pydantic import BaseModel, ConfigDict, Field
from typing_extensions import TypedDict

from chatstitch.graph.scene import Scene

AgentName = Literal[
    "background_stitching",
    "relative_pose",
    "perspective",
    "asset_management",
    "view_change",
    "foreground_rendering",
]
"""The specialist agents, in their dependency order (a plan is sorted by this order)."""

AGENTS: tuple[str, ...] = AgentName.__args__  # type: ignore[attr-defined]
ALL_AGENTS: tuple[str, ...] = ("task_management", *AGENTS)
STAGE = {name: rank for rank, name in enumerate(AGENTS)}


class Task(BaseModel):
    """One sub-task of a command, for one specialist.

    ``instruction`` is the sentence the specialist's LLM turns into tool arguments; a derived task
    (a step that must be re-run because an earlier one changed, e.g. re-boxing a partner that
    moved) carries its exact ``call`` instead and does not need the LLM.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    agent: AgentName
    instruction: str = Field(min_length=1, max_length=400)
    partner_id: str | None = None
    call: dict[str, Any] | None = Field(
        default=None, description="{'calls': [{'name': tool, 'args': {...}}, ...]}, run in one ToolNode step"
    )

    @property
    def derived(self) -> bool:
        return self.call is not None


class CallRecord(BaseModel):
    """A tool call an agent made this turn (or its plain-text answer, as name '(text)')."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    agent: str
    name: str
    args: dict[str, Any] = Field(default_factory=dict)
    ok: bool = True
    derived: bool = False
    error: str | None = None


class TurnReport(BaseModel):
    """What the current (or last) turn did: calls, changes, notes for the answer, the error."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    command: str = ""
    calls: list[CallRecord] = Field(default_factory=list)
    changes: list[str] = Field(default_factory=list)
    notes: list[str] = Field(default_factory=list)
    error: str | None = None
    history: str | None = Field(default=None, description="'undo N' / 'redo N' when the turn did that")
    revert_last: bool = False
    tasks: list[Task] = Field(default_factory=list, description="the tasks the planner made")
    answer: str | None = Field(
        default=None, description="the planner's answer to a question asked with the command"
    )

    def tool_names(self, *, executed_only: bool = True) -> list[str]:
        """Names of the specialist tools run this turn (successful ones unless told otherwise)."""
        return [
            c.name
            for c in self.calls
            if c.agent != "task_management" and c.name != "(text)" and (c.ok or not executed_only)
        ]


class History(BaseModel):
    """The revisions of the current branch of scenes (the scenes themselves live in checkpoints)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    lineage: list[int] = Field(default_factory=lambda: [0])
    redo: list[int] = Field(default_factory=list)
    next_revision: int = 1
    last_tasks: list[Task] = Field(default_factory=list)
    last_tasks_revision: int | None = Field(
        default=None, description="the revision the last tasks made; a correction needs it to be current"
    )
    notes: dict[int, str] = Field(default_factory=dict, description="revision -> what that change did")
    last_step: str | None = Field(
        default=None, description="what the last undo or redo did; None when the last step was a change"
    )
    asked_about: list[str] = Field(
        default_factory=list,
        description="the partners the answer to the last command, a question, was about: 'it' or 'them' next",
    )


class Clarify(BaseModel):
    """A question the Task Management agent asked back (the interrupt payload) and its answer."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    question: str
    options: list[str] = Field(default_factory=list)
    answer: str | None = None


class InputState(TypedDict):
    messages: Annotated[list[AnyMessage], add_messages]


class OutputState(TypedDict, total=False):
    """What ``graph.invoke`` returns: the per-turn working channels stay inside (``get_state`` has all)."""

    messages: Annotated[list[AnyMessage], add_messages]
    scene: Scene
    artifacts: dict[str, str]
    turn: TurnReport
    history: History
    clarify: Clarify | None


class State(TypedDict, total=False):
    messages: Annotated[list[AnyMessage], add_messages]
    scene: Scene
    plan: list[Task]
    artifacts: dict[str, str]
    # per-turn working channels
    draft: Scene
    draft_artifacts: dict[str, str]
    work: Annotated[list[AnyMessage], add_messages]
    current: Task | None
    attempts: int
    turn: TurnReport
    history: History
    clarify: Clarify | None
    route: str

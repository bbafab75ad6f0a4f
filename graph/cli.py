"""``chatstitch chat``: talk to the surround view in a terminal (the lead registers :func:`chat`).

Each conversation is a thread in a SQLite session store on disk (``--db``); the same ``--thread``
later (or after a crash) resumes the scene where it was. Progress events that the agents emit
(LangGraph's ``custom`` stream mode) are printed as they work, on stderr. Questions the Task
Management agent asks back (an ``interrupt``) are answered on the next line.

    chatstitch chat                                  # REPL, offline rules model
    chatstitch chat --thread demo -m "stitch the sample street" -m "make it blue"
    chatstitch chat --model openai:gpt-4.1-mini --file my_rig/rig.json
"""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import typer

from chatstitch.cli_errors import user_errors
from chatstitch.errors import InputError

EXIT_WORDS = {"quit", "exit", ":q", "bye"}


def default_db() -> Path:
    from chatstitch.graph.context import default_artifact_dir

    return default_artifact_dir().parent / "sessions.sqlite"


def _lines(messages: list[str] | None) -> Iterator[str]:
    if messages:
        yield from messages
        return
    while True:
        try:
            yield input("you> ")
        except EOFError:
            return


def _progress(event: Any, quiet: bool) -> None:
    if quiet or not isinstance(event, dict):
        return
    agent = str(event.get("agent", "")).replace("_", " ")
    typer.echo(f"  [{agent}] {event.get('message', '')}", err=True)


def run_turn(graph, payload, config: dict, quiet: bool) -> tuple[str | None, dict | None]:
    """Stream one turn; returns (answer, interrupt payload or None)."""
    for mode, chunk in graph.stream(payload, config, stream_mode=["custom", "updates"]):
        if mode == "custom":
            _progress(chunk, quiet)
    snapshot = graph.get_state(config)
    if snapshot.interrupts:
        return None, dict(snapshot.interrupts[0].value)
    messages = snapshot.values.get("messages") or []
    answer = str(messages[-1].content) if messages and messages[-1].type == "ai" else None
    return answer, None


@user_errors
def chat(
    model: Annotated[
        str,
        typer.Option(
            "--model", help="'rules' (offline, default) or an init_chat_model name, e.g. openai:gpt-4.1"
        ),
    ] = "rules",
    thread: Annotated[
        str, typer.Option("--thread", help="conversation id; the same id resumes it")
    ] = "default",
    db: Annotated[
        Path | None,
        typer.Option("--db", help="SQLite session store (default ~/.cache/chatstitch/sessions.sqlite)"),
    ] = None,
    file: Annotated[
        list[Path] | None, typer.Option("--file", help="allow this rig or partners JSON file (repeatable)")
    ] = None,
    artifacts: Annotated[
        Path | None,
        typer.Option("--artifacts", help="artifact store folder (default ~/.cache/chatstitch/artifacts)"),
    ] = None,
    message: Annotated[
        list[str] | None, typer.Option("--message", "-m", help="send these messages in order, then exit")
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="do not print the agents' progress")] = False,
) -> None:
    """Chat with the surround view: stitch, mark and box partners, change them, undo, resume later."""
    from langgraph.types import Command

    from chatstitch.graph.context import Context, FileRegistry
    from chatstitch.graph.graph import build_graph, sqlite_checkpointer

    if artifacts is not None and artifacts.exists() and not artifacts.is_dir():
        raise InputError(f"--artifacts {artifacts}: a file, not a folder")
    if artifacts is not None:  # found now, not at the first stitch as a tool's internal error
        try:
            artifacts.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=artifacts):
                pass
        except OSError as error:
            raise InputError(
                f"--artifacts {artifacts}: cannot write there ({error.strerror or error})"
            ) from None
    registry = FileRegistry.with_samples(list(file or []))
    context = Context(files=registry, **({"artifact_dir": artifacts} if artifacts else {}))
    saver = sqlite_checkpointer(db or default_db())
    graph = build_graph(model=model, checkpointer=saver, context=context)
    config = {"configurable": {"thread_id": thread}}
    existing = graph.get_state(config)
    pending = dict(existing.interrupts[0].value) if existing.interrupts else None
    scene = existing.values.get("scene")
    if scene is not None:
        typer.echo(
            f"resumed thread {thread!r}: rig {scene.rig.id if scene.rig else 'none'}, "
            f"{len(scene.partners)} partners (revision {scene.revision})",
            err=True,
        )
    if pending and not message:
        typer.echo(f"chatstitch> {pending.get('question')}")
    elif pending:  # the first message below is taken as the answer: say so
        typer.echo(f"waiting for an answer to: {pending.get('question')}", err=True)
    interactive = not message and sys.stdin.isatty()
    if interactive:
        typer.echo(
            "Type a command (e.g. 'stitch the surround view from the sample street'); 'quit' ends.", err=True
        )
    try:
        for line in _lines(message):
            text = line.strip()
            if not text and not message:  # a blank line typed or piped is no turn
                continue
            if text.lower() in EXIT_WORDS:
                break
            if message:
                typer.echo(f"you> {text}")
            if pending and not graph.get_state(config).interrupts:  # answered from another session
                typer.echo("(that question was answered elsewhere; this is a new command)", err=True)
                pending = None
            payload: Any = Command(resume=text) if pending else {"messages": [("user", text)]}
            try:
                answer, pending = run_turn(graph, payload, config, quiet)
            except Exception as error:  # a bug must not end the session; the scene is as it was
                typer.echo(
                    f"chatstitch> That did not work: internal error ({type(error).__name__}: {error}). "
                    "Nothing was changed."
                )
                pending = None
                continue
            if pending:
                options = pending.get("options") or []
                typer.echo(
                    f"chatstitch> {pending.get('question')}"
                    + (f" [{' / '.join(options)}]" if options else "")
                )
                continue
            typer.echo(f"chatstitch> {answer}")
            values = graph.get_state(config).values
            composite = (values.get("artifacts") or {}).get("composite")
            if composite and not quiet:
                typer.echo(f"  image: {composite}", err=True)
    finally:
        saver.conn.close()

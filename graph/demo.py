"""``chatstitch demo``: the conversation in a browser (Gradio 6 Blocks).

Each browser session gets its own thread id (a uuid in ``gr.State``), its own artifact folder and
its own file allow-list; uploads are unpacked into the session's folder (:mod:`.uploads`), and the
folder is removed when the session ends (tab closed / state expired) or the app exits. The agents'
progress (LangGraph ``custom`` stream events) shows as step cards while the graph runs.

    chatstitch demo                         # http://127.0.0.1:7860, offline rules model
    chatstitch demo --host 0.0.0.0 --port 8080 --model openai:gpt-4.1-mini
    python -m chatstitch.graph.demo         # the same, without the console script
"""

import atexit
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import typer

from chatstitch.cli_errors import user_errors
from chatstitch.errors import ChatStitchError
from chatstitch.graph.titles import AGENT_TITLES

EXAMPLES = [
    "Stitch the surround view from the sample street",
    "load partners from samples/street/partners.json",
    "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: "
    "mark it and box it",
    "show me car 7 through the building",
    "make it blue",
    "add a white sedan 30 m ahead and 5 m to the left",
    "let me see every partner hidden behind buildings",
]
TABLE_HEADERS = ["id", "category", "colour", "asset", "pixel", "distance (m)"]
# (environment variable, model) offered when the variable is set; CHATSTITCH_MODELS adds more
PROVIDER_MODELS = [
    ("OPENAI_API_KEY", "openai:gpt-4.1-mini"),
    ("ANTHROPIC_API_KEY", "anthropic:claude-sonnet-4-5"),
    ("GOOGLE_API_KEY", "google_genai:gemini-2.5-flash"),
    ("MISTRAL_API_KEY", "mistralai:mistral-large-latest"),
]
CSS = "#cs-image img {object-fit: contain;} .cs-examples button {font-size: 0.85em;}"


def available_models(default: str = "rules") -> list[str]:
    """'rules' plus the real LLMs the environment configures (API key set), plus ``default``."""
    models = ["rules"]
    for variable, name in PROVIDER_MODELS:
        if os.environ.get(variable):
            models.append(name)
    for name in (os.environ.get("CHATSTITCH_MODELS") or "").split(","):
        if name.strip():
            models.append(name.strip())
    if default:
        models.append(default)
    return list(dict.fromkeys(models))


def plain_error(error: BaseException) -> str:
    """An error in plain words for the chat: never a stack trace."""
    if isinstance(error, ChatStitchError):
        return f"That did not work: {error}. Nothing was changed."
    text = str(error).strip().splitlines()[0][:300] if str(error).strip() else ""
    detail = f"{type(error).__name__}: {text}" if text else type(error).__name__
    return (
        f"That did not work: an internal error occurred ({detail}). "
        "Nothing was changed; try again or rephrase."
    )


@dataclass
class Session:
    """One browser session: its thread, folders, allow-list, chat and last scene rows."""

    root: Path
    thread_id: str = field(default_factory=lambda: uuid.uuid4().hex)
    history: list[dict] = field(default_factory=list)
    pending: dict | None = None
    rows: list[list] = field(default_factory=list)
    uploads: int = 0
    registry: Any = None

    def __post_init__(self) -> None:
        from chatstitch.graph.context import FileRegistry

        self.folder = self.root / self.thread_id
        (self.folder / "artifacts").mkdir(parents=True, exist_ok=True)
        self.registry = FileRegistry.with_samples()

    @property
    def config(self) -> dict:
        return {"configurable": {"thread_id": self.thread_id}}

    def context(self, model: str):
        from chatstitch.graph.context import Context

        return Context(model=model, artifact_dir=self.folder / "artifacts", files=self.registry)

    def close(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


class DemoApp:
    """The shared graph and session bookkeeping behind the Blocks."""

    def __init__(self, model: str = "rules", db: str | Path | None = None):
        from chatstitch.graph.graph import build_graph, sqlite_checkpointer

        self.default_model = model
        self.models = available_models(model)
        self.root = Path(tempfile.mkdtemp(prefix="chatstitch-demo-"))
        self.saver = sqlite_checkpointer(db) if db else "memory"
        self.graph = build_graph(model="rules", checkpointer=self.saver)
        self.sessions: dict[str, Session] = {}
        self._lock = threading.Lock()
        self._checked: set[str] = {"rules"}
        atexit.register(self.close)

    def close(self) -> None:
        with self._lock:
            for session in self.sessions.values():
                session.close()
            self.sessions.clear()
        shutil.rmtree(self.root, ignore_errors=True)

    # ------------------------------------------------------------------ sessions
    def session(self, session: Session | None, request: Any = None) -> Session:
        if session is None or not session.folder.is_dir():
            session = Session(self.root)
        key = getattr(request, "session_hash", None)
        if key:
            with self._lock:
                self.sessions[key] = session
        return session

    def end_session(self, request: Any = None) -> None:
        key = getattr(request, "session_hash", None)
        with self._lock:
            session = self.sessions.pop(key, None) if key else None
        if session is not None:
            session.close()

    def check_model(self, model: str) -> None:
        from chatstitch.graph.graph import init_model

        if model not in self._checked:
            init_model(model)  # InputError in plain words when the provider is missing
            self._checked.add(model)

    # ------------------------------------------------------------------ a turn
    def turn(self, text: str, session: Session, model: str):
        """Run one command; yields after each progress event (the chat grows step cards)."""
        from langgraph.types import Command

        history = session.history
        history.append({"role": "user", "content": text})
        yield
        card: dict | None = None
        started = time.perf_counter()

        def close_card(status: str = "done") -> None:
            if card is not None:
                card["metadata"]["status"] = status
                card["metadata"]["duration"] = round(time.perf_counter() - card["_start"], 2)

        try:
            self.check_model(model)
            if session.pending and not self.graph.get_state(session.config).interrupts:
                session.pending = None  # answered from elsewhere (another tab on this thread): a new command
            payload: Any = Command(resume=text) if session.pending else {"messages": [("user", text)]}
            session.pending = None
            stream = self.graph.stream(
                payload, session.config, stream_mode=["custom", "updates"], context=session.context(model)
            )
            for mode, chunk in stream:
                if mode != "custom" or not isinstance(chunk, dict):
                    continue
                agent = str(chunk.get("agent", "agent"))
                message = str(chunk.get("message", ""))
                title = AGENT_TITLES.get(agent, agent.replace("_", " ").title())
                if card is None or card["_agent"] != agent:
                    close_card()
                    card = {
                        "role": "assistant",
                        "content": message,
                        "metadata": {"title": f"⚙️ {title}", "status": "pending", "id": str(len(history))},
                        "_agent": agent,
                        "_start": time.perf_counter(),
                    }
                    history.append(card)
                else:
                    card["content"] += "\n" + message
                yield
            close_card()
            snapshot = self.graph.get_state(session.config)
            if snapshot.interrupts:
                session.pending = dict(snapshot.interrupts[0].value)
                options = session.pending.get("options") or []
                answer = str(session.pending.get("question", "Which one?"))
                if options:
                    answer += " (" + " / ".join(map(str, options)) + ")"
            else:
                messages = snapshot.values.get("messages") or []
                answer = str(messages[-1].content) if messages and messages[-1].type == "ai" else "Done."
            history.append(
                {"role": "assistant", "content": f"{answer}\n\n*({time.perf_counter() - started:.1f} s)*"}
            )
        except Exception as error:  # noqa: BLE001 - every failure goes to the chat in plain words
            close_card("done")
            history.append({"role": "assistant", "content": plain_error(error)})
        yield

    def values(self, session: Session) -> dict:
        try:
            return self.graph.get_state(session.config).values or {}
        except Exception:  # noqa: BLE001
            return {}

    def rows(self, session: Session) -> list[list]:
        scene = self.values(session).get("scene")
        rows = []
        for p in getattr(scene, "partners", None) or []:
            pixel = "" if p.pixel is None else f"{p.pixel[0]:.0f}, {p.pixel[1]:.0f}"
            distance = "" if p.distance_m is None else round(float(p.distance_m), 1)
            rows.append([p.id, p.category, p.color or "", p.asset or "", pixel, distance])
        return rows

    def outputs(self, session: Session) -> tuple:
        artifacts = self.values(session).get("artifacts") or {}
        image = artifacts.get("composite") or artifacts.get("panorama")
        image = image if image and Path(image).is_file() else None
        downloads = [p for p in (image, artifacts.get("video")) if p and Path(p).is_file()]
        session.rows = self.rows(session)
        table = {"headers": TABLE_HEADERS, "data": session.rows or [["", "", "", "", "", ""]]}
        return (
            self.chat(session),
            image,
            table,
            downloads or None,
            session,
        )

    @staticmethod
    def chat(session: Session) -> list[dict]:
        return [{k: v for k, v in m.items() if not k.startswith("_")} for m in session.history]

    def edits_to_commands(self, session: Session, data: Any) -> list[str]:
        """Table edits (colour, asset) as commands the agents understand."""
        rows = data.values.tolist() if hasattr(data, "values") else list((data or {}).get("data", data) or [])
        before = {str(r[0]): r for r in session.rows}
        commands = []
        for row in rows:
            old = before.get(str(row[0]))
            if old is None:
                continue
            colour, asset = str(row[2] or "").strip(), str(row[3] or "").strip()
            if colour and colour != old[2]:
                commands.append(f"paint car {row[0]} {colour}")
            if asset and asset != old[3]:
                commands.append(f"use the {asset} model for car {row[0]}")
        return commands


def make_demo(model: str = "rules", db: str | Path | None = None, host: str = "127.0.0.1"):
    """The ChatStitch Gradio Blocks app (launch it with :func:`launch`)."""
    import gradio as gr

    app = DemoApp(model=model, db=db)

    with gr.Blocks(title="ChatStitch") as demo:
        session_state = gr.State(
            None, delete_callback=lambda s: s.close() if isinstance(s, Session) else None
        )
        gr.Markdown(
            "## ChatStitch\nTalk to the surround view: stitch the cameras, mark and box partner vehicles, "
            "render them through buildings. Each agent's work shows as a step card."
        )
        with gr.Row():
            with gr.Column(scale=5):
                chatbot = gr.Chatbot(label="Conversation", height=520, elem_id="cs-chat")
                text = gr.Textbox(
                    label="Command",
                    placeholder="e.g. Stitch the surround view from the sample street",
                    elem_id="cs-input",
                    submit_btn=True,
                )
                with gr.Row():
                    undo = gr.Button("↶ Undo", size="sm", elem_id="cs-undo")
                    redo = gr.Button("↷ Redo", size="sm", elem_id="cs-redo")
                    model_box = gr.Dropdown(app.models, value=model, label="Model", scale=2)
                gr.Markdown("**Examples** (click to send)")
                with gr.Row(elem_classes="cs-examples"):
                    example_buttons = [
                        gr.Button(e if len(e) < 60 else e[:57] + "...", size="sm") for e in EXAMPLES
                    ]
            with gr.Column(scale=7):
                image = gr.Image(
                    label="Surround view", type="filepath", interactive=False, elem_id="cs-image"
                )
                table = gr.Dataframe(
                    headers=TABLE_HEADERS,
                    label="Partners (edit colour or asset to change them)",
                    interactive=True,
                    elem_id="cs-partners",
                )
                downloads = gr.File(
                    label="Downloads (image, video)", file_count="multiple", interactive=False
                )
                with gr.Accordion(
                    "Upload a rig (zip with rig.json and images, or images plus a FOV)", open=False
                ):
                    upload = gr.File(
                        label="rig.zip or images",
                        file_count="multiple",
                        file_types=[".zip", ".jpg", ".jpeg", ".png"],
                    )
                    fov = gr.Number(label="Horizontal FOV of the images (degrees)", value=None)
                    upload_btn = gr.Button("Use this upload", size="sm")

        outputs = [chatbot, image, table, downloads, session_state]

        def run(commands: list[str], session, model_name, request):
            session = app.session(session, request)
            for command in commands:
                for _ in app.turn(command, session, model_name):
                    yield (app.chat(session), gr.skip(), gr.skip(), gr.skip(), session)
            yield app.outputs(session)

        def send(message: str, session, model_name, request: gr.Request):
            message = (message or "").strip()
            if not message:
                session = app.session(session, request)
                yield app.outputs(session)
                return
            yield from run([message], session, model_name, request)

        def sender(command: str):
            def fn(session, model_name, request: gr.Request):
                yield from run([command], session, model_name, request)

            return fn

        def edited(data, session, model_name, request: gr.Request):
            session = app.session(session, request)
            yield from run(app.edits_to_commands(session, data), session, model_name, request)

        def uploaded(files, fov_deg, session, model_name, request: gr.Request):
            from chatstitch.graph.uploads import handle_upload

            session = app.session(session, request)
            paths = [getattr(f, "name", f) for f in (files or [])]
            try:
                session.uploads += 1
                result = handle_upload(
                    paths,
                    session.folder / "uploads" / f"upload-{session.uploads}",
                    session.registry,
                    fov_deg=fov_deg or None,
                )
            except Exception as error:  # noqa: BLE001
                session.history.append({"role": "assistant", "content": plain_error(error)})
                yield app.outputs(session)
                return
            session.history.append({"role": "assistant", "content": f"Uploaded {result.summary()}."})
            yield from run([f"Stitch the surround view from {result.rig_id}"], session, model_name, request)

        text.submit(send, [text, session_state, model_box], outputs, api_name="send").then(
            lambda: "", None, text
        )
        undo.click(sender("undo"), [session_state, model_box], outputs, api_name="undo")
        redo.click(sender("redo"), [session_state, model_box], outputs, api_name="redo")
        for button, example in zip(example_buttons, EXAMPLES):
            button.click(sender(example), [session_state, model_box], outputs, api_visibility="private")
        table.input(edited, [table, session_state, model_box], outputs, api_name="edit")
        upload_btn.click(uploaded, [upload, fov, session_state, model_box], outputs, api_name="upload")
        demo.unload(app.end_session)

    demo.chatstitch_app = app
    demo.chatstitch_host = host
    return demo


def launch(demo, host: str | None = None, port: int | None = 7860, **kwargs):
    """Launch with the app's settings (theme and css go to ``launch()`` in Gradio 6)."""
    import gradio as gr

    kwargs.setdefault("max_file_size", "50mb")
    demo.queue(default_concurrency_limit=2)
    return demo.launch(
        server_name=host or getattr(demo, "chatstitch_host", "127.0.0.1"),
        server_port=port,
        theme=gr.themes.Soft(),
        css=CSS,
        show_error=False,
        **kwargs,
    )


@user_errors
def demo_command(
    host: Annotated[
        str, typer.Option("--host", help="address to listen on (127.0.0.1: this machine only)")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", help="port to listen on")] = 7860,
    model: Annotated[
        str, typer.Option("--model", help="'rules' (offline, default) or an init_chat_model name")
    ] = "rules",
    db: Annotated[
        Path | None,
        typer.Option("--db", help="SQLite session store (default: in memory; sessions end with the app)"),
    ] = None,
) -> None:
    """Chat with the surround view in a browser: step cards, the image, partners, undo/redo, uploads."""
    os.environ.setdefault("GRADIO_ANALYTICS_ENABLED", "False")
    demo = make_demo(model=model, db=db, host=host)
    # A service manager stops us with SIGTERM: turn it into a normal exit so the sessions' upload
    # folders are removed (the `finally` below and the atexit hook), as on Ctrl-C.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        launch(demo, host, port)
    finally:
        demo.chatstitch_app.close()


if __name__ == "__main__":  # pragma: no cover
    typer.run(demo_command)

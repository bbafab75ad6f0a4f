"""Offline by default: ``import chatstitch`` stays light, the rules model opens no socket and imports
no provider package; real models are chosen by name, per agent, and fail with one line when their
packages are missing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from langchain_core.messages import AIMessage
from langgraph.checkpoint.memory import InMemorySaver
from scripted_model import ScriptedToolModel

from chatstitch.errors import InputError
from chatstitch.graph.context import Context
from chatstitch.graph.graph import build_graph

ROOT = Path(__file__).resolve().parents[2]
PROVIDERS = (
    "openai",
    "anthropic",
    "langchain_openai",
    "langchain_anthropic",
    "langchain_google_genai",
    "google.genai",
    "langchain_ollama",
    "ollama",
    "langchain_mistralai",
    "mistralai",
    "langchain_groq",
    "groq",
    "cohere",
    "langchain_aws",
    "boto3",
    "langchain",
)


def _run(code: str, artifacts: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LANGSMITH", "LANGCHAIN"))}
    env["CHATSTITCH_ARTIFACTS"] = str(artifacts)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)


def test_import_chatstitch_does_not_import_langgraph(tmp_path):
    result = _run(
        "import sys, chatstitch\n"
        "assert 'langgraph' not in sys.modules and 'langchain_core' not in sys.modules, 'eager import'\n"
        "from chatstitch import build_graph\n"
        "assert callable(build_graph) and 'langgraph' in sys.modules\n"
        "print('ok')",
        tmp_path,
    )
    assert result.returncode == 0 and "ok" in result.stdout, result.stderr


def test_rules_model_opens_no_socket_and_imports_no_provider(artifact_dir, stitched_store):
    code = f"""
import socket, sys
def refuse(*args, **kwargs):
    raise AssertionError(f"network access: {{args}}")
socket.socket.connect = refuse
socket.socket.connect_ex = refuse
socket.create_connection = refuse
from langgraph.checkpoint.memory import InMemorySaver
from chatstitch import build_graph
g = build_graph("rules", checkpointer=InMemorySaver())
config = {{"configurable": {{"thread_id": "offline"}}}}
for text in ["Stitch the surround view from the sample street",
             "add a white sedan 30 m ahead and 5 m to the left", "make it blue", "undo"]:
    out = g.invoke({{"messages": [("user", text)]}}, config)
    assert out["turn"].error is None, out["turn"].error
leaked = [m for m in {PROVIDERS!r} if m in sys.modules]
assert not leaked, leaked
print("ok", len(out["scene"].partners))
"""
    result = _run(code, artifact_dir)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "ok 1" in result.stdout  # the sedan is still there after undoing its colour


def test_a_real_model_name_needs_its_packages(monkeypatch):
    """langchain itself missing (as without the ``llm`` extra), then a provider package missing."""
    import importlib.util

    if importlib.util.find_spec("langchain_anthropic") is not None:
        pytest.skip("langchain-anthropic is installed here; its missing-package error cannot be shown")
    with pytest.raises(InputError, match="model 'anthropic:claude-sonnet-4-5': .*langchain-anthropic"):
        build_graph({"*": "rules", "task_management": "anthropic:claude-sonnet-4-5"})
    monkeypatch.setitem(sys.modules, "langchain", None)  # an import of it now fails
    monkeypatch.setitem(sys.modules, "langchain.chat_models", None)
    with pytest.raises(InputError, match="needs the 'langchain' package"):
        build_graph("openai:gpt-4.1-mini")
    with pytest.raises(InputError, match="needs the 'langchain' package"):
        build_graph({"*": "rules", "task_management": "anthropic:claude-sonnet-4-5"})


def test_unknown_agent_in_model_mapping():
    with pytest.raises(InputError, match="unknown agent 'painter'"):
        build_graph({"painter": "rules"})


def test_per_agent_model(artifact_dir, stitched_store):
    """The rules model everywhere except the Perspective agent, which is a scripted model."""
    boxer = ScriptedToolModel(
        messages=iter(
            [
                AIMessage(
                    "",
                    tool_calls=[
                        {
                            "name": "measure_box",
                            "args": {"partner_id": "1", "length_m": 9.5},
                            "id": "b1",
                            "type": "tool_call",
                        }
                    ],
                )
            ]
        )
    )
    graph = build_graph(
        {"*": "rules", "perspective": boxer},
        checkpointer=InMemorySaver(),
        context=Context(artifact_dir=artifact_dir),
    )
    config = {"configurable": {"thread_id": "per-agent"}}
    graph.invoke({"messages": [("user", "Stitch the surround view from the sample street")]}, config)
    out = graph.invoke({"messages": [("user", "add a white sedan 30 m ahead and 5 m to the left")]}, config)
    assert out["turn"].error is None, out["turn"].error
    assert out["scene"].partner("1").length_m == 9.5  # the scripted Perspective agent's call
    assert out["scene"].partner("1").asset == "sedan"  # the rules Asset agent's call
    assert boxer.offered == [["measure_box"]]


def test_langgraph_json_points_at_the_factory():
    config = json.loads((ROOT / "langgraph.json").read_text())
    target = config["graphs"]["chatstitch"]
    path, _, name = target.partition(":")
    assert (ROOT / path).is_file() and name == "make_graph"
    from chatstitch.graph.graph import make_graph

    graph = make_graph({"configurable": {"model": "rules"}})
    assert "task_manager" in graph.get_graph().nodes


def test_killed_process_resumes_from_the_sqlite_file(tmp_path, artifact_dir, stitched_store):
    """Kill -9 after two turns; a new process on the same file and thread finds the scene intact."""
    db = tmp_path / "sessions.sqlite"
    first = _run(
        f"""
import os, signal
from chatstitch.graph.graph import build_graph, sqlite_checkpointer
g = build_graph("rules", checkpointer=sqlite_checkpointer({str(db)!r}))
config = {{"configurable": {{"thread_id": "killed"}}}}
g.invoke({{"messages": [("user", "Stitch the surround view from the sample street")]}}, config)
out = g.invoke({{"messages": [("user", "add a white sedan 30 m ahead and 5 m to the left")]}}, config)
print(out["scene"].model_dump_json(), flush=True)
os.kill(os.getpid(), signal.SIGKILL)
""",
        artifact_dir,
    )
    assert first.returncode == -9, first.stderr
    scene_before = first.stdout.strip().splitlines()[-1]
    second = _run(
        f"""
from chatstitch.graph.graph import build_graph, sqlite_checkpointer
g = build_graph("rules", checkpointer=sqlite_checkpointer({str(db)!r}))
config = {{"configurable": {{"thread_id": "killed"}}}}
print(g.get_state(config).values["scene"].model_dump_json())
out = g.invoke({{"messages": [("user", "make it blue")]}}, config)
assert out["turn"].error is None, out["turn"].error
print(out["scene"].partner("1").color, out["turn"].tool_names())
""",
        artifact_dir,
    )
    assert second.returncode == 0, second.stderr
    lines = second.stdout.strip().splitlines()
    assert lines[0] == scene_before
    assert lines[1] == "blue ['set_colour']"

"""Every scripted dialogue in tests/dialogues, replayed with the scripted fake model (graph wiring),
through the OpenAI client stack against a strict local stub (what a real provider is sent) and with
the offline rules model (understanding)."""

from __future__ import annotations

import pytest
from dialogue_runner import Replay, load_dialogues, runs_in, script_for
from openai_stub import OpenAIStub

DIALOGUES = load_dialogues()
CASES = [
    pytest.param(d, mode, id=f"{d['name']}-{mode}")
    for d in DIALOGUES
    for mode in ("fake", "openai", "rules")
    if runs_in(d, mode)
]


def test_there_are_enough_dialogues():
    assert len(DIALOGUES) >= 15


@pytest.mark.parametrize(("dialogue", "mode"), CASES)
def test_dialogue(dialogue, mode, artifact_dir, stitched_store, tmp_path, monkeypatch):
    from chatstitch.tools.agent_render import renderer_available, video_available

    available = {"video": video_available(), "renderer": renderer_available()}
    missing = [r for r in dialogue.get("requires", []) if not available.get(r)]
    if missing:
        pytest.skip(f"needs {', '.join(missing)}, not installed")
    if mode != "openai":
        problems = Replay(dialogue, mode, artifact_dir, tmp_path).run()
    else:
        with OpenAIStub(script_for(dialogue)) as stub:
            stub.point_clients_here(monkeypatch)
            problems = Replay(dialogue, mode, artifact_dir, tmp_path, stub=stub).run()
    assert not problems, "\n".join(problems)

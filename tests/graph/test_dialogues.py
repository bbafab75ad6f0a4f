"""Every scripted dialogue in tests/dialogues, replayed with the scripted fake model (graph wiring)
and with the offline rules model (understanding)."""

from __future__ import annotations

import pytest
from dialogue_runner import Replay, load_dialogues

DIALOGUES = load_dialogues()
CASES = [
    pytest.param(d, mode, id=f"{d['name']}-{mode}")
    for d in DIALOGUES
    for mode in ("fake", "rules")
    if mode in d.get("models", ["fake", "rules"])
]


def test_there_are_enough_dialogues():
    assert len(DIALOGUES) >= 15


@pytest.mark.parametrize(("dialogue", "mode"), CASES)
def test_dialogue(dialogue, mode, artifact_dir, stitched_store, tmp_path):
    from chatstitch.tools.agent_render import renderer_available, video_available

    available = {"video": video_available(), "renderer": renderer_available()}
    missing = [r for r in dialogue.get("requires", []) if not available.get(r)]
    if missing:
        pytest.skip(f"needs {', '.join(missing)}, not installed")
    problems = Replay(dialogue, mode, artifact_dir, tmp_path).run()
    assert not problems, "\n".join(problems)

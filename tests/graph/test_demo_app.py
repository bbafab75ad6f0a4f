"""The browser demo, driven over HTTP with gradio_client: multi-round dialogue, isolated sessions."""

import hashlib
import os
import socket
from pathlib import Path

import pytest

pytest.importorskip("gradio")
pytest.importorskip("gradio_client")

os.environ.setdefault("GRADIO_ANALYTICS_ENABLED", "False")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def demo_url():
    from chatstitch.graph.demo import launch, make_demo

    demo = make_demo(model="rules")
    port = free_port()
    launch(demo, "127.0.0.1", port, prevent_thread_lock=True, quiet=True)
    try:
        yield f"http://127.0.0.1:{port}/", demo
    finally:
        demo.close()
        demo.chatstitch_app.close()


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def send(client, text):
    chat, image, table, downloads = client.predict(text, "rules", api_name="/send")
    return chat, image, table, downloads


def test_listens_on_localhost_only(demo_url):
    url, demo = demo_url
    assert url.startswith("http://127.0.0.1:")
    assert demo.server_name == "127.0.0.1"


def test_dialogue_updates_the_image_every_round(demo_url):
    from gradio_client import Client

    client = Client(demo_url[0], verbose=False)
    hashes = []
    rounds = [
        "Stitch the surround view from the sample street",
        "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: "
        "mark it and box it",
        "Car 3 is a silver hatchback at 39.9571 N 116.31084 E heading 277 degrees",
    ]
    for text in rounds:
        chat, image, table, downloads = send(client, text)
        assert image and Path(image).is_file(), chat[-1]
        hashes.append(sha(image))
        assert chat[-1]["role"] == "assistant"
        assert "Traceback" not in str(chat)
        assert downloads, "the image is offered for download"
    assert len(set(hashes)) == len(hashes), "each round returns a new image"
    # step cards: metadata messages with a title, a status and a time
    cards = [m for m in chat if (m.get("metadata") or {}).get("title")]
    assert cards and all(c["metadata"].get("status") == "done" for c in cards)
    assert any("Background Stitching" in c["metadata"]["title"] for c in cards)
    assert all(isinstance(c["metadata"].get("duration"), (int, float)) for c in cards)
    rows = table["data"]
    assert [r[0] for r in rows] == ["7", "3"] and rows[0][2] == "red"
    # undo and redo buttons
    chat, image, table, _ = client.predict("rules", api_name="/undo")
    assert sha(image) == hashes[1] and [r[0] for r in table["data"]] == ["7"]
    chat, image, table, _ = client.predict("rules", api_name="/redo")
    assert sha(image) == hashes[2]


def test_sessions_do_not_see_each_other(demo_url):
    from concurrent.futures import ThreadPoolExecutor

    from gradio_client import Client

    a = Client(demo_url[0], verbose=False)
    b = Client(demo_url[0], verbose=False)
    with ThreadPoolExecutor(2) as pool:
        first = pool.submit(send, a, "Stitch the surround view from the sample street")
        second = pool.submit(send, b, "Stitch the surround view from the sample street")
        first.result(), second.result()
    chat_a, image_a, table_a, _ = send(
        a, "Car 3 is a silver hatchback at 39.9571 N 116.31084 E heading 277 degrees"
    )
    chat_b, image_b, table_b, _ = send(b, "add a red bus 12 m behind and 3.5 m to the right")
    ids_a = [r[0] for r in table_a["data"] if r[0]]
    ids_b = [r[0] for r in table_b["data"] if r[0]]
    assert ids_a == ["3"], chat_a[-1]
    assert "3" not in ids_b and ids_b, chat_b[-1]
    assert "hatchback" not in str(chat_b) and "bus" not in str(chat_a)
    assert sha(image_a) != sha(image_b)
    # each session has its own thread and artifact folder
    sessions = list(demo_url[1].chatstitch_app.sessions.values())
    assert len({s.thread_id for s in sessions}) == len(sessions) >= 2
    assert len({s.folder for s in sessions}) == len(sessions)


def test_errors_are_plain_words(demo_url):
    from gradio_client import Client

    client = Client(demo_url[0], verbose=False)
    chat, _, _, _ = send(client, "Partner car 7 is a red SUV at 95.0, 116.3, heading 92 degrees: mark it")
    answer = str(chat[-1]["content"])  # the tool refuses the latitude
    assert "did not work" in answer and "Traceback" not in answer and 'File "' not in answer, answer
    chat, _, _, _ = send(client, "box car 99")  # the planner refuses the unknown partner
    answer = str(chat[-1]["content"])
    assert "There is no car 99 in the scene" in answer and "Traceback" not in answer, answer


def test_models_offered(monkeypatch):
    from chatstitch.graph.demo import available_models

    for variable in (
        "OPENAI_API_KEY",
        "ANTHROPIC_API_KEY",
        "GOOGLE_API_KEY",
        "MISTRAL_API_KEY",
        "CHATSTITCH_MODELS",
    ):
        monkeypatch.delenv(variable, raising=False)
    assert available_models() == ["rules"]
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    assert available_models() == ["rules", "openai:gpt-4.1-mini"]


def test_plain_error_hides_internals():
    from chatstitch.errors import InputError
    from chatstitch.graph.demo import plain_error

    assert plain_error(InputError("no partner 9")).startswith("That did not work: no partner 9")
    text = plain_error(KeyError("x"))
    assert "internal error" in text and "Traceback" not in text

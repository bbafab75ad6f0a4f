"""Sessions and state hygiene: no arrays in checkpoints, a strict checkpoint serializer, separate
threads, progress events on the custom stream, colour changes that re-run nothing else, the store,
and the ``chat`` command."""

from __future__ import annotations

import logging
import math
import pickle

import numpy as np
import pytest
import typer
from langgraph.checkpoint.memory import InMemorySaver
from langgraph.types import Command
from typer.testing import CliRunner

from chatstitch.graph.context import Context
from chatstitch.graph.graph import build_graph, sqlite_checkpointer
from chatstitch.graph.scene import Scene
from chatstitch.graph.store import ArtifactStore

DEFINE = (
    "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: "
    "mark it and box it"
)


@pytest.fixture
def graph(artifact_dir, stitched_store):
    return build_graph("rules", checkpointer=InMemorySaver(), context=Context(artifact_dir=artifact_dir))


def _say(graph, text, thread="t"):
    return graph.invoke({"messages": [("user", text)]}, {"configurable": {"thread_id": thread}})


def _loaded(graph, thread: str) -> dict:
    """A thread with the sample stitched and its partners loaded: the output of the load."""
    _say(graph, "Stitch the surround view from the sample street", thread=thread)
    return _say(graph, "load the sample partners", thread=thread)


def _walk(value, seen=None):
    """Every leaf object in a (deserialized) state value."""
    seen = seen if seen is not None else set()
    if id(value) in seen:
        return
    seen.add(id(value))
    yield value
    if isinstance(value, dict):
        for item in value.values():
            yield from _walk(item, seen)
    elif isinstance(value, list | tuple):
        for item in value:
            yield from _walk(item, seen)
    elif hasattr(value, "model_dump") and not isinstance(value, type):
        yield from _walk(dict(value), seen)


def test_checkpoints_hold_no_arrays_and_stay_small(graph):
    for text in ["Stitch the surround view from the sample street", DEFINE, "load the sample partners"]:
        out = _say(graph, text)
        assert out["turn"].error is None, out["turn"].error
    for snapshot in graph.get_state_history({"configurable": {"thread_id": "t"}}):
        assert not any(isinstance(leaf, np.ndarray | bytes) for leaf in _walk(snapshot.values))
    size = len(pickle.dumps(graph.get_state({"configurable": {"thread_id": "t"}}).values))
    assert size < 100_000, size  # the panorama alone is ~6 MB on disk; the state only names it
    assert out["artifacts"]["panorama"].endswith("panorama.png")


def test_strict_serializer_round_trips_the_scene(tmp_path, artifact_dir, stitched_store, caplog):
    saver = sqlite_checkpointer(tmp_path / "s.sqlite")
    g = build_graph("rules", checkpointer=saver, context=Context(artifact_dir=artifact_dir))
    with caplog.at_level(logging.WARNING):
        _say(g, "Stitch the surround view from the sample street")
        _say(g, DEFINE)
        scene = g.get_state({"configurable": {"thread_id": "t"}}).values["scene"]
    assert isinstance(scene, Scene) and scene.partner("7").color == "red"
    assert not [r for r in caplog.records if "unregistered type" in r.getMessage()]
    saver.conn.close()


def test_threads_are_separate(graph):
    _say(graph, "Stitch the surround view from the sample street", thread="a")
    _say(graph, DEFINE, thread="a")
    out = _say(graph, "make it blue", thread="b")
    assert "no partners" in out["messages"][-1].content.lower()
    assert graph.get_state({"configurable": {"thread_id": "a"}}).values["scene"].partner("7").color == "red"


def test_progress_events_on_the_custom_stream(graph):
    config = {"configurable": {"thread_id": "s"}}
    events = [
        chunk
        for chunk in graph.stream(
            {"messages": [("user", "Stitch the surround view from the sample street")]},
            config,
            stream_mode="custom",
        )
    ]
    agents = [e["agent"] for e in events]
    assert agents[0] == "task_management" and "background_stitching" in agents
    assert all(isinstance(e.get("message"), str) for e in events)


def test_each_specialist_is_one_step_with_its_tool_calls_and_their_result(graph):
    config = {"configurable": {"thread_id": "steps"}}
    _say(graph, "Stitch the surround view from the sample street", thread="steps")
    define = (
        "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 "
        "metres: mark it and box it"
    )
    steps = list(graph.stream({"messages": [("user", define)]}, config, stream_mode="updates"))
    assert [next(iter(step)) for step in steps] == [
        "task_manager",
        "relative_pose",
        "perspective",
        "asset_management",
        "compose",
    ]
    pose = steps[1]["relative_pose"]
    assert [c.name for c in pose["turn"].calls if c.agent == "relative_pose"] == ["place_partner_gps"]
    assert pose["draft"].partner("7") is not None  # the call ran and its result was applied
    assert graph.get_state(config).values["scene"].partner("7").boxed


def test_colour_change_runs_no_stitch_and_no_measurement(graph, monkeypatch):
    from chatstitch.tools import agent_perspective, agent_pose, agent_stitching

    counts = {"stitch": 0, "project_box": 0, "locate": 0}
    real_stitch, real_box, real_locate = (
        agent_stitching.stitch,
        agent_perspective.project_box,
        agent_pose.locate,
    )

    def counting(name, real):
        def wrapper(*args, **kwargs):
            counts[name] += 1
            return real(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(agent_stitching, "stitch", counting("stitch", real_stitch))
    monkeypatch.setattr(agent_perspective, "project_box", counting("project_box", real_box))
    monkeypatch.setattr(agent_pose, "locate", counting("locate", real_locate))
    _say(graph, "Stitch the surround view from the sample street")  # a store hit: no stitch() call
    _say(graph, DEFINE)
    assert counts == {"stitch": 0, "project_box": 1, "locate": 1}
    out = _say(graph, "make it blue")
    assert counts == {"stitch": 0, "project_box": 1, "locate": 1}
    assert out["turn"].tool_names() == ["set_colour"]
    assert out["scene"].partner("7").color == "blue"


def test_store_is_content_addressed(tmp_path):
    store = ArtifactStore(tmp_path)
    first = store.put_bytes(b"abc", ".bin")
    assert store.put_bytes(b"abc", ".bin") == first and first.read_bytes() == b"abc"
    assert store.put_bytes(b"abd", ".bin") != first
    image = np.zeros((4, 6, 3), np.uint8)
    assert store.put_image(image) == store.put_image(image.copy())


def test_failed_turn_keeps_scene_and_artifacts(graph):
    _say(graph, "Stitch the surround view from the sample street")
    before = _say(graph, DEFINE)
    out = _say(
        graph, "Car 8 is a white sedan at 39.95712, 116.31071, heading 92 degrees, 47 by 1.9 by 1.7 metres"
    )
    assert out["turn"].error and "length_m" in out["turn"].error
    assert out["scene"] == before["scene"] and out["artifacts"] == before["artifacts"]
    assert "Nothing was changed" in out["messages"][-1].content


def test_chat_command(tmp_path, artifact_dir, stitched_store):
    from chatstitch.graph.cli import chat

    app = typer.Typer()
    app.command("chat")(chat)
    app.command("other")(lambda: None)
    runner = CliRunner()
    db = tmp_path / "chat.sqlite"
    common = ["chat", "--db", str(db), "--artifacts", str(artifact_dir), "--thread", "cli"]
    first = runner.invoke(
        app,
        [
            *common,
            "-m",
            "Stitch the surround view from the sample street",
            "-m",
            DEFINE,
            "-m",
            "load the sample partners",
            "-m",
            "make it green",
        ],
    )
    assert first.exit_code == 0, first.output
    assert "chatstitch> Stitched the street surround view" in first.stdout
    assert "Which partner do you mean" in first.stdout
    assert "[background stitching]" in first.stderr
    second = runner.invoke(app, [*common, "-m", "car 7", "-q"])
    assert second.exit_code == 0, second.output
    assert "resumed thread 'cli'" in second.stderr
    assert "waiting for an answer to: Which partner do you mean" in second.stderr  # "car 7" answers it
    assert "Car 7 is now green" in second.stdout
    bad = runner.invoke(app, ["chat", "--db", str(db), "--model", "nope:model", "-m", "hi"])
    assert bad.exit_code == 2 and bad.stderr.startswith("error:") and "Traceback" not in bad.output


def test_hidden_means_ground_truth_or_in_view():
    from chatstitch.graph.nodes import hidden_partners
    from chatstitch.graph.scene import PartnerState, RigRef

    partners = [
        PartnerState(id="1", position={"ego": [10, 0]}, visible=True, hidden=False),
        PartnerState(id="2", position={"ego": [20, 5]}, visible=True, hidden=True),
        PartnerState(id="3", position={"ego": [-5, 50]}, visible=False),
    ]
    synthetic = RigRef(id="s", name="s", path="/x/rig.json", cameras=6, ground_truth="/x/scene.json")
    real = RigRef(id="r", name="r", path="/y/rig.json", cameras=6)
    assert hidden_partners(Scene(rig=synthetic, partners=partners))["ids"] == ["2"]
    real_rig = hidden_partners(Scene(rig=real, partners=partners))
    assert real_rig["ids"] == ["1", "2"] and "no depth" in real_rig["definition"]


@pytest.mark.slow
def test_video_over_a_synthetic_sequence(tmp_path, artifact_dir):
    """A rig with a time sequence (from the synthetic world), passed as an allowed file: a real MP4."""
    import json

    import cv2

    from chatstitch.rendering.synthetic_world import SynthConfig, generate
    from chatstitch.tools.agent_render import video_available

    if not video_available():
        pytest.skip("no video writer in this build")
    world = generate(
        SynthConfig(n_cameras=4, fov_deg=100, width=320, height=180, n_frames=3, seed=3),
        tmp_path / "w",
        progress=False,
    )
    car = next(c for c in json.loads(world.scene.read_text())["cars"] if c["id"] == 1)
    graph = build_graph(
        "rules", checkpointer=InMemorySaver(), context=Context(artifact_dir=artifact_dir), files=[world.rig]
    )
    for text in [
        f"stitch the surround view from {world.rig}",
        f"car 1 is a {car['colour']} {car['category']} at {car['lat']}, {car['lon']}, "
        f"heading {car['heading_deg']}",
        "car 99 is a white sedan 30 m ahead and 5 m to the left",  # placed by hand: no GPS track over time
        "move car 1 2 m to the left",  # its track over time wins in the video: said
        "make a video of the sequence",
    ]:
        out = _say(graph, text, thread="video")
        assert out["turn"].error is None, (text, out["turn"].error)
    assert "make_video" in out["turn"].tool_names()
    assert "car(s) 99 have no gps track in the sequence" in out["messages"][-1].content.lower()
    assert "car(s) 1 follow their recorded gps tracks in the video" in out["messages"][-1].content.lower()
    capture = cv2.VideoCapture(out["artifacts"]["video"])
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    capture.release()


def test_undo_of_the_first_change_returns_to_the_empty_scene(graph):
    """Revision 0 (the scene a session starts from) is in no checkpoint; undo reaches it anyway."""
    _say(graph, "Stitch the surround view from the sample street", thread="first")
    undone = _say(graph, "undo everything", thread="first")
    assert undone["turn"].error is None, undone["turn"].error
    assert undone["scene"].content() == Scene().content() and "panorama" not in undone["artifacts"]
    redone = _say(graph, "redo", thread="first")
    assert redone["turn"].error is None and redone["scene"].rig.id == "street"


def test_answer_counts_the_changes_it_does_not_list():
    from chatstitch.graph.nodes import answer_text
    from chatstitch.graph.state import TurnReport

    four = TurnReport(changes=[f"car {i} is now red" for i in range(4)])
    assert answer_text(four) == "Car 0 is now red; car 1 is now red; car 2 is now red; car 3 is now red."
    five = TurnReport(changes=[f"car {i} is now red" for i in range(5)])
    assert answer_text(five).endswith("car 3 is now red; car 4 is now red.")
    six = TurnReport(changes=[f"car {i} is now red" for i in range(6)])
    assert answer_text(six) == (
        "Car 0 is now red; car 1 is now red; car 4 is now red; car 5 is now red; and 2 more changes."
    )
    assert answer_text(TurnReport(notes=["car 2 already looks that way"])) == "Car 2 already looks that way."
    asked = TurnReport(answer="Car 2 (silver truck) is silver.", changes=["car 2 is now red"])
    assert answer_text(asked) == "Car 2 (silver truck) is silver. Car 2 is now red."
    unchanged = TurnReport(answer="Car 2 faces us.", notes=["car 2 already faces us"])
    assert answer_text(unchanged) == "Car 2 faces us. Car 2 already faces us."
    assert answer_text(TurnReport(notes=["Which rig? Allowed: street."])) == "Which rig? Allowed: street."


def test_after_undo_it_means_the_partner_the_undo_gave_back(graph):
    _loaded(graph, "it")
    _say(graph, "make car 1 red", thread="it")
    _say(graph, "remove car 3", thread="it")
    assert _say(graph, "undo", thread="it")["scene"].focus == "3"
    removed = _say(graph, "delete it", thread="it")
    assert removed["turn"].tool_names() == ["remove_partner"] and removed["scene"].partner("3") is None
    assert removed["scene"].partner("1") is not None


def test_asking_for_what_is_already_so_changes_nothing(graph):
    """The same model or colour again: said as it is ('already'), no new revision to undo."""
    _loaded(graph, "again")
    first = _say(graph, "use the bus model for car 1", thread="again")
    assert "now uses the bus" in first["messages"][-1].content.lower()
    again = _say(graph, "use the bus model for car 1", thread="again")
    answer = again["messages"][-1].content
    # and no note on how a changed look shows: nothing changed
    assert answer == "Car 1 (green van) already uses the Bus (procedural) model.", answer  # still a van
    assert again["history"].lineage == first["history"].lineage and again["turn"].changes == []
    painted = _say(graph, "make car 2 red", thread="again")
    both = _say(graph, "make cars 2 and 3 red", thread="again")
    assert both["messages"][-1].content.startswith("Car 3 is now red. Car 2 is already red"), both["messages"]
    assert len(both["history"].lineage) == len(painted["history"].lineage) + 1


def test_a_correction_after_an_undo_takes_back_nothing_else(graph):
    """'undo' then 'car 3 instead': the undone change is gone, so there is nothing to re-aim (it must
    not take back the change before it, here loading the partners)."""
    _loaded(graph, "re-aim")
    _say(graph, "make car 2 red", thread="re-aim")
    _say(graph, "undo", thread="re-aim")
    out = _say(graph, "car 3 instead", thread="re-aim")
    assert len(out["scene"].partners) == 5 and out["scene"].partner("3").color == "silver"
    assert "undone or redone" in out["messages"][-1].content.lower(), out["messages"][-1].content


def test_chained_corrections_name_only_what_each_took_back(graph):
    _loaded(graph, "chain")
    _say(graph, "make car 2 red", thread="chain")
    first = _say(graph, "hmm, car 3 instead", thread="chain")["messages"][-1].content
    second = _say(graph, "actually car 4", thread="chain")
    assert first.startswith(
        "Took back the last change (car 2 is now red); now car 2 is silver again; car 3 is now red."
    ), first
    answer = second["messages"][-1].content
    assert answer.startswith(
        "Took back the last change (car 3 is now red); now car 3 is silver again; car 4 is now red."
    ), answer
    colours = {p.id: p.color for p in second["scene"].partners}
    assert (colours["2"], colours["3"], colours["4"]) == ("silver", "silver", "red")


def test_moving_a_partner_keeps_its_heading(graph):
    """'move car 7 5 m forward': 5 m further along the ego's x, the same heading, boxed again."""
    for text in ("Stitch the surround view from the sample street", DEFINE):
        before = _say(graph, text, thread="move")["scene"].partner
    car = before("7")
    out = _say(graph, "move car 7 5 m forward", thread="move")
    assert out["turn"].error is None, out["turn"].error
    moved = out["scene"].partner("7")
    assert moved.ego_xyz[0] == pytest.approx(car.ego_xyz[0] + 5, abs=0.06)
    assert moved.ego_xyz[1] == pytest.approx(car.ego_xyz[1], abs=0.06)
    assert (moved.heading_deg, moved.yaw_deg) == (92, None) and moved.boxed
    assert moved.bbox != car.bbox


def test_moving_a_partner_to_a_gps_point_keeps_its_heading(graph):
    """'move car 7 to LAT, LON' with no heading: it set the heading to none ('faces the way we do')."""
    for text in ("Stitch the surround view from the sample street", DEFINE):
        _say(graph, text, thread="move-gps")
    out = _say(graph, "move car 7 to 39.95716, 116.31075", thread="move-gps")
    assert out["turn"].error is None, out["turn"].error
    assert out["scene"].partner("7").heading_deg == 92
    out = _say(graph, "move car 7 to 39.95712, 116.31071, heading 180", thread="move-gps")
    assert out["scene"].partner("7").heading_deg == 180


def test_a_hidden_partner_is_not_drawn_and_comes_back_unchanged(graph):
    """Hiding keeps the partner in the scene but draws the picture as if it were gone; drawing it
    again gives back the very same picture (the composite is addressed by what it shows)."""
    for thread in ("hide", "gone"):
        loaded = _loaded(graph, thread)
    hidden = _say(graph, "hide car 2", thread="hide")
    gone = _say(graph, "remove car 2", thread="gone")
    assert hidden["scene"].partner("2").shown is False and gone["scene"].partner("2") is None
    assert hidden["artifacts"]["composite"] == gone["artifacts"]["composite"]
    assert hidden["artifacts"]["composite"] != loaded["artifacts"]["composite"]
    again = _say(graph, "show car 2 again", thread="hide")
    assert again["artifacts"]["composite"] == loaded["artifacts"]["composite"]
    assert again["scene"].partner("2") == loaded["scene"].partner("2")


def test_to_see_a_hidden_partner_through_the_buildings_draws_it_again(graph, artifact_dir):
    from types import SimpleNamespace

    from chatstitch.errors import InputError
    from chatstitch.tools import agent_render
    from chatstitch.tools.agent_common import Env

    _loaded(graph, "through")
    hidden = _say(graph, "hide car 5", thread="through")["scene"]
    assert hidden.partner("5").shown is False
    tools = {t.name: t for t in agent_render.make_tools(Env(default=Context(artifact_dir=artifact_dir)))}
    see_through = hidden.model_copy(
        update={"partners": [p.model_copy(update={"see_through": p.id == "5"}) for p in hidden.partners]}
    )
    runtime = SimpleNamespace(state={"draft": see_through}, context=None, stream_writer=None)
    with pytest.raises(InputError, match="hidden from the picture"):
        tools["render_partners"].func(partner_id="5", runtime=runtime)
    _, payload = tools["set_render_style"].func(partner_id="5", see_through=True, runtime=runtime)
    assert payload["ops"][0]["partner"]["shown"] is True
    out = _say(graph, "show car 5 through the building", thread="through")
    assert out["scene"].partner("5").shown and out["scene"].partner("5").see_through


def test_correcting_a_move_moves_the_other_partner_by_the_same_offset(graph):
    """'move car 3 5 m forward', then 'actually car 1': car 3 is back, car 1 went 5 m from its own place."""
    start = _loaded(graph, "move-fix")["scene"]
    _say(graph, "move car 3 5 m forward", thread="move-fix")
    out = _say(graph, "actually car 1", thread="move-fix")
    assert out["turn"].error is None, out["turn"].error
    assert out["scene"].partner("3") == start.partner("3")
    before, after = start.partner("1").ego_xyz, out["scene"].partner("1").ego_xyz
    assert after[0] == pytest.approx(before[0] + 5, abs=0.06) and after[1] == pytest.approx(
        before[1], abs=0.06
    )


def test_the_box_note_comes_with_a_look_the_box_cannot_show(graph):
    """'drawn as a box; the 3D model, colour and opacity show ...' answers a colour, model or opacity
    asked for a boxed partner, and no other turn (a new partner's model, drawing one again)."""
    note = "drawn as a box"
    _loaded(graph, "note")
    said = {
        text: _say(graph, text, thread="note")["messages"][-1].content
        for text in (
            "hide car 2",
            "show car 2 again",
            "add a white sedan 30 m ahead and 5 m to the left",
            "make car 3 red",
            "make car 3 more transparent",
        )
    }
    assert [note in answer for answer in said.values()] == [False, False, False, True, True], said


@pytest.mark.parametrize(
    ("first", "then", "expected"),
    [
        # the same offset from the other partner's own place, whichever way the move was asked
        ("move car 3 5 m closer", "and car 1 too", lambda car: _closer(car, 5)),
        ("move car 3 5 m closer", "hmm, car 1 instead", lambda car: _closer(car, 5)),
        ("move car 4 to 10 m ahead", "hmm, car 3 instead", lambda car: (10.0, car[1])),
        ("move car 3 to 2 m to the left", "and car 1 too", lambda car: (car[0], 2.0)),
    ],
)
def test_a_move_repeated_or_corrected_is_worked_out_for_the_other_partner(graph, first, then, expected):
    thread = f"{first}/{then}"
    start = _loaded(graph, thread)["scene"]
    _say(graph, first, thread=thread)
    out = _say(graph, then, thread=thread)
    assert out["turn"].error is None, out["turn"].error
    target = "1" if "car 1" in then else "3"
    want = expected(start.partner(target).ego_xyz)
    assert out["scene"].partner(target).ego_xyz[:2] == pytest.approx(want, abs=0.06)


def _closer(xyz, metres):
    import math

    distance = math.hypot(xyz[0], xyz[1])
    return xyz[0] * (distance - metres) / distance, xyz[1] * (distance - metres) / distance


def test_a_partner_cannot_come_closer_than_the_ego(graph):
    before = _loaded(graph, "too-close")
    out = _say(graph, "move car 4 50 m closer", thread="too-close")
    assert "cannot come 50 m closer" in (out["turn"].error or ""), out["turn"].error
    assert out["scene"] == before["scene"]


def test_undo_says_how_many_changes_it_did_not_name(graph):
    _loaded(graph, "undo-count")
    _say(graph, "make cars 1, 3, 4 and 5 red", thread="undo-count")
    answer = _say(graph, "undo", thread="undo-count")["messages"][-1].content
    assert answer == (
        "Undid the last change (car 1 is now red; car 3 is now red; and 2 more); now car 1 is green again; "
        "car 3 is silver again; car 4 is black again; car 5 is silver again."
    ), answer


def test_them_after_undo_and_redo_and_a_correction_after_redo(graph):
    """An undo keeps who the last change was about ('them'); a redo brings the change back, so it can
    be corrected again."""
    _loaded(graph, "them")
    _say(graph, "make car 1 and car 4 red", thread="them")
    _say(graph, "undo", thread="them")
    _say(graph, "redo", thread="them")
    out = _say(graph, "make them blue", thread="them")
    assert sorted(c.args["partner_id"] for c in out["turn"].calls if c.name == "set_colour") == ["1", "4"]
    fixed = _say(graph, "not car 4, car 3", thread="them")
    assert fixed["turn"].error is None, fixed["turn"].error
    colours = {p.id: p.color for p in fixed["scene"].partners}
    assert (colours["1"], colours["3"], colours["4"]) == ("blue", "blue", "red"), colours


def test_a_question_about_one_partner_makes_it_what_it_means_with_no_revision(graph):
    """'what colour is car 2?' then 'make it yellow' paints car 2; the question is nothing to undo."""
    loaded = _loaded(graph, "asked")
    asked = _say(graph, "what colour is car 2?", thread="asked")
    assert asked["messages"][-1].content == "Car 2 (silver truck) is silver."
    assert asked["scene"].focus == "2" and asked["history"].lineage == loaded["history"].lineage
    painted = _say(graph, "make it yellow", thread="asked")
    assert painted["scene"].partner("2").color == "yellow", painted["messages"][-1].content
    where = _say(graph, "where is the black truck?", thread="asked")
    assert where["scene"].focus == "4" and where["turn"].calls[-1].name == "reply"
    _say(graph, "where are the trucks?", thread="asked")
    hidden = _say(graph, "hide them", thread="asked")
    assert [c.args["partner_id"] for c in hidden["turn"].calls[1:]] == ["2", "4"], hidden["turn"].calls
    assert hidden["history"].asked_about == []  # read once, by the command after the question


def test_a_plan_that_removes_a_partner_skips_its_other_steps_and_says_so(graph):
    """'make car 3 yellow and remove it': removal runs first (stage order); the paint step is left
    out with a note instead of failing the turn."""
    _loaded(graph, "gone")
    out = _say(graph, "make car 3 yellow and remove it", thread="gone")
    assert out["turn"].error is None and out["scene"].partner("3") is None
    assert out["turn"].tool_names() == ["remove_partner"]
    assert "not done, as car 3 was removed: paint partner 3 yellow" in out["messages"][-1].content.lower()
    assert len(out["scene"].partners) == 4


def test_loading_partners_again_says_whose_changes_it_replaced(graph):
    _loaded(graph, "reload")
    _say(graph, "make car 3 red", thread="reload")
    out = _say(graph, "load the sample partners", thread="reload")
    assert out["scene"].partner("3").color == "silver"
    assert "Car 3 is as the file says again ('undo' brings back your changes)." in out["messages"][-1].content


def test_a_box_in_view_for_a_partner_whose_centre_is_not_is_said(graph):
    """12 m straight ahead of the sample rig: the centre is in the front cameras' blind wedge, the box
    reaches into view; the answer says both, and 'where' agrees ('partly in view')."""
    _loaded(graph, "wedge")
    answer = _say(graph, "add a blue suv 12 m ahead", thread="wedge")["messages"][-1].content
    assert "its centre in no camera's view" in answer and "its box partly in view" in answer, answer
    where = _say(graph, "where is car 6?", thread="wedge")["messages"][-1].content
    assert where.startswith(
        "Car 6 (blue suv) is 12 m ahead, partly in view (its box; its centre in no camera's view)"
    ), where


def test_turning_a_partner_turns_its_heading_and_box_and_undo_turns_it_back(graph):
    before = _loaded(graph, "turn")["scene"].partner("4")
    out = _say(graph, "turn car 4 90 degrees to the left", thread="turn")
    after = out["scene"].partner("4")
    assert out["turn"].error is None, out["turn"].error
    assert after.heading_deg == pytest.approx((before.heading_deg - 90) % 360)
    assert after.position == before.position and after.bbox != before.bbox
    assert "turned car 4" in out["messages"][-1].content.lower()
    undone = _say(graph, "undo", thread="turn")["scene"].partner("4")
    assert undone.heading_deg == before.heading_deg and undone.bbox == before.bbox


def test_turning_a_partner_placed_in_the_ego_frame_turns_its_yaw(graph):
    _say(graph, "Stitch the surround view from the sample street", thread="yaw")
    _say(graph, "add a white sedan 30 m ahead and 5 m to the left", thread="yaw")
    out = _say(graph, "turn it 90 degrees to the right", thread="yaw")
    (car,) = out["scene"].partners
    assert out["turn"].error is None, out["turn"].error
    assert (car.heading_deg, car.yaw_deg) == (None, -90)  # the yaw is counter-clockwise


def test_a_partner_said_again_as_another_kind_takes_that_kind_s_size(graph):
    before = _loaded(graph, "bus")["scene"].partner("3")
    out = _say(graph, "Partner car 3 is a blue bus at 39.95712, 116.31071, heading 10 degrees", thread="bus")
    bus = out["scene"].partner("3")
    assert (bus.category, bus.color) == ("bus", "blue")
    assert bus.length_m > 10 > before.length_m, (before.length_m, bus.length_m)


def test_the_answer_to_which_partner_after_a_question_is_the_partner_changed(graph):
    """'which cars are silver?', 'blue': which of them? 'car 5' paints car 5 (the question's
    partners are read again when the command is planned with the answer)."""
    _loaded(graph, "asked")
    _say(graph, "make car 1 red", thread="asked")
    _say(graph, "which cars are silver?", thread="asked")
    _say(graph, "blue", thread="asked")
    config = {"configurable": {"thread_id": "asked"}}
    assert graph.get_state(config).interrupts, "it should ask which of the silver cars"
    out = graph.invoke(Command(resume="car 5"), config)
    colours = {p.id: p.color for p in out["scene"].partners}
    assert (colours["1"], colours["5"]) == ("red", "blue"), colours
    assert _say(graph, "make it green", thread="asked")["scene"].partner("5").color == "green"


def test_a_partner_placed_facing_us_points_at_our_car_and_says_so(graph):
    _say(graph, "Stitch the surround view from the sample street", thread="facing")
    out = _say(graph, "add a black van 20 m ahead and 5 m to the left, facing us", thread="facing")
    (van,) = out["scene"].partners
    assert out["turn"].error is None, out["turn"].error
    assert (van.heading_deg, van.yaw_deg) == (None, pytest.approx(math.degrees(math.atan2(-5, -20))))
    assert "facing us" in out["messages"][-1].content


def test_a_partner_turned_to_a_heading_or_to_face_us(graph):
    _loaded(graph, "aim")
    north = _say(graph, "turn car 4 to face north", thread="aim")
    assert north["turn"].error is None and north["scene"].partner("4").heading_deg == 0
    wrapped = _say(graph, "car 4 faces 400 degrees", thread="aim")["scene"].partner("4")
    assert wrapped.heading_deg == pytest.approx(40)
    out = _say(graph, "make car 4 face us", thread="aim")
    faced = out["scene"].partner("4")
    x, y, _ = faced.ego_xyz
    assert faced.heading_deg is None and faced.yaw_deg == pytest.approx(math.degrees(math.atan2(-y, -x)))
    assert "turned car 4 (black truck) to face us" in out["messages"][-1].content.lower()


def test_two_orientations_for_one_placement_are_refused_by_the_tool():
    from pydantic import ValidationError

    from chatstitch.tools.agent_pose import PlaceRelativeArgs, TurnArgs

    with pytest.raises(ValidationError, match="at most one of yaw_deg, heading_deg, facing"):
        PlaceRelativeArgs(partner_id="6", ahead_m=20, yaw_deg=10, facing="ego")
    with pytest.raises(ValidationError, match="exactly one of by_deg, heading_deg, yaw_deg, facing"):
        TurnArgs(partner_id="6")


def test_leaving_a_partner_out_of_the_last_change_says_which_part_was_taken_back(graph):
    _loaded(graph, "left-out")
    before = {p.id: p.color for p in _say(graph, "make the trucks red", thread="left-out")["scene"].partners}
    out = _say(graph, "not car 4", thread="left-out")
    colours = {p.id: p.color for p in out["scene"].partners}
    assert (before["2"], before["4"], colours["2"], colours["4"]) == ("red", "red", "red", "black"), colours
    assert out["messages"][-1].content.startswith(
        "Took back the last change for car 4 (the rest of it stays)"
    )
    undone = {p.id: p.color for p in _say(graph, "undo", thread="left-out")["scene"].partners}
    assert (undone["2"], undone["4"]) == ("silver", "black"), undone


def test_a_question_about_a_partner_s_heading_turns_nothing(graph):
    before = _loaded(graph, "asked-heading")["scene"].partner("4")
    out = _say(graph, "does car 4 face north?", thread="asked-heading")
    assert out["scene"].partner("4").heading_deg == before.heading_deg
    assert out["messages"][-1].content.startswith("No: car 4 (black truck) faces 277 degrees from north")
    turned = _say(graph, "make car 4 face the same way as us", thread="asked-heading")["scene"].partner("4")
    assert (turned.heading_deg, turned.yaw_deg) == (None, 0)


def test_a_partner_placed_on_our_car_or_another_partner_is_said_to_overlap(graph):
    _loaded(graph, "overlap")
    ours = _say(graph, "add a sedan 1 m ahead", thread="overlap")["messages"][-1].content
    assert "Car 6 (sedan) overlaps our car (check its place)." in ours, ours
    bus = _say(graph, "add a bus 12 m ahead", thread="overlap")["messages"][-1].content
    assert "Car 7 (bus) overlaps car 1 (green van) (check its place)." in bus, bus  # the van: 15.5-20.5 m
    again = _say(graph, "move car 6 30 m forward and 5 m to the left", thread="overlap")["messages"][
        -1
    ].content
    assert "overlap" not in again, again


def test_undo_redo_and_a_correction_say_what_came_back_and_what_the_last_step_was(graph):
    _loaded(graph, "came-back")
    _say(graph, "make car 1 and car 3 yellow", thread="came-back")
    corrected = _say(graph, "no, just make car 3 orange", thread="came-back")["messages"][-1].content
    assert "now car 1 is green again; car 3 is now orange" in corrected, corrected
    moved = _say(graph, "move car 3 5 m forward", thread="came-back")["scene"].partner("3")
    undone = _say(graph, "undo", thread="came-back")
    assert undone["scene"].partner("3").distance_m < moved.distance_m
    assert undone["messages"][-1].content.endswith(
        f"; now car 3 is {undone['scene'].partner('3').distance_m:.0f} m away."
    )
    asked = _say(graph, "what did you just do?", thread="came-back")["messages"][-1].content
    assert asked.startswith("The last step: I undid the last change (moved and marked car 3"), asked


def test_a_redo_says_where_a_partner_faces_now_and_a_change_out_of_the_picture_is_said(graph):
    _loaded(graph, "redo-facing")
    for command in ("turn car 4 to face north-east", "turn car 4 30 degrees right", "again", "undo 2"):
        _say(graph, command, thread="redo-facing")
    redone = _say(graph, "redo", thread="redo-facing")["messages"][-1].content
    assert redone.endswith("; now car 4 faces 75 degrees from north, clockwise."), redone
    _say(graph, "hide car 3", thread="redo-facing")
    painted = _say(graph, "make car 3 red", thread="redo-facing")["messages"][-1].content
    assert "Car 3 is out of the picture, so this does not show; 'show car 3 again' draws it." in painted


def test_loading_says_how_many_in_view_are_behind_a_building(graph):
    """'(5 in view)' read as if car 5, behind a building, could be seen."""
    answer = _loaded(graph, "load-words")["messages"][-1].content
    assert answer.startswith(
        "Loaded 5 partners from street-partners (5 in view, 1 of them behind a building)"
    ), answer


def test_how_far_is_asked_back_and_the_answer_places_the_partner(graph):
    """'add a white sedan ahead' answered 'How far?' as a plain reply; the next turn, '20 m', was
    'not understood'. Now the question is an interrupt and the answer completes the command."""
    _say(graph, "Stitch the surround view from the sample street", thread="far")
    out = _say(graph, "add a white sedan ahead", thread="far")
    config = {"configurable": {"thread_id": "far"}}
    (asked,) = graph.get_state(config).interrupts
    assert asked.value["question"].startswith("How far, and which way?") and not out["scene"].partners
    out = graph.invoke(Command(resume="20 m"), config)
    (sedan,) = out["scene"].partners
    assert out["turn"].error is None, out["turn"].error
    assert (sedan.category, sedan.color) == ("sedan", "white")
    assert sedan.ego_xyz[:2] == pytest.approx((20, 0), abs=0.05)
    _say(graph, "move it", thread="far")
    out = graph.invoke(Command(resume="5 m to the left"), config)
    assert out["scene"].partner(sedan.id).ego_xyz[:2] == pytest.approx((20, 5), abs=0.05)


def test_the_chat_command_refuses_bad_places_in_one_line(tmp_path):
    """A file or an unwritable path as --db, a file or an unwritable place as --artifacts, a folder as
    --file, an unknown model: one line on stderr and exit code 2 (a SQLite file that is not a database
    was a 41-line traceback; an unwritable --artifacts failed at the first stitch)."""
    from chatstitch.graph.cli import chat

    app = typer.Typer()
    app.command("chat")(chat)
    app.command("other")(lambda: None)
    not_a_db = tmp_path / "notes.txt"
    not_a_db.write_text("hello")
    for args in (
        ["--db", str(not_a_db)],
        ["--db", str(tmp_path)],
        ["--db", "/proc/nonexistent/sessions.sqlite"],
        ["--db", str(tmp_path / "s.sqlite"), "--artifacts", str(not_a_db)],
        ["--db", str(tmp_path / "s.sqlite"), "--artifacts", "/proc/chatstitch-artifacts"],  # at start-up
        ["--db", str(tmp_path / "s.sqlite"), "--file", str(tmp_path)],
        ["--db", str(tmp_path / "s.sqlite"), "--model", "bogus"],  # one line, not the providers' list
    ):
        result = CliRunner().invoke(app, ["chat", *args, "-q", "-m", "hi"])
        assert result.exit_code == 2, (args, result.output)
        assert result.stderr.startswith("error: ") and len(result.stderr.splitlines()) == 1, result.output


def test_turning_a_partner_to_face_away_when_it_already_does_leaves_it_as_it_is(graph):
    """Car 4 faces away along its road (277 degrees, 'away from us' in the answers); 'make car 4 face
    away from us' turned it 29 degrees, diagonally across the road."""
    before = _loaded(graph, "away")["scene"].partner("4")
    out = _say(graph, "make car 4 face away from us", thread="away")
    assert out["turn"].error is None and out["scene"].partner("4") == before
    assert "Car 4 (black truck) already faces away from us (within 29 degrees)" in out["messages"][-1].content
    turned = _say(graph, "make car 4 face us", thread="away")["scene"].partner("4")
    assert turned.heading_deg is None and turned.yaw_deg is not None


def test_a_change_nobody_sees_is_the_note_said(graph):
    """'car 1 yellow, car 4 black' with car 1 out of the picture said 'Car 4 is drawn as a box ...'
    (or 'Car 4 is already black') and not that car 1's change does not show."""
    _loaded(graph, "unseen")
    _say(graph, "hide car 1", thread="unseen")
    out = _say(graph, "car 1 yellow, car 4 black", thread="unseen")
    assert "Car 1 is out of the picture, so this does not show" in out["messages"][-1].content
    _say(graph, "show car 5 through the buildings", thread="unseen")
    _say(graph, "hide car 5", thread="unseen")
    hidden = _say(graph, "which cars are hidden?", thread="unseen")["messages"][-1].content
    assert "shown through buildings" not in hidden, hidden  # it is out of the picture


def test_the_colour_of_a_partner_whose_model_keeps_its_own_colours_is_said_as_noted(graph):
    _loaded(graph, "kept-colours")
    for command in ("use the milk truck model for car 4", "make it blue"):
        _say(graph, command, thread="kept-colours")
    asked = _say(graph, "what colour is car 4?", thread="kept-colours")["messages"][-1].content
    assert asked == (
        "Car 4 (blue truck) is noted as blue, but its Cesium Milk Truck model keeps its own colours."
    )
    _say(graph, "use the suv model for it", thread="kept-colours")
    asked = _say(graph, "what colour is car 4?", thread="kept-colours")["messages"][-1].content
    assert asked == "Car 4 (blue truck) is blue."


MOTORBIKE = (
    "Partner car 7 is a blue motorbike at 39.95712, 116.31071, heading 92 degrees, 2.1 by 0.8 by 1.4 metres: "
    "mark it and box it"
)


def test_a_partner_of_a_kind_the_bank_has_no_model_for_is_placed_boxed_and_said_to_be_drawn_as_its_box(graph):
    """The define command failed as a whole for a motorbike: its implied asset step found no model."""
    _say(graph, "Stitch the surround view from the sample street", thread="motorbike")
    out = _say(graph, MOTORBIKE, thread="motorbike")
    assert out["turn"].error is None, out["turn"].error
    bike = out["scene"].partner("7")
    assert (bike.category, bike.color, bike.boxed, bike.asset) == ("motorbike", "blue", True, None)
    said = out["messages"][-1].content  # in the change: an overlap note would come first
    assert "(drawn as its box: the asset bank has no 3D model for a motorbike); boxed car 7" in said, said
    assert said.count("no 3D model") == 1, said
    painted = _say(graph, "make it red", thread="motorbike")["messages"][-1].content
    assert (
        painted
        == "Car 7 is now red. Car 7 is drawn as its box: the asset bank has no 3D model for a motorbike."
    )
    scooter = _say(graph, "add a scooter 12 m ahead", thread="motorbike")["scene"].partner("8")
    assert (scooter.category, scooter.length_m, scooter.width_m) == ("scooter", 1.8, 0.7)  # not a car's box
    asked = _say(graph, "use the scooter model for car 8", thread="motorbike")["messages"][-1].content
    assert asked == "The asset bank has no 3D model for a scooter: car 8 (scooter) is drawn as its box."
    seen = _say(graph, "show me car 7 through the building", thread="motorbike")
    assert seen["scene"].partner("7").rendered is False  # not drawn as some car
    said = seen["messages"][-1].content
    assert "(the asset bank has no 3D model for a motorbike); it is shown boxed" in said
    # a kind that is no vehicle at all is still refused, not placed as a car
    refused = _say(graph, "add a pedestrian 8 m ahead", thread="motorbike")
    assert "no good match for 'pedestrian'" in refused["turn"].error
    assert refused["scene"].partner_ids() == ["7", "8"]


def test_a_partner_turned_to_face_another_faces_it_and_one_turned_as_another_faces_its_way(graph):
    import math

    _loaded(graph, "face-another")
    out = _say(graph, "turn car 1 to face car 4", thread="face-another")  # it faces 164 degrees away
    assert out["turn"].error is None, out["turn"].error
    one, four = out["scene"].partner("1"), out["scene"].partner("4")
    bearing = math.degrees(math.atan2(four.ego_xyz[1] - one.ego_xyz[1], four.ego_xyz[0] - one.ego_xyz[0]))
    assert (one.yaw_deg, one.heading_deg) == (pytest.approx(bearing, abs=0.01), None)
    asked = _say(graph, "does car 1 face car 4?", thread="face-another")["messages"][-1].content
    assert asked == "Yes: car 1 (green van) faces car 4 (black truck) (within 0 degrees)."
    again = _say(graph, "turn car 1 to face car 4", thread="face-another")["messages"][-1].content
    assert "already faces car 4 (black truck) (within 0 degrees); it was not turned" in again
    alike = _say(graph, "turn car 2 the same way as car 1", thread="face-another")["scene"].partner("2")
    assert (alike.yaw_deg, alike.heading_deg) == (pytest.approx(one.yaw_deg), None)
    itself = _say(graph, "turn car 4 to face car 4", thread="face-another")["messages"][-1].content
    assert itself == "Car 4 cannot be turned to face itself. Nothing was changed."


def test_a_provider_model_without_its_api_key_is_one_line(monkeypatch):
    """'--model openai:gpt-4o-mini' with no OPENAI_API_KEY printed a 67-line traceback."""
    from chatstitch.errors import InputError

    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with pytest.raises(InputError, match="model 'openai:gpt-4o-mini': .*OPENAI_API_KEY") as raised:
        build_graph("openai:gpt-4o-mini", checkpointer=InMemorySaver())
    assert "\n" not in str(raised.value)


def test_blank_lines_piped_to_the_chat_command_are_no_turns(tmp_path, artifact_dir):
    from chatstitch.graph.cli import chat

    app = typer.Typer()
    app.command("chat")(chat)
    app.command("other")(lambda: None)
    args = ["chat", "--db", str(tmp_path / "s.sqlite"), "--artifacts", str(artifact_dir), "-q"]
    result = CliRunner().invoke(app, args, input="\n\nwhat partners are there?\n\n")
    assert result.exit_code == 0, result.output
    assert "Please type a command" not in result.output
    assert result.output.count("chatstitch> ") == 1, result.output

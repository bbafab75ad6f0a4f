"""Video: one MP4 frame per sequence frame at the sequence's times, GPS tracks aligned by time,
no half-written file, clear errors; the `chatstitch video` command function."""

from __future__ import annotations

import json
import os
import shutil
import sys
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.errors import InputError
from chatstitch.rendering.cli import video_command
from chatstitch.rendering.synthetic_world import SynthConfig, generate
from chatstitch.rendering.video import (
    HELPER_NICENESS,
    FramePlanner,
    interpolate_track,
    load_sequence,
    lower_worker_priority,
    write_video,
)
from chatstitch.stitching import load_images, load_rig, stitch


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A 6-camera ring at 240x136 with a 3-frame sequence, and the panorama of frame 0."""
    folder = tmp_path_factory.mktemp("video") / "world"
    generate(SynthConfig(n_cameras=6, fov_deg=80.0, width=240, height=136, seed=7, n_frames=3), folder)
    rig = load_rig(folder / "rig.json")
    images, _ = load_images(rig)
    return folder, stitch(rig, images, "calibrated")


def _sequence(folder: Path) -> dict:
    return json.loads((folder / "sequence" / "sequence.json").read_text())


def test_video_has_one_frame_per_sequence_frame_at_its_time(world, tmp_path):
    folder, panorama = world
    sequence = _sequence(folder)
    hidden = sequence["hidden_partner_ids"][0]
    out = tmp_path / "clip.mp4"
    report = write_video(
        folder / "sequence", out, {hidden: ("suv", "red"), 1: "van"}, panorama, progress=False
    )
    times = [f["timestamp_s"] for f in sequence["frames"]]
    assert report.frames == 3 and report.timestamps == times
    assert report.fps == pytest.approx(1.0 / sequence["frame_dt_s"])
    assert report.drawn[str(hidden)] == 3 and report.drawn["1"] == 3
    assert report.seconds_render > 0 and report.seconds_stitch > 0 and report.fps_processing > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]  # no temporary file left

    capture = cv2.VideoCapture(str(out))
    assert capture.isOpened()
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    height, width = panorama.size
    read, stamps = [], []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        read.append(frame)
        stamps.append(capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0)
    capture.release()
    assert len(read) == 3
    assert read[0].shape == (height + height % 2, width + width % 2, 3) == (report.size[1], report.size[0], 3)
    assert stamps == pytest.approx([t - times[0] for t in times], abs=1e-3)
    # The frames differ (the ego and the partners move) and are not the bare panorama.
    assert np.abs(read[0].astype(int) - read[2].astype(int)).mean() > 1.0
    plain = panorama.image.astype(int)
    assert np.abs(read[0][:height, :width].astype(int) - plain).mean() > 0.5


def test_gps_tracks_are_interpolated_to_frame_times(world, tmp_path):
    """Fixes between the frames (a separate GPS clock) give the same boxes as fixes at the frames."""
    folder, _ = world
    sequence = _sequence(folder)
    pid = sequence["hidden_partner_ids"][0]
    bank = AssetBank.load()
    exact = FramePlanner(load_sequence(folder / "sequence"), {pid: "suv"}, bank)
    records = [next(p for p in f["partners"] if p["id"] == pid) for f in sequence["frames"]]
    times = [f["timestamp_s"] for f in sequence["frames"]]
    # Fixes midway between the frames only: the frames inside are interpolated, the first and last
    # (half a step outside the fixes) extrapolated from the two nearest fixes.
    fixes = [
        {
            "timestamp_s": (times[k] + times[k + 1]) / 2,
            **{key: (records[k][key] + records[k + 1][key]) / 2 for key in ("lat", "lon", "alt")},
            "heading_deg": records[k]["heading_deg"],
        }
        for k in range(len(times) - 1)
    ]
    moved = dict(sequence)
    moved["frames"] = [
        {**f, "partners": [p for p in f["partners"] if p["id"] != pid]} for f in sequence["frames"]
    ]
    moved["tracks"] = {str(pid): fixes}
    seq_dir = tmp_path / "sequence"
    shutil.copytree(folder / "sequence", seq_dir)
    (seq_dir / "sequence.json").write_text(json.dumps(moved))
    aligned = FramePlanner(load_sequence(seq_dir), {pid: "suv"}, bank)
    for k in range(len(times)):
        _, want = exact.frame(k, None)
        _, got = aligned.frame(k, None)
        assert np.allclose(got[0].box.center, want[0].box.center, atol=0.05), k
        assert got[0].box.yaw_deg == pytest.approx(want[0].box.yaw_deg, abs=0.1)


def test_interpolate_track_headings_and_limits():
    track = np.array([[0.0, 40.0, 116.0, 10.0, 350.0], [1.0, 40.001, 116.002, 12.0, 10.0]])
    lat, lon, alt, heading = interpolate_track(track, 0.5)
    assert (lat, lon, alt) == pytest.approx((40.0005, 116.001, 11.0))
    assert heading == pytest.approx(0.0, abs=1e-9) or heading == pytest.approx(360.0)
    assert interpolate_track(track, 1.2)[0] == pytest.approx(40.0012)  # short extrapolation
    assert interpolate_track(track, 2.0) is None and interpolate_track(track, -1.0) is None


def test_bad_inputs_are_clear_input_errors(world, tmp_path):
    folder, panorama = world
    with pytest.raises(InputError, match="sequence") as info:
        write_video(tmp_path / "nothing_here", tmp_path / "a.mp4", {5: "suv"}, panorama, progress=False)
    assert "\n" not in str(info.value)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="sequence.json"):
        write_video(empty, tmp_path / "a.mp4", {5: "suv"}, panorama, progress=False)
    (empty / "sequence.json").write_text(json.dumps({"frames": [{"timestamp_s": 1.0}]}))
    with pytest.raises(InputError, match=r"frames\[0\]\.rig"):
        write_video(empty, tmp_path / "a.mp4", {5: "suv"}, panorama, progress=False)
    with pytest.raises(InputError, match=r"\.mp4"):
        write_video(folder / "sequence", tmp_path / "a.avi", {5: "suv"}, panorama, progress=False)
    with pytest.raises(InputError, match="no GPS fix for partner"):
        write_video(folder / "sequence", tmp_path / "a.mp4", {999: "suv"}, panorama, progress=False)
    with pytest.raises(InputError, match="cannot be recoloured"):
        write_video(folder / "sequence", tmp_path / "a.mp4", {5: ("jeep1", "red")}, panorama, progress=False)
    assert not list(tmp_path.glob("*.mp4")) and not list(tmp_path.glob(".*tmp*"))


def test_video_command(world, tmp_path):
    folder, panorama = world
    stitch_dir = panorama.save(tmp_path / "stitch")
    app = typer.Typer()
    app.command()(video_command)
    out = tmp_path / "movie.mp4"
    runner = CliRunner()
    args = [
        "--sequence",
        str(folder / "sequence"),
        "--result",
        str(stitch_dir),
        "--out",
        str(out),
        "--no-progress",
    ]
    done = runner.invoke(app, [*args, "--asset", "5=suv:green"])
    assert done.exit_code == 0, done.output
    assert "3 frames" in done.output and out.is_file()
    done = runner.invoke(app, args)  # no --asset: every partner, asset chosen by its category
    assert done.exit_code == 0, done.output
    drawn = json.loads(done.output.split("partners drawn (frames): ")[1].splitlines()[0])
    assert set(drawn) == {str(i) for i in _sequence(folder)["partner_ids"]}
    bad = runner.invoke(app, [*args, "--asset", "5=nonsense"])
    assert bad.exit_code == 2 and "unknown asset id" in bad.output


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread niceness is Linux's")
def test_worker_threads_yield_but_the_caller_keeps_its_priority():
    main = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    seen = {}

    def worker() -> None:
        lower_worker_priority()
        seen["worker"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    assert seen["worker"] == min(19, main + HELPER_NICENESS)
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == main

"""Video over a time sequence: restitch every frame through the cached maps, render and composite
the partners at their GPS positions interpolated to each frame's time, write an MP4.

The sequence folder is the one :mod:`chatstitch.rendering.synthetic_world` writes
(``sequence/sequence.json`` and ``sequence/frames/FFFF/rig.json`` + images); any source can write
the same file::

    {"frames": [{"timestamp_s": 0.0, "rig": "frames/0000/rig.json",
                 "ego": {"lat", "lon", "alt", "heading_deg"},            # optional: else the frame rig's
                 "partners": [{"id": 5, "lat", "lon", "alt"?, "heading_deg"?, "timestamp_s"?}]}, ...],
     "tracks": {"ego": [{"timestamp_s", "lat", "lon", "alt"?, "heading_deg"?}, ...],     # optional
                "5":   [{"timestamp_s", "lat", "lon", "alt"?, "heading_deg"?}, ...]},
     "gps_point": "box_centre" | "ground"}                                               # optional

**Time alignment** (as the paper aligns GPS time with camera frames): every GPS fix has a time
(a partner record's own ``timestamp_s``, else its frame's; ``tracks`` give fixes at any times).
Each track (the ego's and each partner's) is interpolated to each frame's timestamp: linear in
latitude, longitude and altitude, along the shorter way round for headings; up to
:data:`MAX_EXTRAPOLATION_S` beyond its first or last fix it is extrapolated from the two nearest
fixes, farther it is missing and the partner is left out of that frame (and reported). GPS
altitudes are of the box centre by default (``gps_point: "box_centre"``, the synthetic world's
convention); ``"ground"`` or a fix without altitude puts the box on the ego's ground.

Partner sizes come from ``partners`` (a list of ``Partner`` or a partners JSON file), else from
``scene.json`` beside the sequence folder, else from the asset's manifest dimensions.

The panorama's maps (a ``Panorama`` or a ``chatstitch stitch`` result folder, built from one frame
of the same rig) are re-used for every frame (``Panorama.restitch``); projection goes through the
same maps. Output: an MP4 (``mp4v``) at the sequence's frame rate (``fps`` overrides it), one video
frame per sequence frame, so frame ``k`` plays at ``timestamps[k] - timestamps[0]`` for a
regularly sampled sequence. The next frame is read and restitched on one worker thread and the
last one encoded on another while the current one is drawn (:class:`VideoReport`); renders and
placements are shared between frames (:class:`~chatstitch.rendering.frame_cache.FrameCache`:
partners are rendered from views snapped to a fine grid, so one that barely moved costs only its
blend). The video is written to a temporary file
beside ``out_mp4`` and renamed at the end (no half-written video is ever left), then re-opened to
check its frame count. Odd panorama sizes are padded by one black row/column (MPEG-4 needs even
sizes).

Sequences carry no per-frame depth, so video frames use the plain see-through style (every car
drawn at the style's opacity), not the occlusion-aware one.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.errors import InputError, validation_message
from chatstitch.rendering.composite import PartnerAsset, SeeThrough, composite_scene
from chatstitch.rendering.field_renderer import RendererName, check_renderer, require_field
from chatstitch.rendering.frame_cache import FrameCache, quantise_box
from chatstitch.stitching.panorama import Panorama
from chatstitch.stitching.rig import load_images, load_rig
from chatstitch.tools.partners import Partner, load_partners
from chatstitch.tools.perspective import PartnerBox
from chatstitch.tools.pose import GeoPose, gps_to_ego, heading_to_ego_yaw

MAX_EXTRAPOLATION_S = 0.25
"""How far past a track's first or last fix it may be extrapolated (seconds)."""
SEQUENCE_NAME = "sequence.json"


# --------------------------------------------------------------------------- the sequence file


class Fix(BaseModel):
    """One GPS fix: where, heading, and when (seconds on the sequence's clock)."""

    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)

    timestamp_s: float | None = None
    lat: float = Field(ge=-90.0, le=90.0)
    lon: float = Field(ge=-180.0, le=180.0)
    alt: float | None = None
    heading_deg: float | None = None


class PartnerFix(Fix):
    id: int | str


class FrameRecord(BaseModel):
    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)

    index: int | None = None
    timestamp_s: float
    rig: str = Field(min_length=1)
    ego: GeoPose | None = None
    partners: list[PartnerFix] = Field(default_factory=list)


class SequenceFile(BaseModel):
    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)

    frames: list[FrameRecord] = Field(min_length=1, max_length=100_000)
    tracks: dict[str, list[Fix]] = Field(default_factory=dict)
    gps_point: str = Field(default="box_centre", pattern="^(box_centre|ground)$")


class LoadedSequence(BaseModel):
    """A validated sequence: the file, the folder its paths are relative to, and where it came from."""

    model_config = ConfigDict(arbitrary_types_allowed=True)

    file: SequenceFile
    folder: Path
    path: Path

    @property
    def timestamps(self) -> list[float]:
        return [f.timestamp_s for f in self.file.frames]


def find_sequence_file(path: str | Path) -> Path:
    """``sequence.json`` given directly, in ``path``, or in ``path/sequence`` (a synthetic world)."""
    path = Path(path)
    if path.is_file():
        return path
    for candidate in (path / SEQUENCE_NAME, path / "sequence" / SEQUENCE_NAME):
        if candidate.is_file():
            return candidate
    if not path.exists():
        raise InputError(f"sequence {path}: no such folder")
    raise InputError(
        f"sequence {path}: no {SEQUENCE_NAME} there or in {path / 'sequence'}; give a sequence folder "
        "(as `chatstitch synth --frames N` writes)"
    )


def load_sequence(path: str | Path) -> LoadedSequence:
    """Read and validate a sequence (see the module docstring); one-line ``InputError`` otherwise."""
    file = find_sequence_file(path)
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"{file}: not valid JSON ({error})") from None
    if not isinstance(data, dict):
        raise InputError(f"{file}: a sequence must be a JSON object with 'frames'")
    try:
        parsed = SequenceFile.model_validate(data)
    except ValidationError as exc:
        raise InputError(validation_message(exc, str(file))) from None
    times = [f.timestamp_s for f in parsed.frames]
    for k in range(1, len(times)):
        if not times[k] > times[k - 1]:
            raise InputError(
                f"{file}: frames[{k}].timestamp_s = {times[k]:g} is not after frames[{k - 1}]'s "
                f"({times[k - 1]:g}); timestamps must increase"
            )
    for name, track in parsed.tracks.items():
        for j, fix in enumerate(track):
            if fix.timestamp_s is None:
                raise InputError(
                    f"{file}: tracks.{name}[{j}].timestamp_s is missing (every track fix needs one)"
                )
    return LoadedSequence(file=parsed, folder=file.parent, path=file)


# --------------------------------------------------------------------------- tracks


def _samples(fixes: list[tuple[float, Fix]]) -> np.ndarray:
    """(N, 5) [t, lat, lon, alt (NaN if unknown), heading (NaN if unknown)] sorted by time, unique t."""
    rows = sorted(
        (
            t,
            f.lat,
            f.lon,
            np.nan if f.alt is None else f.alt,
            np.nan if f.heading_deg is None else f.heading_deg,
        )
        for t, f in fixes
    )
    out: list[tuple] = []
    for row in rows:
        if out and abs(row[0] - out[-1][0]) < 1e-9:
            continue  # the same instant twice (a frame record and a track fix): keep the first
        out.append(row)
    return np.asarray(out, dtype=np.float64).reshape(-1, 5)


def interpolate_track(samples: np.ndarray, t: float, max_extrapolation_s: float = MAX_EXTRAPOLATION_S):
    """``(lat, lon, alt | None, heading | None)`` of an (N, 5) track at time ``t``, or None when too far out.

    Linear between the two fixes around ``t``; headings along the shorter way round. Beyond the
    ends, linear from the two nearest fixes up to ``max_extrapolation_s`` (a single fix holds).
    """
    if samples.shape[0] == 0:
        return None
    times = samples[:, 0]
    if t < times[0] - max_extrapolation_s - 1e-9 or t > times[-1] + max_extrapolation_s + 1e-9:
        return None
    if samples.shape[0] == 1:
        row = samples[0]
    else:
        j = int(np.clip(np.searchsorted(times, t) - 1, 0, samples.shape[0] - 2))
        a, b = samples[j], samples[j + 1]
        w = (t - a[0]) / (b[0] - a[0])
        row = a + w * (b - a)
        if np.isfinite(a[4]) and np.isfinite(b[4]):
            turn = (b[4] - a[4] + 180.0) % 360.0 - 180.0
            row[4] = (a[4] + w * turn) % 360.0
        else:
            row[4] = a[4] if np.isfinite(a[4]) else b[4]
        if not (np.isfinite(a[3]) and np.isfinite(b[3])):
            row[3] = a[3] if np.isfinite(a[3]) else b[3]
    alt = float(row[3]) if np.isfinite(row[3]) else None
    heading = float(row[4]) if np.isfinite(row[4]) else None
    return float(row[1]), float(row[2]), alt, heading


def _track_samples(seq: LoadedSequence, key: str) -> np.ndarray:
    fixes: list[tuple[float, Fix]] = []
    for frame in seq.file.frames:
        if key == "ego":
            if frame.ego is not None:
                ego = frame.ego
                fixes.append(
                    (
                        frame.timestamp_s,
                        Fix(lat=ego.lat, lon=ego.lon, alt=ego.alt, heading_deg=ego.heading_deg),
                    )
                )
        else:
            for record in frame.partners:
                if str(record.id) == key:
                    when = record.timestamp_s if record.timestamp_s is not None else frame.timestamp_s
                    fixes.append((when, record))
    for fix in seq.file.tracks.get(key, []):
        fixes.append((float(fix.timestamp_s), fix))  # type: ignore[arg-type]
    return _samples(fixes)


def tracked_ids(sequence: str | Path) -> set[str]:
    """The partner ids with at least one GPS fix in the sequence (its frames or its tracks)."""
    seq = load_sequence(sequence)
    ids = {str(record.id) for frame in seq.file.frames for record in frame.partners}
    return ids | {key for key in seq.file.tracks if key != "ego"}


# --------------------------------------------------------------------------- partner sizes


def _sizes(
    seq: LoadedSequence, partners: Sequence[Partner] | str | Path | None
) -> dict[str, tuple[float, float, float, str]]:
    """id -> (length, width, height, category) from the partners given, else scene.json."""
    out: dict[str, tuple[float, float, float, str]] = {}
    if partners is not None:
        listed = load_partners(partners) if isinstance(partners, str | Path) else list(partners)
        for p in listed:
            out[str(p.id)] = (p.length_m, p.width_m, p.height_m, p.category)
        return out
    scene = seq.folder.parent / "scene.json"
    if scene.is_file():
        try:
            data = json.loads(scene.read_text(encoding="utf-8"))
            for car in data.get("cars", []):
                out[str(car["id"])] = (
                    float(car["length"]),
                    float(car["width"]),
                    float(car["height"]),
                    str(car.get("category", "car")),
                )
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            raise InputError(
                f"{scene}: cars[] need id, length, width, height (or pass partners=...)"
            ) from None
    return out


# --------------------------------------------------------------------------- report


class VideoReport(BaseModel):
    """What :func:`write_video` did and how long each stage took (seconds, summed over frames).

    Reading + restitching (``seconds_read``, ``seconds_stitch``) and encoding (``seconds_write``)
    run on worker threads, beside the rendering and compositing of another frame; ``seconds_wait``
    is what the main thread waited for them. So the stages add up to more than ``seconds_total``
    when the overlap works, and ``render + composite + wait`` is about the total.
    """

    out: str
    frames: int
    timestamps: list[float]
    fps: float
    size: tuple[int, int] = Field(description="video (width, height)")
    panorama_size: tuple[int, int] = Field(description="panorama (width, height)")
    seconds_read: float
    seconds_stitch: float
    seconds_render: float
    seconds_composite: float
    seconds_write: float
    seconds_wait: float = 0.0
    seconds_total: float
    fps_processing: float
    drawn: dict[str, int] = Field(description="partner id -> frames it was drawn in")
    cache: dict[str, int] = Field(default_factory=dict, description="FrameCache hits and misses")
    renderer: str = "mesh"
    notes: list[str] = Field(default_factory=list)

    def summary(self) -> str:
        per = 1000.0 / max(self.frames, 1)
        w, h = self.panorama_size
        return (
            f"{self.frames} frames {w}x{h} in {self.seconds_total:.2f} s "
            f"({self.fps_processing:.1f} fps): read {self.seconds_read * per:.1f} ms/frame, stitch "
            f"{self.seconds_stitch * per:.1f}, render {self.seconds_render * per:.1f}, composite "
            f"{self.seconds_composite * per:.1f}, write {self.seconds_write * per:.1f}, main thread waited "
            f"{self.seconds_wait * per:.1f}"
        )


# --------------------------------------------------------------------------- writing


def _panorama(stitch_dir_or_panorama: Panorama | str | Path) -> Panorama:
    if isinstance(stitch_dir_or_panorama, Panorama):
        return stitch_dir_or_panorama
    return Panorama.load(stitch_dir_or_panorama)


def _fps(timestamps: list[float], fps: float | None, notes: list[str]) -> float:
    if fps is not None:
        value = float(fps)
        if not (math.isfinite(value) and 0.1 <= value <= 240.0):
            raise InputError(f"fps = {fps!r}: give a frame rate between 0.1 and 240")
        if len(timestamps) > 1:
            native = 1.0 / float(np.median(np.diff(timestamps)))
            if abs(native - value) > 0.01 * native:
                notes.append(
                    f"fps {value:g} differs from the sequence's {native:.3g} frames/s: the video plays at "
                    "another speed than the recording"
                )
        return value
    if len(timestamps) < 2:
        return 10.0
    steps = np.diff(timestamps)
    step = float(np.median(steps))
    if np.max(np.abs(steps - step)) > 0.1 * step:
        notes.append(
            f"frame times are irregular (steps {steps.min():.3g}..{steps.max():.3g} s); the MP4 plays them "
            f"at a constant {1.0 / step:.3g} frames/s"
        )
    return 1.0 / step


def _frame_ego(seq: LoadedSequence, ego_track: np.ndarray, k: int, rig_ego: GeoPose | None) -> GeoPose:
    frame = seq.file.frames[k]
    fix = interpolate_track(ego_track, frame.timestamp_s) if ego_track.shape[0] else None
    if fix is not None:
        lat, lon, alt, heading = fix
        if heading is None:
            heading = rig_ego.heading_deg if rig_ego is not None else 0.0
        return GeoPose(lat=lat, lon=lon, alt=alt if alt is not None else 0.0, heading_deg=heading)
    if rig_ego is not None:
        return rig_ego
    raise InputError(
        f"{seq.path}: frames[{k}] (t = {frame.timestamp_s:g} s) has no ego GPS pose (no ego record, no ego "
        "track near that time, no ego in its rig.json)"
    )


def _check_out(out_mp4: str | Path) -> Path:
    out = Path(out_mp4)
    if out.suffix.lower() != ".mp4":
        raise InputError(f"out {out}: the video file name must end in .mp4")
    if out.exists() and out.is_dir():
        raise InputError(f"out {out}: is a folder; give a file name ending in .mp4")
    return out


class FramePlanner:
    """Per frame: the ego pose and every wanted partner's box, from the time-aligned GPS tracks."""

    def __init__(
        self,
        seq: LoadedSequence,
        partners_assets: Mapping[int | str, tuple[str, Any] | str],
        bank: AssetBank,
        partners: Sequence[Partner] | str | Path | None = None,
    ) -> None:
        if not partners_assets:
            raise InputError("partners_assets: give at least one partner id -> (asset_id, colour)")
        self.seq, self.bank = seq, bank
        self.wanted: dict[str, tuple[str, Any]] = {}
        for pid, spec in partners_assets.items():
            asset_id, colour = (spec, None) if isinstance(spec, str) else tuple(spec)
            entry = bank.get(asset_id)
            if colour is not None and not entry.recolourable:
                raise InputError(
                    f"partner {pid}: asset {asset_id!r} cannot be recoloured (textured); drop the colour"
                )
            self.wanted[str(pid)] = (asset_id, colour)
        self.sizes = _sizes(seq, partners)
        self.tracks = {key: _track_samples(seq, key) for key in self.wanted}
        missing = sorted(k for k, track in self.tracks.items() if track.shape[0] == 0)
        if missing:
            raise InputError(
                f"{seq.path}: no GPS fix for partner id(s) {', '.join(missing)} in any frame or track"
            )
        self.ego_track = _track_samples(seq, "ego")
        self.box_centre = seq.file.gps_point == "box_centre"

    def frame(
        self, k: int, rig_ego: GeoPose | None, notes: list[str] | None = None
    ) -> tuple[GeoPose, list[PartnerAsset]]:
        """Frame ``k``'s ego pose and partner boxes (partners without a fix near its time are noted)."""
        notes = notes if notes is not None else []
        frame = self.seq.file.frames[k]
        ego = _frame_ego(self.seq, self.ego_track, k, rig_ego)
        items = []
        for key, (asset_id, colour) in self.wanted.items():
            fix = interpolate_track(self.tracks[key], frame.timestamp_s)
            if fix is None:
                notes.append(f"frame {k}: partner {key} has no GPS fix within {MAX_EXTRAPOLATION_S:g} s")
                continue
            lat, lon, alt, heading = fix
            entry = self.bank.get(asset_id)
            length, wid, hei, category = self.sizes.get(
                key, (entry.length_m, entry.width_m, entry.height_m, entry.category)
            )
            try:
                x, y, z = gps_to_ego(ego, lat, lon, alt)
            except InputError as error:
                notes.append(f"frame {k}: partner {key} left out ({error})")
                continue
            if not self.box_centre or alt is None:
                z += hei / 2.0  # a ground point (or the ego's ground without an altitude)
            yaw = heading_to_ego_yaw(ego.heading_deg, heading) if heading is not None else 0.0
            box = PartnerBox(center=(x, y, z), length_m=length, width_m=wid, height_m=hei, yaw_deg=yaw)
            items.append(PartnerAsset(id=key, box=box, asset_id=asset_id, colour=colour, category=category))
        return ego, items


HELPER_NICENESS = 10


def lower_worker_priority() -> None:
    """Lower the calling worker thread's priority (Linux: per-thread niceness).

    Rendering and compositing on the main thread are the critical path of a frame; the reader
    (next frame) and the encoder (last frame) have a frame's time of slack. On 2 cores the three
    compete with llvmpipe's own threads, and letting the workers yield measured 5-7 % more frames
    per second (bench/video.py). Elsewhere ``setpriority`` on a thread id is not per-thread, so
    nothing is changed.
    """
    if sys.platform.startswith("linux"):
        thread = threading.get_native_id()
        with contextlib.suppress(OSError):  # relative to what it inherited: never above the caller
            os.setpriority(
                os.PRIO_PROCESS, thread, min(19, os.getpriority(os.PRIO_PROCESS, thread) + HELPER_NICENESS)
            )


def _read_frame(seq: LoadedSequence, k: int, names: list[str]):
    """Frame ``k``'s rig and images (left to right), checked against the panorama's cameras."""
    rig_path = (seq.folder / seq.file.frames[k].rig).resolve()
    rig = load_rig(rig_path)
    ordered = [c.name for c in rig.ordered]
    if ordered != names:
        raise InputError(
            f"{rig_path}: cameras {ordered} are not the panorama's {names}; stitch one frame of this same rig"
        )
    images, _ = load_images(rig)
    return rig, images


def _read_and_restitch(
    seq: LoadedSequence,
    k: int,
    panorama: Panorama,
    planner: FramePlanner,
    cache: FrameCache | None,
):
    """Frame ``k``'s (ego, partners, notes) and restitched picture, with the seconds spent reading,
    restitching and projecting: with a ``cache`` the partners' boxes are projected into it here,
    on the reader thread, beside the drawing of the previous frame."""
    t0 = time.perf_counter()
    rig, images = _read_frame(seq, k, panorama.names)
    t1 = time.perf_counter()
    image = panorama.restitch(images)
    t2 = time.perf_counter()
    notes: list[str] = []
    ego, items = planner.frame(k, rig.ego, notes)
    if cache is not None:
        for item in items:
            cache.project(panorama, quantise_box(item.box))
    return (ego, items, notes), image, t1 - t0, t2 - t1, time.perf_counter() - t2


def _write_frame(writer: cv2.VideoWriter, picture: np.ndarray, size: tuple[int, int]) -> float:
    """Pad ``picture`` to the video's even ``size`` and encode it; returns the seconds it took."""
    t0 = time.perf_counter()
    height, width = picture.shape[:2]
    if (width, height) != size:
        picture = cv2.copyMakeBorder(
            picture, 0, size[1] - height, 0, size[0] - width, cv2.BORDER_CONSTANT, value=(0, 0, 0)
        )
    writer.write(picture)
    return time.perf_counter() - t0


def write_video(
    sequence_dir: str | Path,
    out_mp4: str | Path,
    partners_assets: Mapping[int | str, tuple[str, Any] | str],
    stitch_dir_or_panorama: Panorama | str | Path,
    fps: float | None = None,
    progress: bool = True,
    *,
    partners: Sequence[Partner] | str | Path | None = None,
    bank: AssetBank | None = None,
    style: SeeThrough | Mapping[str, Any] | None = None,
    marks: bool = False,
    labels: bool = True,
    renderer: RendererName = "mesh",
    frame_cache: bool = True,
) -> VideoReport:
    """Composite every frame of a sequence and write an MP4 (see the module docstring).

    ``partners_assets``: partner id -> ``(asset_id, colour)`` (colour None for the asset's own) or
    just an asset id. ``fps``: None uses the sequence's rate. ``renderer``: ``"mesh"`` (default)
    or ``"field"`` (every asset needs a trained field). Renders and placements are shared between
    frames through one :class:`~chatstitch.rendering.frame_cache.FrameCache` (``frame_cache=False``:
    every partner rendered afresh at its exact view, for comparison). Returns a :class:`VideoReport`;
    bad input (folder, ids, assets, colours, an unwritable output) is a one-line ``InputError``.
    """
    clock = time.perf_counter()
    out = _check_out(out_mp4)
    seq = load_sequence(sequence_dir)
    panorama = _panorama(stitch_dir_or_panorama)
    bank = bank if bank is not None else AssetBank.default()
    style = SeeThrough.parse(style)
    renderer = check_renderer(renderer)
    planner = FramePlanner(seq, partners_assets, bank, partners)
    if renderer == "field":
        for asset_id, _ in planner.wanted.values():
            require_field(bank, asset_id)
    notes: list[str] = []
    timestamps = seq.timestamps
    rate = _fps(timestamps, fps, notes)
    height, width = panorama.size
    size = (width + width % 2, height + height % 2)

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp-{os.getpid()}.mp4")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), rate, size)
    if not writer.isOpened():
        writer.release()
        tmp.unlink(missing_ok=True)
        raise InputError(
            f"out {out}: OpenCV could not open an MP4 writer there (folder not writable, or no mp4v)"
        )
    seconds = dict(read=0.0, stitch=0.0, render=0.0, composite=0.0, write=0.0, wait=0.0)
    drawn = {key: 0 for key in planner.wanted}
    cache = FrameCache() if frame_cache else None
    n = len(seq.file.frames)
    bar = None
    # Reading + restitching the next frame and encoding the last one run on two worker threads
    # (cv2 and file reads release the GIL) while this thread renders and composites.
    reader = ThreadPoolExecutor(
        max_workers=1, thread_name_prefix="chatstitch-video-read", initializer=lower_worker_priority
    )
    encoder = ThreadPoolExecutor(
        max_workers=1, thread_name_prefix="chatstitch-video-write", initializer=lower_worker_priority
    )
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, desc="video", unit="frame")
    try:
        pending = reader.submit(_read_and_restitch, seq, 0, panorama, planner, cache)
        written = None
        for k in range(n):
            t0 = time.perf_counter()
            (ego, items, frame_notes), image, read_s, stitch_s, project_s = pending.result()
            if k + 1 < n:
                pending = reader.submit(_read_and_restitch, seq, k + 1, panorama, planner, cache)
            t1 = time.perf_counter()
            notes.extend(frame_notes)
            scene = composite_scene(
                panorama,
                items,
                bank=bank,
                image=image,
                ego=ego,
                style=style,
                marks=marks,
                labels=labels,
                renderer=renderer,
                cache=cache,
            )
            for outcome in scene.partners:
                if outcome.drawn:
                    drawn[str(outcome.id)] += 1
            t2 = time.perf_counter()
            if written is not None:
                seconds["write"] += written.result()  # one frame in flight at most: memory stays flat
            written = encoder.submit(_write_frame, writer, scene.image, size)
            t3 = time.perf_counter()
            seconds["read"] += read_s
            seconds["stitch"] += stitch_s
            seconds["render"] += scene.seconds_render
            seconds["composite"] += (t2 - t1) - scene.seconds_render + project_s  # projection: reader
            seconds["wait"] += (t1 - t0) + (t3 - t2)
            if bar is not None:
                bar.update(1)
        if written is not None:
            seconds["write"] += written.result()
        writer.release()
        t5 = time.perf_counter()
        check = cv2.VideoCapture(str(tmp))
        count = int(check.get(cv2.CAP_PROP_FRAME_COUNT)) if check.isOpened() else -1
        check.release()
        if count != n:
            raise InputError(f"out {out}: the MP4 written holds {count} frames, not {n} (disk full?)")
        os.replace(tmp, out)
        seconds["write"] += time.perf_counter() - t5
    except BaseException:
        writer.release()
        tmp.unlink(missing_ok=True)
        raise
    finally:
        reader.shutdown(wait=True, cancel_futures=True)
        encoder.shutdown(wait=True, cancel_futures=True)
        if bar is not None:
            bar.close()
    total = time.perf_counter() - clock
    return VideoReport(
        out=str(out),
        frames=len(seq.file.frames),
        timestamps=timestamps,
        fps=rate,
        size=size,
        panorama_size=(width, height),
        seconds_read=round(seconds["read"], 4),
        seconds_stitch=round(seconds["stitch"], 4),
        seconds_render=round(seconds["render"], 4),
        seconds_composite=round(seconds["composite"], 4),
        seconds_write=round(seconds["write"], 4),
        seconds_wait=round(seconds["wait"], 4),
        seconds_total=round(total, 4),
        fps_processing=round(len(seq.file.frames) / max(total, 1e-9), 3),
        drawn=drawn,
        cache=cache.stats if cache is not None else {},
        renderer=renderer,
        notes=notes,
    )


# --------------------------------------------------------------------------- benchmark

ASSET_FOR_CATEGORY = {
    "sedan": "sedan",
    "suv": "suv",
    "hatchback": "hatchback",
    "van": "van",
    "pickup": "pickup",
    "truck": "truck",
}


def bench_video(
    width: int = 1280,
    n_frames: int = 20,
    work_dir: str | Path | None = None,
    seed: int = 7,
    progress: bool = False,
) -> dict:
    """Time :func:`write_video` on a synthetic 360-degree ring whose panorama is about ``width`` px wide.

    Six 80-degree cameras are sized so that the calibrated cylinder is ``width`` px round
    (``2 pi f = width``); every partner of the world (the moving cars and the hidden one) is
    rendered with the asset of its category. World generation and the one-off stitch are not
    timed; reading frames, restitching, rendering, compositing and writing are (see
    :class:`VideoReport`). Also reported: the process CPU time of the run (all threads) and the
    load average before it, since wall-clock fps on a shared machine depends on its other load.
    ``work_dir`` keeps the world and the MP4 there; by default a temporary folder is used and
    removed. Returns the report plus the set-up as a dict.
    """
    import tempfile

    scratch = tempfile.TemporaryDirectory(prefix="chatstitch-bench-") if work_dir is None else None
    base = Path(work_dir) if work_dir is not None else Path(scratch.name)  # type: ignore[union-attr]
    try:
        result = _bench_in(base, width, n_frames, seed, progress)
    finally:
        if scratch is not None:
            scratch.cleanup()
    if scratch is not None:
        result["work_dir"] = None  # removed
    return result


def bench_world(base: Path, width: int, n_frames: int, seed: int = 7, reuse: bool = False):
    """The benchmark's world under ``base/world`` (generated unless ``reuse`` finds it), its panorama
    and the partner id -> (asset id, None) map: every partner with the asset of its category.

    Six 80-degree cameras are sized so that the calibrated cylinder is ``width`` px round
    (``2 pi f = width``). Returns ``(world, panorama, assets, seconds_generate, seconds_stitch)``.
    """
    from chatstitch.rendering.synthetic_world import SynthConfig, generate
    from chatstitch.stitching.stitcher import stitch

    fov = 80.0
    cam_w = int(round(width / (2 * math.pi) * 2 * math.tan(math.radians(fov / 2))))
    cam_h = int(round(cam_w * 9 / 16))
    world = base / "world"
    config = SynthConfig(n_cameras=6, fov_deg=fov, width=cam_w, height=cam_h, seed=seed, n_frames=n_frames)
    t0 = time.perf_counter()
    stamp = base / "world-config.json"  # what the world there was generated with
    wanted = config.model_dump_json()
    if not (reuse and stamp.is_file() and stamp.read_text(encoding="utf-8") == wanted):
        generate(config, world, overwrite=True)
        stamp.write_text(wanted, encoding="utf-8")
    t1 = time.perf_counter()
    sequence_file = world / "sequence" / SEQUENCE_NAME
    rig = load_rig(world / "rig.json")
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "calibrated")
    t2 = time.perf_counter()
    scene = json.loads((world / "scene.json").read_text(encoding="utf-8"))
    categories = {str(c["id"]): str(c["category"]).lower() for c in scene["cars"]}
    sequence = json.loads(sequence_file.read_text(encoding="utf-8"))
    assets = {
        str(pid): (ASSET_FOR_CATEGORY.get(categories[str(pid)], "sedan"), None)
        for pid in sequence["partner_ids"]
    }
    return world, panorama, assets, t1 - t0, t2 - t1


def _bench_in(base: Path, width: int, n_frames: int, seed: int, progress: bool) -> dict:
    world, panorama, assets, seconds_generate, seconds_stitch = bench_world(base, width, n_frames, seed)
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else None
    cpu = time.process_time()
    report = write_video(world / "sequence", base / "bench.mp4", assets, panorama, progress=progress)
    cpu = time.process_time() - cpu
    return {
        "report": report.model_dump(),
        "summary": report.summary(),
        "camera_size": list(panorama.source_sizes[0][::-1]),
        "panorama_size": list(report.panorama_size),
        "partners": {k: v[0] for k, v in assets.items()},
        "seconds_generate": round(seconds_generate, 3),
        "seconds_first_stitch": round(seconds_stitch, 3),
        "cpu_count": os.cpu_count(),
        "cpu_seconds": round(cpu, 3),
        "fps_per_cpu_second": round(report.frames / max(cpu, 1e-9), 2),
        "load_average_before": load_before,
        "work_dir": str(base),
        "command": f"python -m chatstitch.rendering.video {width} {n_frames}",
    }


def main(argv: Sequence[str] | None = None) -> None:  # pragma: no cover - a benchmark entry point
    """``python -m chatstitch.rendering.video [WIDTH] [FRAMES]``: print :func:`bench_video` as JSON."""
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    width = int(args[0]) if args else 1280
    frames = int(args[1]) if len(args) > 1 else 20
    result = bench_video(width=width, n_frames=frames, progress=True)
    print(json.dumps({k: v for k, v in result.items() if k != "report"}, indent=2))
    print(result["summary"])


if __name__ == "__main__":  # pragma: no cover
    main()

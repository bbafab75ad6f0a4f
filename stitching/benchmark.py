"""The stitching benchmark (``chatstitch eval``): our methods and the peers, side by side, one run.

Protocol (the paper's, extended to N images; see ``metrics``): per set, the mean over its seams of
overlap-only PSNR, gain-normalised PSNR and SSIM; per method, its successful sets sorted by PSNR
and split Easy / Moderate / Hard at 30% / 60%. A method that returns no panorama, or one whose
canvas exceeds ``MAX_CANVAS_FACTOR`` x the inputs' area, has failed that set. Peers that expose no
per-camera warps (OpenCV's Stitcher) report success and time only.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from chatstitch.errors import ChatStitchError, InputError
from chatstitch.stitching.canvas import MAX_CANVAS_FACTOR
from chatstitch.stitching.metrics import mean_or_none, score_set
from chatstitch.stitching.rig import Rig, load_images, load_rig, rig_from_folder
from chatstitch.stitching.stitcher import available_methods, stitch


def shared_data() -> Path:
    """The project's ``../shared/data`` (beside a checkout), or $CHATSTITCH_SHARED_DATA."""
    override = os.environ.get("CHATSTITCH_SHARED_DATA")
    candidates = [Path(override)] if override else []
    candidates += [
        Path(__file__).resolve().parents[2] / "shared" / "data",
        Path.cwd().parent / "shared" / "data",
    ]
    return next((c for c in candidates if c.is_dir()), candidates[0])


# Real folders have no calibration; their horizontal FOV is an assumption stated in the table.
REAL_SETS = {
    "weir": ("real_sets/weir", 60.0),
    "exposure_error": ("real_sets/exposure_error", 60.0),
    "budapest": ("real_sets/budapest", 50.0),
    "udisd_000001": ("pairs/udisd_train_000001", 60.0),
}
SPLITS = (("easy", 0.0, 0.3), ("moderate", 0.3, 0.6), ("hard", 0.6, 1.0))
SYNTH_FOV_RANGE = (64.0, 90.0)
SYNTH_OVERLAP_RANGE = (0.05, 0.40)
SYNTH_BASELINE_SCALES = (0.5, 1.0, 1.5)
SYNTH_SIZE = (640, 360)


@dataclass
class BenchConfig:
    sets: list[str] = field(default_factory=lambda: ["synthetic", "real"])
    methods: list[str] | None = None
    synthetic_per_n: int = 20
    synthetic_cameras: tuple[int, int] = (2, 6)
    folder_fov_deg: float | None = None
    work_dir: Path = Path("bench/work")


@dataclass
class BenchSet:
    name: str
    group: str
    rig: Rig
    detail: str = ""


@dataclass
class Row:
    set: str
    group: str
    n: int
    method: str
    success: bool
    seconds: float
    error: str | None = None
    psnr: float | None = None
    gpsnr: float | None = None
    ssim: float | None = None
    overlap_frac: float | None = None
    artefact: float | None = None  # mean seam artefact of the composite (our methods only)
    canvas: list[int] | None = None
    detail: str = ""


def all_methods(with_ablations: bool = False) -> list[str]:
    """Our methods then the peers; the ablations only when asked for."""
    from chatstitch.stitching.peers import PEERS

    return [*available_methods(with_ablations), *PEERS]


def synthetic_sets(config: BenchConfig, progress: bool) -> list[BenchSet]:
    """Deterministic synthetic rings: FOV, overlap and mount baseline spread over the hidden rigs' range."""
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    low, high = config.synthetic_cameras
    out = []
    plans = [(n, k) for n in range(low, high + 1) for k in range(config.synthetic_per_n)]
    for n, k in tqdm(plans, desc="synthetic sets", disable=not progress, unit="set"):
        spread = k / max(1, config.synthetic_per_n - 1)
        fov = SYNTH_FOV_RANGE[0] + (SYNTH_FOV_RANGE[1] - SYNTH_FOV_RANGE[0]) * (
            (k * 7) % config.synthetic_per_n
        ) / max(1, config.synthetic_per_n - 1)
        overlap = SYNTH_OVERLAP_RANGE[0] + (SYNTH_OVERLAP_RANGE[1] - SYNTH_OVERLAP_RANGE[0]) * spread
        scale = SYNTH_BASELINE_SCALES[k % len(SYNTH_BASELINE_SCALES)]
        name = f"synth_n{n}_{k:02d}"
        synth_config = SynthConfig(
            n_cameras=n,
            fov_deg=round(fov, 1),
            overlap=round(overlap, 3),
            baseline_scale=scale,
            width=SYNTH_SIZE[0],
            height=SYNTH_SIZE[1],
            seed=1000 * n + k,
        )
        # The cache is keyed by the whole configuration: another --per-n spreads the sets differently.
        digest = hashlib.sha256(synth_config.model_dump_json().encode()).hexdigest()[:10]
        folder = config.work_dir / "synthetic" / f"{name}-{digest}"
        if not (folder / "rig.json").is_file():
            generate(synth_config, folder, overwrite=True)
        detail = f"fov {synth_config.fov_deg:g}, overlap {synth_config.overlap:.0%}, baseline x{scale:g}"
        out.append(BenchSet(name, f"synthetic N={n}", load_rig(folder / "rig.json"), detail))
    return out


def real_sets(config: BenchConfig) -> list[BenchSet]:
    data = shared_data()
    if not data.is_dir():
        raise InputError(
            f"{data}: shared data not found; set CHATSTITCH_SHARED_DATA or pass rig files to --sets"
        )
    out = []
    for name, (relative, fov) in REAL_SETS.items():
        fov = config.folder_fov_deg or fov
        out.append(
            BenchSet(name, f"real: {name}", rig_from_folder(data / relative, fov), f"assumed FOV {fov:g}")
        )
    return out


def user_set(spec: str, config: BenchConfig) -> BenchSet:
    path = Path(spec)
    if path.is_file():
        rig = load_rig(path)
        return BenchSet(rig.name, f"rig: {rig.name}", rig)
    if path.is_dir():
        if (path / "rig.json").is_file():
            rig = load_rig(path / "rig.json")
            return BenchSet(rig.name, f"rig: {rig.name}", rig)
        if config.folder_fov_deg is None:
            raise InputError(f"--sets {spec}: a folder of images also needs --fov DEG")
        rig = rig_from_folder(path, config.folder_fov_deg)
        return BenchSet(rig.name, f"folder: {rig.name}", rig, f"FOV {config.folder_fov_deg:g}")
    raise InputError(f"--sets {spec}: not 'synthetic', 'real', a rig JSON file or a folder")


def collect_sets(config: BenchConfig, progress: bool) -> list[BenchSet]:
    sets: list[BenchSet] = []
    for spec in config.sets:
        if spec == "synthetic":
            sets += synthetic_sets(config, progress)
        elif spec == "real":
            sets += real_sets(config)
        else:
            sets.append(user_set(spec, config))
    return sets


def applicable(bench_set: BenchSet, method: str) -> bool:
    """The calibrated cylinder needs extrinsics; sets without them do not count against it."""
    return method != "calibrated" or bench_set.rig.has_extrinsics


def run_one(bench_set: BenchSet, images: list[np.ndarray], method: str) -> Row:
    from chatstitch.stitching.peers import PEERS, run_peer

    base = {
        "set": bench_set.name,
        "group": bench_set.group,
        "n": len(images),
        "method": method,
        "detail": bench_set.detail,
    }
    input_area = sum(im.shape[0] * im.shape[1] for im in images)
    if method in PEERS:
        result = run_peer(method, images)
        if result.panorama is None:
            return Row(**base, success=False, seconds=result.seconds, error=result.error)
        canvas = list(result.panorama.shape[:2])
        scores = score_set(result.warped, closed=False) if result.warped else None
        dropped = len(images) - len(result.kept) if result.kept is not None else 0
        error = f"dropped {dropped} of {len(images)} images" if dropped else None
        return _scored_row(base, result.seconds, canvas, input_area, scores, error, complete=not dropped)
    start = time.perf_counter()
    try:
        panorama = stitch(bench_set.rig, images, method)
    except ChatStitchError as failure:
        return Row(**base, success=False, seconds=time.perf_counter() - start, error=str(failure))
    seconds = time.perf_counter() - start
    scores = score_set(list(zip(panorama.warped, panorama.warp_masks)), closed=panorama.closed)
    row = _scored_row(base, seconds, list(panorama.size), input_area, scores, None, complete=True)
    if row.success:
        row.artefact = panorama.report["mean_seam_artefact"]
    return row


def _scored_row(base, seconds, canvas, input_area, scores, error, complete) -> Row:
    too_big = canvas[0] * canvas[1] > MAX_CANVAS_FACTOR * input_area
    success = complete and not too_big
    if too_big:
        error = f"canvas {canvas[1]}x{canvas[0]} exceeds {MAX_CANVAS_FACTOR:g}x the input area"
    values = {}
    if scores is not None and success:
        values = {
            "psnr": scores.psnr,
            "gpsnr": scores.gpsnr,
            "ssim": scores.ssim,
            "overlap_frac": scores.overlap_frac,
        }
    return Row(**base, success=success, seconds=seconds, error=error, canvas=canvas, **values)


def run_benchmark(config: BenchConfig, out_dir: Path, progress: bool = False) -> str:
    """Run every method on every set; write results.json, table.md and plot.png; return the table."""
    methods = config.methods or all_methods()
    known = all_methods(with_ablations=True)
    unknown = [m for m in methods if m not in known]
    if unknown:
        raise InputError(f"--methods: unknown {', '.join(unknown)}; choose from {', '.join(known)}")
    sets = collect_sets(config, progress)
    rows: list[Row] = []
    jobs = [(s, m) for s in sets for m in methods if applicable(s, m)]
    with tqdm(total=len(jobs), desc="eval", disable=not progress, unit="run") as bar:
        for bench_set in sets:
            images, _ = load_images(bench_set.rig)
            for method in (m for m in methods if applicable(bench_set, m)):
                bar.set_postfix_str(f"{bench_set.name} {method}")
                rows.append(run_one(bench_set, images, method))
                bar.update(1)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps([asdict(r) for r in rows], indent=1) + "\n")
    table = render_tables(rows, methods)
    (out_dir / "table.md").write_text(table + "\n")
    plot(rows, methods, out_dir / "plot.png")
    return table


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def splits(values: list[float]) -> list[float | None]:
    """Means of the Easy / Moderate / Hard thirds of values sorted best first (30% / 60% cuts)."""
    ordered = sorted(values, reverse=True)
    count = len(ordered)
    return [mean_or_none(ordered[int(round(lo * count)) : int(round(hi * count))]) for _, lo, hi in SPLITS]


def render_tables(rows: list[Row], methods: list[str]) -> str:
    """Markdown: one paper-style table per family of sets (all synthetic; each real set; each rig)."""
    families: dict[str, list[Row]] = {}
    for row in rows:
        family = "synthetic (all N)" if row.group.startswith("synthetic") else row.group
        families.setdefault(family, []).append(row)
    parts = []
    for family, family_rows in families.items():
        parts.append(_family_table(family, family_rows, methods))
    synthetic = [r for r in rows if r.group.startswith("synthetic")]
    if synthetic:
        parts.append(_per_n_table(synthetic, methods))
    return "\n\n".join(parts)


def _family_table(family: str, rows: list[Row], methods: list[str]) -> str:
    set_count = len({r.set for r in rows})
    header = (
        f"### {family} ({set_count} set{'s' if set_count != 1 else ''})\n\n"
        "| method | success | PSNR easy | PSNR moderate | PSNR hard | PSNR mean | gain-norm. PSNR | "
        "SSIM easy | SSIM moderate | SSIM hard | SSIM mean | overlap frac | seam artefact | "
        "PSNR / identity | time s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    identity_psnr = mean_or_none(r.psnr for r in rows if r.method == "identity" and r.success)
    lines = [header]
    for method in methods:
        mine = [r for r in rows if r.method == method]
        if not mine:
            continue
        ok = [r for r in mine if r.success]
        psnrs = [r.psnr for r in ok if r.psnr is not None]
        ssims = [r.ssim for r in ok if r.ssim is not None]
        p_e, p_m, p_h = splits(psnrs) if psnrs else (None, None, None)
        s_e, s_m, s_h = splits(ssims) if ssims else (None, None, None)
        mean_psnr = mean_or_none(psnrs)
        ratio = mean_psnr / identity_psnr if mean_psnr is not None and identity_psnr else None
        lines.append(
            f"| {method} | {len(ok)}/{len(mine)} | {_fmt(p_e)} | {_fmt(p_m)} | {_fmt(p_h)} | "
            f"{_fmt(mean_psnr)} | "
            f"{_fmt(mean_or_none(r.gpsnr for r in ok))} | {_fmt(s_e, 3)} | {_fmt(s_m, 3)} | {_fmt(s_h, 3)} | "
            f"{_fmt(mean_or_none(ssims), 3)} | {_fmt(mean_or_none(r.overlap_frac for r in ok), 3)} | "
            f"{_fmt(mean_or_none(r.artefact for r in ok))} | {_fmt(ratio, 3)} | "
            f"{_fmt(mean_or_none(r.seconds for r in mine))} |"
        )
    errors = sorted({f"{r.method}: {r.error}" for r in rows if r.error and len(rows) <= 40})
    if errors:
        lines.append("\n" + "\n".join(f"- {e}" for e in errors[:12]))
    return "\n".join(lines)


def _per_n_table(rows: list[Row], methods: list[str]) -> str:
    counts = sorted({r.n for r in rows})
    lines = [
        "### synthetic, by camera count: mean PSNR (success rate)\n",
        "| method | " + " | ".join(f"N={n}" for n in counts) + " |",
        "|---|" + "---|" * len(counts),
    ]
    for method in methods:
        cells = []
        for n in counts:
            mine = [r for r in rows if r.method == method and r.n == n]
            if not mine:
                cells.append("-")
                continue
            ok = [r for r in mine if r.success]
            cells.append(f"{_fmt(mean_or_none(r.psnr for r in ok))} ({len(ok)}/{len(mine)})")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(rows: list[Row], methods: list[str], path: Path) -> None:
    """Two panels per set group and method: mean seam PSNR of the successes, and the success rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(dict.fromkeys(r.group for r in rows))
    width = 0.8 / max(1, len(methods))
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(max(6.0, 1.4 * len(groups) + 2), 6.4), sharex=True)
    for index, method in enumerate(methods):
        psnr, success = [], []
        for group in groups:
            mine = [r for r in rows if r.group == group and r.method == method]
            ok = [r for r in mine if r.success]
            psnr.append(mean_or_none(r.psnr for r in ok) or 0.0)
            success.append(len(ok) / len(mine) if mine else 0.0)
        xs = np.arange(len(groups)) + index * width
        top.bar(xs, psnr, width, label=method)
        bottom.bar(xs, success, width, label=method)
    top.set_ylabel("mean seam PSNR, dB\n(0: failed or no warps)")
    bottom.set_ylabel("success rate")
    bottom.set_ylim(0, 1.05)
    bottom.set_xticks(np.arange(len(groups)) + 0.4 - width / 2, groups, rotation=30, ha="right", fontsize=8)
    top.legend(fontsize=7, ncol=3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)

"""The ``chatstitch`` command line.

Every user mistake is one line on stderr (what is wrong, where, what to do) and exit code 2;
other deliberate failures (a stitch that cannot be done) exit 1; never a traceback for either.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from tqdm import tqdm

from chatstitch.cli_errors import user_errors
from chatstitch.errors import InputError, validation_message

app = typer.Typer(
    name="chatstitch",
    help="Talk to a vehicle's surround view: stitch cameras, mark partners, render them through buildings.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _register_sub_apps() -> None:
    from chatstitch.asset_bank.cli import assets_app
    from chatstitch.graph.cli import chat
    from chatstitch.graph.demo import demo_command
    from chatstitch.rendering.cli import composite_command, render_command, video_command
    from chatstitch.stitching.svudis.cli import train_command, train_composition_command

    app.add_typer(assets_app, name="assets", help="The 3D asset bank: list, show, add vehicle models.")
    app.command("composite")(composite_command)
    app.command("video")(video_command)
    app.command("render")(render_command)
    app.command("chat")(chat)
    app.command("demo")(demo_command)
    app.command("train")(train_command)
    app.command("train-composition")(train_composition_command)


def _warn(message: str) -> None:
    typer.echo(f"warning: {message}", err=True)


def resolve_rig(rig: Path | None, images: Path | None, fov: float | None, closed: bool):
    """The rig from --rig, or from --images with --fov; exactly one of the two ways."""
    from chatstitch.stitching.rig import load_rig, rig_from_folder

    if (rig is None) == (images is None):
        raise InputError("give either --rig RIG.json or --images DIR with --fov DEG")
    if rig is not None:
        if fov is not None:
            raise InputError("--fov applies to --images only; a rig file carries its own K")
        loaded = load_rig(rig)
        return loaded.model_copy(update={"closed": True}).with_root(loaded.root) if closed else loaded
    if fov is None:
        raise InputError(f"--images {images}: also give --fov DEG, the cameras' horizontal field of view")
    return rig_from_folder(images, fov, closed=closed)


RigOption = Annotated[Path | None, typer.Option("--rig", help="rig JSON file (see README: Rig file)")]
ImagesOption = Annotated[
    Path | None, typer.Option("--images", help="folder of images, left to right by file name (with --fov)")
]
FovOption = Annotated[
    float | None, typer.Option("--fov", help="horizontal field of view in degrees (with --images)")
]
ClosedOption = Annotated[bool, typer.Option("--closed", help="the cameras form a 360-degree ring")]


@app.command()
@user_errors
def stitch(
    out: Annotated[
        Path, typer.Option("--out", help="output folder (created; a previous result is replaced)")
    ],
    rig: RigOption = None,
    images: ImagesOption = None,
    fov: FovOption = None,
    closed: ClosedOption = False,
    method: Annotated[
        str,
        typer.Option(
            "--method",
            help="svudis (default: network or calibration + test-time mesh adaptation) | identity | "
            "calibrated | homography | mesh | svudis-best-start (an open calibrated chain may start from "
            "features + RANSAC where they agree better; slower) | svudis-features | svudis-dp-seams or "
            "svudis-network-seams (seams by OpenCV's DP cut or by the composition network), or an ablation "
            "such as svudis-no-adaptation",
        ),
    ] = "svudis",
    adapt_steps: Annotated[
        int | None,
        typer.Option("--adapt-steps", min=0, help="test-time adaptation steps per camera (0: none)"),
    ] = None,
) -> None:
    """Stitch a rig into a panorama and write the Panorama contract files to --out."""
    from dataclasses import replace

    from chatstitch.stitching.rig import load_images
    from chatstitch.stitching.stitcher import DEFAULT_ADAPTATION, STAGES
    from chatstitch.stitching.stitcher import stitch as run_stitch

    the_rig = resolve_rig(rig, images, fov, closed)
    chosen = method
    adapt_config = None if adapt_steps is None else replace(DEFAULT_ADAPTATION, steps=adapt_steps)
    pictures, warnings = load_images(the_rig)
    for warning in warnings:
        _warn(warning)
    with tqdm(
        total=len(STAGES) + 1, desc=f"stitch {the_rig.name} ({chosen})", unit="stage", file=sys.stderr
    ) as bar:
        panorama = run_stitch(
            the_rig, pictures, chosen, on_stage=lambda stage: bar.update(1), adapt_config=adapt_config
        )
        bar.set_postfix_str("saving")
        panorama.save(out)
        bar.update(1)
    report = panorama.report
    height, width = panorama.size
    psnr = report.get("mean_psnr")
    typer.echo(
        f"wrote {out}/panorama.png ({width}x{height}), {len(panorama.names)} cameras, method {chosen}, "
        f"mean seam PSNR {psnr:.2f} dB, SSIM {report.get('mean_ssim') or float('nan'):.3f}, "
        f"{report['timings_s']['total']:.2f} s"
        if psnr is not None
        else f"wrote {out}/panorama.png ({width}x{height}); no seam overlaps enough to score"
    )


@app.command()
@user_errors
def synth(
    out: Annotated[Path, typer.Option("--out", help="output folder for the synthetic rig")],
    cameras: Annotated[int, typer.Option("--cameras", "-n", help="number of cameras (2..8)")] = 6,
    fov: Annotated[
        float, typer.Option("--fov", help="horizontal field of view of each camera, degrees")
    ] = 70.0,
    overlap: Annotated[
        float, typer.Option("--overlap", help="fraction of the FOV shared by neighbours")
    ] = 0.15,
    width: Annotated[int, typer.Option("--width", help="image width in pixels")] = 640,
    height: Annotated[int, typer.Option("--height", help="image height in pixels")] = 360,
    frames: Annotated[int, typer.Option("--frames", help="length of the time sequence (0: one frame)")] = 0,
    seed: Annotated[int, typer.Option("--seed", help="random seed; same seed, same world")] = 0,
    photos: Annotated[
        Path | None, typer.Option("--photos", help="folder of photos to texture buildings")
    ] = None,
    baseline: Annotated[
        float, typer.Option("--baseline", help="scale of the camera mount offsets (parallax)")
    ] = 1.0,
    ring: Annotated[
        bool | None, typer.Option("--ring/--arc", help="force a closed ring or an open arc")
    ] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace an existing --out")] = False,
) -> None:
    """Render a synthetic street from a ring of cameras on a vehicle, with ground truth."""
    from pydantic import ValidationError

    from chatstitch.rendering.synthetic_world import SynthConfig, generate
    from chatstitch.stitching.rig import load_rig

    try:
        config = SynthConfig(
            n_cameras=cameras,
            fov_deg=fov,
            overlap=overlap,
            width=width,
            height=height,
            n_frames=frames,
            seed=seed,
            photos_dir=photos,
            baseline_scale=baseline,
            closed=ring,
        )
    except ValidationError as error:
        raise InputError(validation_message(error, "synth")) from None
    result = generate(config, out, progress=True, overwrite=overwrite)
    rig = load_rig(result.rig)
    frames_note = f", {len(result.frame_rigs)} frames in {result.sequence.parent}" if result.sequence else ""
    typer.echo(
        f"wrote {result.rig} ({cameras} cameras, {'closed ring' if rig.closed else 'open arc'}), "
        f"ground truth in {result.scene}{frames_note}; {result.render_seconds:.1f} s rendering"
    )


@app.command("eval")
@user_errors
def evaluate(
    out: Annotated[Path, typer.Option("--out", help="folder for results.json, table.md and plot.png")] = Path(
        "bench/results"
    ),
    sets: Annotated[
        str, typer.Option("--sets", help="comma list of: synthetic, real, or rig JSON / folders")
    ] = ("synthetic,real"),
    methods: Annotated[
        str, typer.Option("--methods", help="comma list of methods and peers (default: all)")
    ] = "",
    per_n: Annotated[int, typer.Option("--per-n", help="synthetic sets per camera count")] = 20,
    min_cameras: Annotated[int, typer.Option("--min-cameras", help="smallest synthetic N")] = 2,
    max_cameras: Annotated[int, typer.Option("--max-cameras", help="largest synthetic N")] = 6,
    fov: FovOption = None,
) -> None:
    """Benchmark the stitch methods and their peers side by side; print the table."""
    from chatstitch.stitching.benchmark import BenchConfig, run_benchmark

    config = BenchConfig(
        sets=[s.strip() for s in sets.split(",") if s.strip()],
        methods=[m.strip() for m in methods.split(",") if m.strip()] or None,
        synthetic_per_n=per_n,
        synthetic_cameras=(min_cameras, max_cameras),
        folder_fov_deg=fov,
    )
    table = run_benchmark(config, out, progress=True)
    typer.echo(table)


@app.command()
@user_errors
def mark(
    result: Annotated[Path, typer.Option("--result", help="a folder written by `chatstitch stitch`")],
    partners: Annotated[Path, typer.Option("--partners", help="partners JSON file (see README)")],
    out: Annotated[Path, typer.Option("--out", help="PNG to write with the partners marked and boxed")],
) -> None:
    """Mark and box partner vehicles on a stitched panorama (from their GPS, heading and size)."""
    from chatstitch.rendering.cli import write_image
    from chatstitch.stitching.panorama import Panorama
    from chatstitch.tools.marks import draw_marks, measure_partners
    from chatstitch.tools.partners import load_partners

    panorama = Panorama.load(result)
    ego = panorama.rig.ego if panorama.rig is not None else None
    marks = measure_partners(panorama, load_partners(partners), ego)
    image = draw_marks(panorama.image, marks, wraps=panorama.wraps)
    write_image(out, image)
    for item in marks:
        where = (
            f"at ({item.projection.mark_pixel[0]:.0f}, {item.projection.mark_pixel[1]:.0f}) "
            f"in camera {panorama.names[item.projection.camera]}"
            if item.projection.mark_pixel is not None
            else ("partly in view" if item.projection.visible else "not visible from any camera")
        )
        typer.echo(
            f"partner {item.partner.id}: {item.projection.distance_m:.1f} m, {where}"
            + (" (approximate: the rig has no extrinsics)" if item.projection.approximate else "")
        )
    typer.echo(f"wrote {out}")


@app.command()
@user_errors
def score(result: Annotated[Path, typer.Argument(help="a folder written by `chatstitch stitch`")]) -> None:
    """Re-score a stitch result from its contract files (per-seam overlap PSNR / SSIM)."""
    from chatstitch.stitching.metrics import score_set
    from chatstitch.stitching.panorama import Panorama

    panorama = Panorama.load(result)
    scores = score_set(list(zip(panorama.warped, panorama.warp_masks)), closed=panorama.closed)
    typer.echo(json.dumps(scores.as_dict(), indent=2))


_register_sub_apps()


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()

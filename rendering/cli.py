"""Command functions for ``chatstitch composite``, ``chatstitch video`` and ``chatstitch render``.

Plain functions with typer-annotated arguments, wrapped in :func:`chatstitch.cli_errors.user_errors`
(one-line errors, exit code 2 for input errors); ``chatstitch.cli`` registers them. Partners get
their asset with ``--asset ID=ASSET[:COLOUR]`` (repeat it, e.g. ``--asset 7=suv:red --asset
5=jeep1``); a partner without one gets the asset its category (and colour) selects in the bank,
and one that nothing fits is reported, never silently dropped.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Annotated, Any

import cv2
import numpy as np
import typer

from chatstitch.cli_errors import user_errors
from chatstitch.errors import InputError

AssetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--asset",
        help='per partner: ID=ASSET[:COLOUR], e.g. "7=suv:red" or "5=jeep1" (repeat for each partner)',
    ),
]
OpacityOption = Annotated[
    float, typer.Option("--opacity", min=0.0, max=1.0, help="the car's opacity where it is hidden")
]
OutlineOption = Annotated[bool, typer.Option("--outline/--no-outline", help="outline around the car")]
XrayOption = Annotated[bool, typer.Option("--xray/--no-xray", help="x-ray edges (the car's inner lines)")]
LabelsOption = Annotated[bool, typer.Option("--labels/--no-labels", help="#id, category, distance")]
MarksOption = Annotated[bool, typer.Option("--marks", help="also draw 3D boxes, 2D boxes and centres")]
RendererOption = Annotated[
    str,
    typer.Option(
        "--renderer",
        help="mesh (fast default) or field (the asset's radiance field: `chatstitch assets build-field ID`)",
    ),
]


def parse_asset_specs(specs: list[str] | None, bank: Any) -> dict[str, tuple[str, Any]]:
    """``["7=suv:red", "5=jeep1"]`` -> ``{"7": ("suv", "red"), "5": ("jeep1", None)}`` (checked)."""
    from chatstitch.rendering.mesh_renderer import parse_hex

    out: dict[str, tuple[str, Any]] = {}
    for spec in specs or []:
        text = spec.strip()
        if "=" not in text:
            raise InputError(f"--asset {spec!r}: write ID=ASSET[:COLOUR], e.g. 7=suv:red")
        pid, _, rest = text.partition("=")
        asset_id, _, colour = rest.partition(":")
        pid, asset_id, colour = pid.strip(), asset_id.strip(), colour.strip()
        if not pid or not asset_id:
            raise InputError(f"--asset {spec!r}: both the partner id and the asset id are needed (7=suv:red)")
        if pid in out:
            raise InputError(f"--asset: partner {pid} is given twice")
        entry = bank.get(asset_id)
        value: Any = None
        if colour:
            if not entry.recolourable:
                raise InputError(
                    f"--asset {spec!r}: asset {asset_id!r} cannot be recoloured (its colours come from a "
                    "texture); drop ':{colour}'"
                )
            value = parse_hex(colour) if colour.startswith("#") else colour.lower()
            from chatstitch.asset_bank.manifest import COLOURS

            if isinstance(value, str) and value not in COLOURS:
                raise InputError(f"--asset {spec!r}: unknown colour {colour!r}; known: {', '.join(COLOURS)}")
        out[pid] = (asset_id, value)
    return out


def _select_for(bank: Any, category: str, colour: str | None) -> tuple[str | None, Any, str]:
    """The asset (and colour) the bank selects for a partner's category and colour, with the reason."""
    from chatstitch.asset_bank.selection import select_asset

    description = f"{colour or ''} {category}".strip()
    choice = select_asset(bank, description)
    if choice.asset_id is None:
        return None, None, choice.reason
    applied = choice.rgb if choice.colour is not None and choice.colour_applies else None
    return choice.asset_id, applied, choice.reason


def write_image(path: Path, image: np.ndarray) -> None:
    """Encode first, then write a temporary file and rename it: no half-written image is left."""
    suffix = path.suffix.lower() or ".png"
    if suffix not in (".png", ".jpg", ".jpeg"):
        raise InputError(f"--out {path}: give a .png or .jpg file name")
    ok, data = cv2.imencode(suffix, image)
    if not ok:
        raise InputError(f"--out {path}: could not encode the image as {suffix}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_bytes(data.tobytes())
        os.replace(tmp, path)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        raise InputError(f"--out {path}: could not write it ({error.strerror or error})") from None


@user_errors
def composite_command(
    result: Annotated[Path, typer.Option("--result", help="a folder written by `chatstitch stitch`")],
    partners: Annotated[Path, typer.Option("--partners", help="partners JSON file (see README)")],
    out: Annotated[Path, typer.Option("--out", help="PNG to write with the partners rendered in")],
    asset: AssetOption = None,
    opacity: OpacityOption = 0.65,
    outline: OutlineOption = True,
    xray: XrayOption = True,
    labels: LabelsOption = True,
    marks: MarksOption = False,
    occlusion: Annotated[
        bool,
        typer.Option(
            "--occlusion",
            help="occlusion-aware: visible parts opaque, hidden parts see-through (needs per-camera depth)",
        ),
    ] = False,
    depth: Annotated[
        Path | None,
        typer.Option("--depth", help="folder of per-camera depth .npy (default: depth/ beside the images)"),
    ] = None,
    renderer: RendererOption = "mesh",
) -> None:
    """Render each partner's 3D asset at its true place on the panorama, visible through what hides it."""
    from chatstitch.asset_bank.bank import AssetBank
    from chatstitch.rendering.composite import (
        PartnerAsset,
        SeeThrough,
        composite_scene,
        load_depths,
        panorama_points,
    )
    from chatstitch.rendering.field_renderer import check_renderer
    from chatstitch.stitching.panorama import Panorama
    from chatstitch.tools.partners import load_partners

    renderer = check_renderer(renderer)
    if depth is not None and not occlusion:
        raise InputError("--depth is used with --occlusion only")
    panorama = Panorama.load(result)
    listed = load_partners(partners)
    bank = AssetBank.default()
    specs = parse_asset_specs(asset, bank)
    known = {str(p.id) for p in listed}
    unknown = sorted(set(specs) - known)
    if unknown:
        raise InputError(
            f"--asset: no partner {', '.join(unknown)} in {partners} (ids: {', '.join(sorted(known))})"
        )
    ego = panorama.rig.ego if panorama.rig is not None else None
    items, skipped = [], []
    for partner in listed:
        if str(partner.id) in specs:
            asset_id, colour = specs[str(partner.id)]
        else:
            asset_id, colour, reason = _select_for(bank, partner.category, partner.colour)
            if asset_id is None:
                skipped.append(f"partner {partner.id}: not rendered, no asset fits ({reason}); use --asset")
                continue
            if renderer == "field" and colour is not None:
                skipped.append(f"partner {partner.id}: drawn in {asset_id}'s own colours (the field's)")
                colour = None  # chosen here, not by the user: the field cannot repaint
        items.append(PartnerAsset.from_partner(partner, ego, asset_id, colour))
    occ = panorama_points(panorama, load_depths(panorama, depth)) if occlusion else None
    style = SeeThrough(opacity=opacity, outline=outline, xray_edges=xray)
    scene = composite_scene(
        panorama,
        items,
        bank=bank,
        style=style,
        occlusion=occ,
        marks=marks,
        labels=labels,
        renderer=renderer,
    )
    write_image(out, scene.image)
    for line in skipped:
        typer.echo(line)
    for outcome in scene.partners:
        if outcome.drawn:
            hidden = (
                f", {100 * outcome.hidden_fraction:.0f}% hidden"
                if occlusion and outcome.hidden_fraction is not None
                else ""
            )
            where = f"{outcome.distance_m:.1f} m"
            typer.echo(
                f"partner {outcome.id}: {outcome.asset_id} at {where}, drawn ({outcome.placement}{hidden})"
            )
        else:
            typer.echo(f"partner {outcome.id}: {outcome.asset_id} not drawn: {outcome.reason}")
    timing = f"render {scene.seconds_render * 1000:.0f} ms, composite {scene.seconds_composite * 1000:.0f} ms"
    typer.echo(f"wrote {out} ({timing})")


@user_errors
def video_command(
    sequence: Annotated[
        Path, typer.Option("--sequence", help="sequence folder (with sequence.json), e.g. WORLD/sequence")
    ],
    result: Annotated[
        Path, typer.Option("--result", help="a `chatstitch stitch` folder of one frame of the same rig")
    ],
    out: Annotated[Path, typer.Option("--out", help="MP4 file to write")],
    asset: AssetOption = None,
    partners: Annotated[
        Path | None,
        typer.Option("--partners", help="partners JSON for sizes/categories (default: scene.json)"),
    ] = None,
    fps: Annotated[float | None, typer.Option("--fps", help="frame rate (default: the sequence's)")] = None,
    opacity: OpacityOption = 0.65,
    labels: LabelsOption = True,
    marks: MarksOption = False,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="progress bar")] = True,
    renderer: RendererOption = "mesh",
) -> None:
    """Composite the partners into every frame of a time sequence and write an MP4."""
    from chatstitch.asset_bank.bank import AssetBank
    from chatstitch.rendering.composite import SeeThrough
    from chatstitch.rendering.field_renderer import check_renderer
    from chatstitch.rendering.video import _sizes, load_sequence, write_video

    renderer = check_renderer(renderer)
    bank = AssetBank.default()
    specs = parse_asset_specs(asset, bank)
    seq = load_sequence(sequence)
    if not specs:
        ids = sorted(
            {str(p.id) for frame in seq.file.frames for p in frame.partners}
            | (set(seq.file.tracks) - {"ego"})
        )
        if not ids:
            raise InputError(f"{seq.path}: the sequence has no partners; nothing to render")
        sizes = _sizes(seq, partners)
        for pid in ids:
            category = sizes[pid][3] if pid in sizes else "car"
            asset_id, colour, reason = _select_for(bank, category, None)
            if asset_id is None:
                typer.echo(f"partner {pid}: not rendered, no asset fits {category!r} ({reason}); use --asset")
                continue
            specs[pid] = (asset_id, None if renderer == "field" else colour)
    report = write_video(
        sequence,
        out,
        specs,
        result,
        fps=fps,
        progress=progress,
        partners=partners,
        bank=bank,
        style=SeeThrough(opacity=opacity),
        marks=marks,
        labels=labels,
        renderer=renderer,
    )
    for note in report.notes[:20]:
        typer.echo(f"note: {note}")
    if len(report.notes) > 20:
        typer.echo(f"note: ... and {len(report.notes) - 20} more")
    typer.echo(report.summary())
    typer.echo(f"partners drawn (frames): {json.dumps(report.drawn)}")
    typer.echo(
        f"wrote {out} ({report.frames} frames at {report.fps:g} fps, {report.size[0]}x{report.size[1]})"
    )


def _parse_size(text: str) -> tuple[int, int]:
    value = text.lower().strip()
    try:
        if "x" in value:
            w, h = (int(v) for v in value.split("x", 1))
        else:
            w = h = int(value)
    except ValueError:
        raise InputError(f"--size {text!r}: give WIDTHxHEIGHT (e.g. 256x256) or one number") from None
    return w, h


@user_errors
def render_command(
    asset_id: Annotated[str, typer.Argument(help="asset id (see `chatstitch assets list`)")],
    out: Annotated[Path, typer.Option("--out", help="PNG to write (RGBA, transparent background)")],
    azimuth: Annotated[
        float, typer.Option("--azimuth", help="degrees about the asset's up axis: 0 front, 90 left")
    ] = 30.0,
    elevation: Annotated[float, typer.Option("--elevation", help="degrees above the horizon")] = 15.0,
    distance: Annotated[float, typer.Option("--distance", help="camera distance in metres")] = 9.0,
    size: Annotated[str, typer.Option("--size", help="WIDTHxHEIGHT in pixels")] = "256x256",
    colour: Annotated[
        str | None, typer.Option("--colour", help="paint colour (a name or #rrggbb; recolourable assets)")
    ] = None,
) -> None:
    """Render one asset of the bank from an orbit view (RGBA PNG, anti-aliased)."""
    from chatstitch.asset_bank.bank import AssetBank
    from chatstitch.rendering.mesh_renderer import render_asset
    from chatstitch.tools.view import View

    view = View.parse({"azimuth_deg": azimuth, "elevation_deg": elevation, "distance_m": distance})
    render = render_asset(AssetBank.default(), asset_id, view, _parse_size(size), colour=colour)
    write_image(out, cv2.cvtColor(render.rgba, cv2.COLOR_RGBA2BGRA))
    covered = float((render.rgba[..., 3] > 0).mean())
    typer.echo(
        f"wrote {out} ({render.size[0]}x{render.size[1]}, {100 * covered:.0f}% covered, "
        f"{render.seconds * 1000:.0f} ms)"
    )

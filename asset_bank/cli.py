"""``chatstitch assets ...``: list, show and add 3D assets (a typer sub-app, ``assets_app``).

Every deliberate failure is one line on stderr, ``error: ...``, with exit code 2 for input
errors and 1 for the rest; never a traceback.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from chatstitch.cli_errors import user_errors

assets_app = typer.Typer(
    help="The 3D asset bank: list, show and add vehicle models (GLB/OBJ/PLY).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

BankOption = Annotated[
    Path | None,
    typer.Option(
        "--bank", help="user bank folder (default $CHATSTITCH_ASSETS or ~/.cache/chatstitch/assets)"
    ),
]


def _bank(bank_dir: Path | None):
    from chatstitch.asset_bank.bank import AssetBank

    return AssetBank.default(user_dir=bank_dir)


@assets_app.command("list")
@user_errors
def list_assets(bank: BankOption = None) -> None:
    """One line per asset: id, category, size (length x width x height, m), licence."""
    entries = _bank(bank).entries()
    rows = [("id", "category", "dims (m)", "licence")]
    for e in entries:
        rows.append((e.id, e.category, f"{e.length_m:g} x {e.width_m:g} x {e.height_m:g}", e.licence))
    widths = [max(len(row[i]) for row in rows) for i in range(3)]
    for row in rows:
        typer.echo("  ".join(cell.ljust(w) for cell, w in zip(row[:3], widths)) + "  " + row[3])


@assets_app.command("show")
@user_errors
def show(
    asset_id: Annotated[str, typer.Argument(help="asset id, e.g. suv")], bank: BankOption = None
) -> None:
    """All fields of one asset as JSON (plus its resolved mesh path)."""
    the_bank = _bank(bank)
    entry = the_bank.get(asset_id)
    data = entry.model_dump(mode="json")
    data["mesh_path"] = str(the_bank.mesh_path(asset_id))
    typer.echo(json.dumps(data, indent=2, ensure_ascii=False))


@assets_app.command("add")
@user_errors
def add(
    file: Annotated[Path, typer.Argument(help="a .glb, .obj or .ply mesh file")],
    category: Annotated[
        str, typer.Option("--category", help="sedan, suv, hatchback, van, pickup, truck, bus, ...")
    ],
    name: Annotated[str | None, typer.Option("--name", help="display name (default: the file name)")] = None,
    asset_id: Annotated[
        str | None, typer.Option("--id", help="asset id slug [a-z0-9_] (default: from name)")
    ] = None,
    bank: BankOption = None,
    length: Annotated[float | None, typer.Option("--length", help="real length, metres")] = None,
    width: Annotated[float | None, typer.Option("--width", help="real width, metres")] = None,
    height: Annotated[float | None, typer.Option("--height", help="real height, metres")] = None,
    forward: Annotated[str | None, typer.Option("--forward", help="mesh axis to the front, e.g. +z")] = None,
    up: Annotated[str, typer.Option("--up", help="mesh axis that points up")] = "+y",
    licence: Annotated[str | None, typer.Option("--licence", help="the model's licence")] = None,
    credit: Annotated[str | None, typer.Option("--credit", help="who made it")] = None,
) -> None:
    """Copy a mesh into the user bank and add it to that bank's manifest."""
    the_bank = _bank(bank)
    extra = {}
    if licence is not None:
        extra["licence"] = licence
    if credit is not None:
        extra["credit"] = credit
    entry = the_bank.add(
        file,
        category,
        name,
        asset_id=asset_id,
        bank_dir=bank,
        length_m=length,
        width_m=width,
        height_m=height,
        forward_axis=forward,
        up_axis=up,
        **extra,
    )
    typer.echo(
        f"added {entry.id} ({entry.category}, {entry.length_m:g} x {entry.width_m:g} x {entry.height_m:g} m) "
        f"to {the_bank.root_of(entry.id)}"
    )


@assets_app.command("build-field")
@user_errors
def build_field(
    asset_id: Annotated[str, typer.Argument(help="asset id")],
    bank: BankOption = None,
    steps: Annotated[int, typer.Option("--steps", help="most training steps (it stops at 29 dB)")] = 2000,
    threads: Annotated[int, typer.Option("--threads", help="CPU threads for torch")] = 1,
    out: Annotated[Path | None, typer.Option("--out", help="field file (default: user bank fields/)")] = None,
) -> None:
    """Train an instant-NGP-style radiance field of an asset from mesh renders with known poses."""
    from chatstitch.rendering.radiance_field import build_asset_field

    the_bank = _bank(bank)
    entry = the_bank.get(asset_id)
    field, metrics, seconds = build_asset_field(the_bank, entry.id, steps, threads)
    path = out or the_bank.built_field_path(entry.id)
    path.parent.mkdir(parents=True, exist_ok=True)
    field.save(path)
    report = field.train_report
    typer.echo(
        f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB): {report.steps} steps, {seconds:.0f} s "
        f"({report.cpu_seconds:.0f} s CPU in training); held-out 128x128 PSNR {metrics.psnr_db:.2f} dB "
        f"(flat-colour baseline {metrics.baseline_psnr_db:.2f}), alpha IoU {metrics.alpha_iou:.3f}"
    )

"""The 3D asset bank: a manifest of vehicle models, safe loading, and selection by description.

``AssetBank.load()`` is the bundled bank (``manifest.json`` and ``meshes/`` in this folder: seven
procedural vehicles and two real models, see ``CREDITS.md``); ``AssetBank.default()`` adds the
user bank that ``AssetBank.add`` writes to. ``select_asset(bank, "a red SUV")`` picks an asset
and a colour with a score and a reason; ``validate_asset_id`` checks an id a model proposed.
"""

import importlib

# Loaded on first use: the bank pulls in trimesh, which the command line must not pay for at start.
_HOMES = {
    **dict.fromkeys(("MAX_FACES", "MAX_FILE_MB", "AssetBank", "load_mesh_file", "recolour"), "bank"),
    **dict.fromkeys(("CATEGORIES", "COLOURS", "AssetEntry", "Manifest", "NamedColour"), "manifest"),
    **dict.fromkeys(("Selection", "select_asset", "validate_asset_id"), "selection"),
}


def __getattr__(name: str):
    if name in _HOMES:
        return getattr(importlib.import_module(f"chatstitch.asset_bank.{_HOMES[name]}"), name)
    raise AttributeError(f"module 'chatstitch.asset_bank' has no attribute {name!r}")


__all__ = [
    "CATEGORIES",
    "COLOURS",
    "MAX_FACES",
    "MAX_FILE_MB",
    "AssetBank",
    "AssetEntry",
    "Manifest",
    "NamedColour",
    "Selection",
    "load_mesh_file",
    "recolour",
    "select_asset",
    "validate_asset_id",
]

"""The 3D asset bank: a manifest of vehicle models, safe loading, and selection by description.

``AssetBank.load()`` is the bundled bank (``manifest.json`` and ``meshes/`` in this folder: seven
procedural vehicles and two real models, see ``CREDITS.md``); ``AssetBank.default()`` adds the
user bank that ``AssetBank.add`` writes to. ``select_asset(bank, "a red SUV")`` picks an asset
and a colour with a score and a reason; ``validate_asset_id`` checks an id a model proposed.
"""

from chatstitch.asset_bank.bank import MAX_FACES, MAX_FILE_MB, AssetBank, load_mesh_file, recolour
from chatstitch.asset_bank.manifest import CATEGORIES, COLOURS, AssetEntry, Manifest, NamedColour
from chatstitch.asset_bank.selection import Selection, select_asset, validate_asset_id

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

"""Writing small rig files for tests (a plain module: conftest names clash between test folders)."""

from __future__ import annotations

import json
from pathlib import Path


def write_rig(folder: Path, cameras: list[dict], **extra) -> Path:
    """Write a rig.json (and nothing else) into folder; returns its path."""
    path = folder / "rig.json"
    path.write_text(json.dumps({"name": "test", "cameras": cameras, **extra}))
    return path

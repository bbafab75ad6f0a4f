"""Shared fixtures: small real images from ../shared/data and tiny generated rigs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"{SHARED_DATA} not present")
    return SHARED_DATA


@pytest.fixture(scope="session")
def weir_small(tmp_path_factory, shared_data) -> Path:
    """The weir photos at 480 px wide, as a folder (rig from folder + FOV)."""
    folder = tmp_path_factory.mktemp("weir_small")
    for path in sorted((shared_data / "real_sets" / "weir").glob("*.jpg")):
        image = cv2.imread(str(path))
        scale = 480 / image.shape[1]
        cv2.imwrite(str(folder / (path.stem + ".png")), cv2.resize(image, None, fx=scale, fy=scale))
    return folder


@pytest.fixture
def tiny_images(tmp_path) -> Path:
    """Two 64x48 noise PNGs in tmp_path: a.png, b.png."""
    rng = np.random.default_rng(0)
    for name in ("a", "b"):
        cv2.imwrite(str(tmp_path / f"{name}.png"), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    return tmp_path

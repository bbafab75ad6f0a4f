"""Fixtures for the graph tests: one artifact store per test session, so the sample is stitched once."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

for variable in ("LANGSMITH_TRACING", "LANGCHAIN_TRACING_V2", "LANGCHAIN_TRACING"):
    os.environ.pop(variable, None)


@pytest.fixture(scope="session")
def artifact_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("chatstitch-artifacts")


@pytest.fixture(scope="session")
def stitched_store(artifact_dir):
    """The store with the sample street stitched in it (the auto method, SV-UDIS), and the panorama key."""
    from chatstitch.graph.context import Context
    from chatstitch.graph.store import ArtifactStore
    from chatstitch.stitching import load_images, load_rig, stitch
    from chatstitch.stitching.stitcher import DEFAULT_METHOD
    from chatstitch.tools.agent_stitching import panorama_key

    entry = Context().files.get("street", "rig")
    rig = load_rig(entry.path)
    key = panorama_key(rig, DEFAULT_METHOD)
    store = ArtifactStore(artifact_dir)
    if not store.has_panorama(key):
        images, _ = load_images(rig)
        store.save_panorama(key, stitch(rig, images, DEFAULT_METHOD))
    return store, key

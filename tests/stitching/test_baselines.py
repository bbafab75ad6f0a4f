"""The baselines' shared pieces: a camera's features are detected once for every pair it is in."""

from __future__ import annotations

import numpy as np

from chatstitch.stitching import baselines, features, load_images, load_rig


def test_a_chain_detects_each_camera_once_and_matches_as_before(monkeypatch, tmp_path):
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    generate(SynthConfig(n_cameras=3, fov_deg=68, overlap=0.4, width=480, height=270, seed=7), tmp_path)
    rig = load_rig(tmp_path / "rig.json")
    images, _ = load_images(rig)
    cylinders = baselines.cylinder_images(rig, images)
    # each pair matched from scratch, as the chain did before the cache
    expected = [
        features.match_homography(cylinders[t][0], cylinders[r][0], cylinders[t][1], cylinders[r][1])[0]
        for t, r in ((0, 1), (2, 1))
    ]
    calls = []
    detect = features.detect
    monkeypatch.setattr(baselines, "detect", lambda *args: calls.append(1) or detect(*args))
    got = [baselines.feature_pair(cylinders, rig.ordered, t, r)[0] for t, r in ((0, 1), (2, 1))]
    assert len(calls) == 3  # camera 1 is in both pairs
    for a, b in zip(got, expected):
        assert np.array_equal(a, b)

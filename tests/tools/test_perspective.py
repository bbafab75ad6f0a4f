"""project_box against rendered silhouettes: the 2D box covers the car, hidden corners are the far ones."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from chatstitch.errors import InputError
from chatstitch.stitching import load_images, load_rig, stitch
from chatstitch.tools.perspective import EDGE_SAMPLES, PartnerBox, project_box

CAR_CODE = 100


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    from chatstitch.rendering.synthetic_world import SynthConfig, generate

    out = tmp_path_factory.mktemp("persp") / "ring"
    result = generate(SynthConfig(n_cameras=6, fov_deg=75, closed=True, width=480, height=270, seed=11), out)
    rig = load_rig(result.rig)
    images, _ = load_images(rig)
    panorama = stitch(rig, images, "calibrated")
    names = [f"{i:02d}_{c.name}" for i, c in enumerate(rig.ordered)]
    seg = [cv2.imread(str(out / "seg" / f"{n}.png"), cv2.IMREAD_UNCHANGED) for n in names]
    seg_pano = panorama.compose_labels(seg)
    return panorama, json.loads(result.scene.read_text()), seg_pano


def car_box(car: dict) -> PartnerBox:
    return PartnerBox(
        center=tuple(car["centre_ego"]),
        length_m=car["length"],
        width_m=car["width"],
        height_m=car["height"],
        yaw_deg=car["yaw_deg"],
    )


def silhouette_coverage(projection, silhouette: np.ndarray, width: int) -> float:
    x0, y0, x1, y1 = projection.bbox
    ys, xs = np.nonzero(silhouette)
    xs = xs.astype(float)
    if projection.wraps:  # unwrap the silhouette next to the box, like the box itself
        xs = xs + width * np.round(((x0 + x1) / 2 - xs) / width)
    inside = (xs >= x0 - 1) & (xs <= x1 + 1) & (ys >= y0 - 1) & (ys <= y1 + 1)
    return float(inside.mean())


def test_boxes_cover_the_rendered_cars(scene):
    panorama, truth, seg_pano = scene
    covered = []
    for car in truth["cars"]:
        silhouette = seg_pano == CAR_CODE + car["id"]
        if silhouette.sum() < 150 or car["hidden_behind_building"]:
            continue
        projection = project_box(panorama, car_box(car))
        assert projection.visible and projection.bbox is not None
        covered.append(silhouette_coverage(projection, silhouette, panorama.size[1]))
    assert len(covered) >= 3
    assert min(covered) >= 0.8, covered


def test_hidden_corners_are_on_the_far_side(scene):
    panorama, _, _ = scene
    box = PartnerBox(center=(15.0, 2.0, 0.8), length_m=4.5, width_m=1.8, height_m=1.5, yaw_deg=150.0)
    projection = project_box(panorama, box)
    assert projection.visible and projection.camera >= 0
    viewer = panorama.rig.ordered[projection.camera].extrinsics[:3, 3]
    distances = np.linalg.norm(box.corners() - viewer, axis=1)
    # From outside a box the farthest corner is always behind the box's own faces, the nearest never;
    # one, two or three faces are seen, which leaves 1, 2 or 4 corners hidden.
    assert projection.corner_hidden[int(np.argmax(distances))]
    assert not projection.corner_hidden[int(np.argmin(distances))]
    assert sum(projection.corner_hidden) in (1, 2, 4)
    assert not any(projection.corner_outside)
    assert len(projection.edges) == 12 and all(len(e) == EDGE_SAMPLES for e in projection.edges)
    focal = panorama.rig.ordered[0].intrinsics[0, 0]
    assert projection.pixels_per_metre == pytest.approx(
        focal / np.linalg.norm((box.center - viewer)[:2]), rel=0.05
    )
    assert projection.distance_m == pytest.approx(float(np.linalg.norm(box.center - viewer)))


def test_box_across_the_wrap_comes_out_whole(scene):
    panorama, _, _ = scene
    width = panorama.size[1]
    box = PartnerBox(center=(-12.0, 0.0, 0.8), length_m=4.5, width_m=1.8, height_m=1.5, yaw_deg=90.0)
    projection = project_box(panorama, box)
    x0, _, x1, _ = projection.bbox
    assert projection.wraps and projection.visible
    assert 0 < x1 - x0 < width / 4  # one compact box, not one spanning the whole panorama
    assert x0 < 0 < x1 or x0 < width < x1  # it straddles the seam


def test_bad_box_is_refused(scene):
    panorama, _, _ = scene
    with pytest.raises(InputError, match="length_m"):
        project_box(panorama, {"center": (10, 0, 1), "length_m": -1, "width_m": 2, "height_m": 1.5})


def test_mark_is_the_centre_unless_parallax_hides_it(scene):
    panorama, truth, _ = scene
    for car in truth["cars"]:
        projection = project_box(panorama, car_box(car))
        if projection.center_pixel is None:
            assert projection.mark_pixel is None and projection.mark_shift_px is None
            continue
        shift = np.hypot(*np.subtract(projection.mark_pixel, projection.center_pixel))
        # Unwrapped next to the centre like the rest of the box, so the shift is a short distance.
        assert np.isclose(shift, projection.mark_shift_px, atol=1e-6)

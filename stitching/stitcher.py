"""``stitch(rig, images, method)``: the recipe every method shares.

warps (method) -> canvas -> per-camera maps [-> adapted maps] -> warped images -> exposure gains
-> seams (composition masks) -> blend (one atlas remap plus the seam bands) -> scores
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from chatstitch.errors import InputError, StitchingError
from chatstitch.stitching import baselines
from chatstitch.stitching.canvas import build_maps, fit_canvas
from chatstitch.stitching.composition import blend_weights, exposure_gains, owner_masks
from chatstitch.stitching.mesh_adapt import AdaptConfig, Maps, adapt_maps
from chatstitch.stitching.metrics import SetScore, adjacent_pairs, mean_or_none, score_set, seam_artefact
from chatstitch.stitching.panorama import Panorama, remap
from chatstitch.stitching.restitch import Restitcher
from chatstitch.stitching.rig import Rig
from chatstitch.stitching.seams import DEFAULT_SEAM_FINDER, SeamFinder, find_owner

DEFAULT_METHOD = "svudis"
DEFAULT_ADAPTATION = AdaptConfig()
MethodFn = Callable[[Rig, list[np.ndarray]], baselines.WarpSet]
InitialMotion = Literal["auto", "network", "calibration", "features", "best"]
# "best" keeps the features' start over the calibration's only at no less than this share of the
# calibration's overlap: a start must not win by shrinking its seams.
BEST_START_MIN_OVERLAP = 0.9


@dataclass(frozen=True)
class Method:
    """A method: its initial warps, optionally the adaptation of the sampled maps, and its seams."""

    warps: MethodFn
    adapt: AdaptConfig | None = None
    seams: SeamFinder = DEFAULT_SEAM_FINDER


def _initial_motion(rig: Rig, images: list[np.ndarray]) -> baselines.WarpSet:
    """Calibration when the rig has it, features + RANSAC otherwise."""
    return baselines.calibrated(rig, images) if rig.has_extrinsics else baselines.homography(rig, images)


def svudis_initial(initial: InitialMotion = "auto", cylindrical: bool = True) -> MethodFn:
    """SV-UDIS's initial motion; ``auto``: the calibration when the rig has cam2ego, else per pair
    the better of the network's and the features' motion (``svudis.estimate``); ``best``: as
    ``auto``, but an open calibrated chain also tries features + RANSAC (see ``better_start``)."""

    def warps(rig: Rig, images: list[np.ndarray]) -> baselines.WarpSet:
        if initial == "best" and rig.has_extrinsics and cylindrical:
            return better_start(rig, images)
        if initial == "calibration" or (initial == "auto" and rig.has_extrinsics and cylindrical):
            return baselines.calibrated(rig, images)
        if initial == "features":
            return baselines.homography(rig, images)
        # Imported here: the network's modules take 0.17 s to import, which a calibrated rig never needs.
        from chatstitch.stitching.svudis.estimate import network_warps

        return network_warps(rig, images, cylindrical=cylindrical, with_features=initial in ("auto", "best"))

    return warps


def better_start(rig: Rig, images: list[np.ndarray]) -> baselines.WarpSet:
    """The calibration's start, or the features' homography chain where its seams agree better
    before any adaptation (mean seam PSNR of the warped images, at no less than
    ``BEST_START_MIN_OVERLAP`` of the calibration's overlap).

    Calibration ignores the cameras' offsets (parallax); a chain fitted to the images' own
    features can hold the scene's dominant depth better. A closed ring keeps the calibration: an
    open chain cannot wrap around. Costs the features, and a warp and a score of both starts.
    """
    calibrated = baselines.calibrated(rig, images)
    if rig.closed:
        reason = "start: calibration (a closed ring: an open chain of homographies cannot wrap around)"
        return replace(calibrated, notes=(*calibrated.notes, reason))
    cal = _initial_score(calibrated, images)
    try:
        features = baselines.homography(rig, images)
        feat = _initial_score(features, images)
    except StitchingError as error:
        return replace(
            calibrated, notes=(*calibrated.notes, f"start: calibration (features failed: {error})")
        )
    described = (
        f"seam PSNR before adaptation: calibration {_db(cal.psnr)}, features {_db(feat.psnr)}; "
        f"overlap {cal.overlap_frac or 0:.3f} / {feat.overlap_frac or 0:.3f}"
    )
    better = (
        feat.psnr is not None
        and (cal.psnr is None or feat.psnr > cal.psnr)
        and (feat.overlap_frac or 0.0) >= BEST_START_MIN_OVERLAP * (cal.overlap_frac or 0.0)
    )
    chosen, name = (features, "features") if better else (calibrated, "calibration")
    return replace(chosen, notes=(*chosen.notes, f"start: {name} ({described})"))


def _db(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f} dB"


def _sampled_maps(warp_set: baselines.WarpSet, sizes: list[tuple[int, int]]) -> Maps:
    return build_maps(fit_canvas(warp_set.warps, sizes, warp_set.period), warp_set.warps, sizes)


def _warp_images(images: list[np.ndarray], maps: Maps) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The warped images and their valid masks."""
    warped = [remap(image, mx, my) for image, (mx, my) in zip(images, maps)]
    return warped, [np.isfinite(mx) for mx, _ in maps]


def _initial_score(warp_set: baselines.WarpSet, images: list[np.ndarray]) -> SetScore:
    warped, masks = _warp_images(images, _sampled_maps(warp_set, [im.shape[:2] for im in images]))
    return score_set(list(zip(warped, masks)), closed=False)  # better_start scores open chains only


METHODS: dict[str, Method] = {
    **{name: Method(fn) for name, fn in baselines.METHODS.items()},
    "mesh": Method(_initial_motion, adapt=DEFAULT_ADAPTATION),
    "svudis": Method(svudis_initial(), adapt=DEFAULT_ADAPTATION),  # the default
}
# The paper's ablations (the benchmark's --methods may name them): where the initial motion comes
# from, cylindrical projection, test-time adaptation and its number of steps, each loss term.
_SVUDIS = svudis_initial()
ADAPTATION_STEPS = (10, 25, 50, 150)  # and 0: svudis-no-adaptation; the default is 100
ABLATIONS: dict[str, Method] = {
    "svudis-network": Method(svudis_initial("network"), adapt=DEFAULT_ADAPTATION),
    "svudis-network-no-adaptation": Method(svudis_initial("network")),
    "svudis-features": Method(svudis_initial("features"), adapt=DEFAULT_ADAPTATION),
    "svudis-best-start": Method(svudis_initial("best"), adapt=DEFAULT_ADAPTATION),
    "svudis-no-cylinder": Method(svudis_initial("network", cylindrical=False), adapt=DEFAULT_ADAPTATION),
    "svudis-no-adaptation": Method(_SVUDIS),
    **{
        f"svudis-no-{term}": Method(_SVUDIS, adapt=replace(DEFAULT_ADAPTATION, **{field: 0.0}))
        for term, field in (
            ("shape", "shape"),
            ("size", "size"),
            ("fold", "fold"),
            ("rectangular", "gamma"),
            ("overlap-keeping", "keep_overlap"),
        )
    },
    "svudis-no-exposure-matching": Method(_SVUDIS, adapt=replace(DEFAULT_ADAPTATION, match_exposure=False)),
    "svudis-grid-12": Method(_SVUDIS, adapt=replace(DEFAULT_ADAPTATION, grid=12)),
    "svudis-dp-seams": Method(_SVUDIS, adapt=DEFAULT_ADAPTATION, seams="dp"),
    "svudis-network-seams": Method(_SVUDIS, adapt=DEFAULT_ADAPTATION, seams="network"),
    **{
        f"svudis-steps-{n}": Method(_SVUDIS, adapt=replace(DEFAULT_ADAPTATION, steps=n))
        for n in ADAPTATION_STEPS
    },
}


def available_methods(with_ablations: bool = False) -> dict[str, Method]:
    return {**METHODS, **(ABLATIONS if with_ablations else {})}


STAGES = ("estimate", "maps", "adapt", "warp", "seams", "compose", "score")


def stitch(
    rig: Rig,
    images: list[np.ndarray],
    method: str = DEFAULT_METHOD,
    on_stage: Callable[[str], None] | None = None,
    adapt_config: AdaptConfig | None = None,
) -> Panorama:
    """Stitch the rig's images (left to right, (h, w, 3) uint8 BGR) into a Panorama.

    ``on_stage`` is called with each finished stage's name (one of ``STAGES``), for progress bars;
    ``adapt_config`` overrides an adapting method's own settings.
    """
    methods = available_methods(with_ablations=True)
    if method not in methods:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(methods)}")
    if len(images) != len(rig.cameras):
        raise InputError(f"rig {rig.name} has {len(rig.cameras)} cameras but {len(images)} images were given")
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[stage] = round(now - clock, 4)
        clock = now
        if on_stage is not None:
            on_stage(stage)

    sizes = [im.shape[:2] for im in images]
    chosen = methods[method]
    warp_set = chosen.warps(rig, images)
    wraps = warp_set.period is not None
    lap("estimate")
    maps = _sampled_maps(warp_set, sizes)
    lap("maps")
    adapt_report = None
    if chosen.adapt is not None:
        maps, adapt_report = adapt_maps(
            maps,
            images,
            closed=rig.closed,
            wraps=wraps,
            config=adapt_config or chosen.adapt,
        )
    lap("adapt")
    warped, warp_masks = _warp_images(images, maps)
    lap("warp")
    pairs = adjacent_pairs(len(images), rig.closed)
    gains = exposure_gains(warped, warp_masks, pairs)
    owner = find_owner(warped, warp_masks, gains, pairs, wraps=wraps, finder=chosen.seams)
    masks = owner_masks(owner, len(images))
    lap("seams")
    weights = blend_weights(masks, warp_masks)
    restitcher = Restitcher.build(maps, weights, sizes)
    image = restitcher(images, gains)
    lap("compose")
    scores = score_set(list(zip(warped, warp_masks)), closed=rig.closed)
    artefacts = [
        seam_artefact(image, (warped[i], warped[j]), (warp_masks[i], warp_masks[j]), gains[[i, j]])
        for i, j in pairs
    ]
    lap("score")
    timings["total"] = round(sum(timings.values()), 4)
    report = {
        "rig": rig.name,
        "timings_s": timings,
        "notes": list(warp_set.notes),
        "exposure_gains": np.round(gains, 4).tolist(),
        "seam_finder": chosen.seams,
        **scores.as_dict(),
        "mean_seam_artefact": mean_or_none(artefacts),
        "seam_artefacts": artefacts,
    }
    if adapt_report is not None:
        report["adaptation"] = adapt_report.as_dict()
    return Panorama(
        image=image,
        maps=maps,
        masks=masks,
        names=[c.name for c in rig.ordered],
        source_sizes=sizes,
        method=method,
        closed=rig.closed,
        wraps=wraps,
        warped=warped,
        report=report,
        rig=rig,
        gains=gains,
        _weights=weights,
        _restitcher=restitcher,
    )

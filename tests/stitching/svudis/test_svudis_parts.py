"""Backbone, correlation, warping and losses of SV-UDIS, each against a known answer."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from chatstitch.errors import InputError
from chatstitch.stitching.mesh_losses import regular_mesh
from chatstitch.stitching.svudis.backbone import make_backbone
from chatstitch.stitching.svudis.correlation import contextual_correlation, local_correlation
from chatstitch.stitching.svudis.losses import masked_l1, warp_loss
from chatstitch.stitching.svudis.network import Motion
from chatstitch.stitching.svudis.warping import warp_target, warped_mesh


def test_mobilenet_loads_imagenet_weights_and_gives_eighth_and_sixteenth_features():
    trunk = make_backbone("mobilenet_v2").eval()
    assert float(trunk.features[0][1].running_var.mean()) != 1.0  # not BatchNorm's fresh default
    eighth, sixteenth = trunk(torch.zeros(1, 3, 96, 160))
    assert eighth.shape == (1, 32, 12, 20) and sixteenth.shape == (1, 96, 6, 10)


def test_resnet50_shapes_and_unknown_backbones_or_bad_weights_are_refused(tmp_path):
    eighth, sixteenth = make_backbone("resnet50", pretrained=False)(torch.zeros(1, 3, 64, 64))
    assert eighth.shape == (1, 512, 8, 8) and sixteenth.shape == (1, 1024, 4, 4)
    with pytest.raises(InputError, match="unknown backbone"):
        make_backbone("vgg")
    with pytest.raises(InputError, match="--weights"):
        make_backbone("resnet50")
    foreign = tmp_path / "other.pth"
    torch.save({"conv.weight": torch.zeros(1)}, foreign)
    with pytest.raises(InputError, match="does not fit backbone"):
        make_backbone("mobilenet_v2", weights=foreign)
    broken = tmp_path / "broken.pth"
    broken.write_bytes(b"not a torch file")
    with pytest.raises(InputError, match="cannot read backbone weights"):
        make_backbone("mobilenet_v2", weights=broken)


def test_correlation_finds_a_shift_and_is_confident_only_where_a_match_exists():
    torch.manual_seed(0)
    reference = torch.randn(1, 16, 6, 12)
    target = torch.roll(reference, shifts=-3, dims=-1)  # target cell x shows reference cell x + 3
    valid = torch.ones(1, 1, 6, 12)
    result = contextual_correlation(target, reference, valid, valid, temperature=50.0)
    flow = result.flow[0, 0]
    assert torch.allclose(flow[:, :9], torch.full((6, 9), 3.0), atol=0.05)
    mutual = result.mutual.view(6, 12)
    assert bool(mutual[:, :9].all())
    confidence = result.confidence.view(6, 12)
    assert float(confidence[:, :9].min()) > 0.9


@pytest.mark.parametrize("radius", [0.5, 1.0, 3.0, 3.5])
def test_local_correlation_gives_the_dense_layer_within_its_radius(radius):
    """Values and gradients as the dense (P x Q) layer with the same radius, masks included."""
    torch.manual_seed(1)
    target = torch.randn(2, 8, 9, 14, requires_grad=True)
    reference = torch.randn(2, 8, 9, 14)
    target_valid = (torch.rand(2, 1, 9, 14) > 0.2).float()
    reference_valid = (torch.rand(2, 1, 9, 14) > 0.2).float()
    dense = contextual_correlation(target, reference, reference_valid, target_valid, 20.0, radius)
    local = local_correlation(target, reference, reference_valid, target_valid, 20.0, radius)
    assert torch.allclose(local.flow, dense.flow, atol=1e-4)
    assert torch.allclose(local.confidence, dense.confidence, atol=1e-5)
    assert torch.equal(local.mutual, dense.mutual) and bool(dense.mutual.any())
    assert torch.allclose(local.margin, dense.margin, atol=1e-5)
    reachable = dense.confidence.flatten(1) > 0  # elsewhere the best match means nothing in either
    assert torch.equal(local.matched[reachable], dense.matched[reachable])
    assert torch.allclose(local.similarity[reachable], dense.similarity[reachable], atol=1e-6)
    (dense_grad,) = torch.autograd.grad(dense.flow.sum() + dense.confidence.sum(), target)
    (local_grad,) = torch.autograd.grad(local.flow.sum() + local.confidence.sum(), target)
    assert torch.allclose(local_grad, dense_grad, atol=1e-4)


def test_warp_identity_and_integer_shift():
    image = torch.rand(1, 3, 20, 30)
    valid = torch.ones(1, 1, 20, 30)
    same, same_valid = warp_target(image, valid, torch.eye(3)[None], None, (20, 30))
    assert torch.allclose(same, image, atol=1e-5) and bool((same_valid > 0.999).all())
    shift = torch.tensor([[[1.0, 0, 5], [0, 1, 0], [0, 0, 1]]])  # target x -> reference x + 5
    moved, moved_valid = warp_target(image, valid, shift, torch.zeros(1, 3, 3, 2), (20, 30))
    assert torch.allclose(moved[..., 5:], image[..., :25], atol=1e-5)
    assert float(moved_valid[..., :4].max()) < 0.5


def test_losses_prefer_the_true_motion_and_ignore_overlap_size():
    torch.manual_seed(1)
    scene = torch.rand(1, 3, 32, 80)
    reference, target = scene[..., :48], scene[..., 24:72]  # target x -> reference x + 24
    valid = torch.ones(1, 1, 32, 48)
    residual = torch.zeros(1, 5, 5, 2)
    truth = torch.tensor([[[1.0, 0, 24], [0, 1, 0], [0, 0, 1]]])
    wrong = torch.tensor([[[1.0, 0, 20], [0, 1, 2], [0, 0, 1]]])
    good, parts = warp_loss(reference, target, valid, valid, Motion(truth, residual, None, None))
    bad, _ = warp_loss(reference, target, valid, valid, Motion(wrong, residual, None, None))
    assert parts["align_h"] < 1e-4 and float(good) < float(bad)
    # A shift keeps the regular mesh's shape and size: the rectangular terms are zero.
    assert parts["rectangular"] == pytest.approx(0.0, abs=1e-5)
    mesh = warped_mesh(truth, residual, 32, 48)
    assert torch.allclose(mesh, regular_mesh(4, 4, 47, 31) + torch.tensor([24.0, 0.0]))
    half = torch.ones(1, 1, 32, 48)
    half[..., 24:] = 0
    difference = torch.full((1, 3, 32, 48), 0.5)
    assert float(masked_l1(difference, torch.zeros_like(difference), half)) == pytest.approx(0.5)
    assert np.isfinite(float(masked_l1(difference, difference, torch.zeros_like(half))))

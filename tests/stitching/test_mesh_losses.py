"""The rectangular constraints and smoothness of a control-point mesh."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from chatstitch.stitching.mesh_losses import (
    _rectangular_terms,
    _smoothness_terms,
    fold_loss,
    rectangular_loss,
    regular_mesh,
    shape_loss,
    size_loss,
    smoothness_loss,
)


def test_a_regular_grid_costs_nothing():
    mesh = regular_mesh(4, 6, width=60.0, height=40.0)
    assert mesh.shape == (1, 5, 7, 2)
    assert shape_loss(mesh, 60.0, 40.0) == 0
    assert size_loss(mesh, 60.0, 40.0).abs() < 1e-6
    assert fold_loss(mesh) == 0
    assert smoothness_loss(mesh - regular_mesh(4, 6, 60.0, 40.0)) == 0


def test_each_constraint_sees_its_own_defect():
    base = regular_mesh(4, 4, width=40.0, height=40.0)
    sheared = base.clone()
    sheared[..., 1] += base[..., 0] * 0.2  # horizontal edges tilt: a shape defect, sizes unchanged
    assert shape_loss(sheared, 40.0, 40.0) > 0.1
    assert size_loss(sheared, 40.0, 40.0) < 1e-6
    stretched = base.clone()
    stretched[..., 0] *= 1.5  # cells 50% wider: a size defect only
    assert size_loss(stretched, 40.0, 40.0) > 0.2 and shape_loss(stretched, 40.0, 40.0) == 0
    folded = base.clone()
    folded[:, :, 2, 0] = folded[:, :, 0, 0] - 1  # a column of points jumps left past its neighbour
    assert fold_loss(folded) > 0 and fold_loss(stretched) == 0


def test_smoothness_ignores_translation_but_not_bending():
    shift = torch.full((1, 5, 5, 2), 3.0)
    assert smoothness_loss(shift) == 0
    bump = torch.zeros(1, 5, 5, 2)
    bump[:, 2, 2] = 4.0
    assert smoothness_loss(bump) > 1.0


def test_rectangular_loss_weighs_each_constraint():
    mesh = regular_mesh(4, 5, 60.0, 40.0)
    bent = mesh.clone()
    bent[0, 2, 3] += torch.tensor([-20.0, 7.0])  # shears, stretches and folds edges around it
    parts = shape_loss(bent, 60.0, 40.0), size_loss(bent, 60.0, 40.0), fold_loss(bent)
    assert all(part > 0 for part in parts)
    assert torch.isclose(
        rectangular_loss(bent, 60.0, 40.0, 2.0, 3.0, 5.0), 2 * parts[0] + 3 * parts[1] + 5 * parts[2]
    )
    assert rectangular_loss(mesh, 60.0, 40.0) < 1e-6


def _random_mesh(batch: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    generator = torch.Generator().manual_seed(batch)
    mesh = regular_mesh(4, 5, 60.0, 40.0, batch).to(dtype)
    return mesh + 6 * torch.randn(mesh.shape, generator=generator, dtype=dtype)  # some edges fold


def test_closed_form_gradients_match_finite_differences():
    mesh = _random_mesh(2, torch.float64).requires_grad_()
    assert torch.autograd.gradcheck(lambda m: rectangular_loss(m, 60.0, 40.0, 1.0, 2.0, 3.0), (mesh,))
    assert torch.autograd.gradcheck(smoothness_loss, (mesh,))


def test_torch_formulas_used_on_cuda_agree_with_numpy_ones():
    mesh = _random_mesh(3)
    for terms in (
        lambda xp, m: _rectangular_terms(xp, m, 60.0, 40.0, (1.0, 2.0, 3.0)),
        lambda xp, m: _smoothness_terms(xp, m),
    ):
        value_np, grad_np = terms(np, mesh.numpy())
        value_torch, grad_torch = terms(torch, mesh)
        assert isinstance(grad_torch, torch.Tensor)
        assert torch.isclose(value_torch, torch.tensor(float(value_np)), rtol=1e-6)
        assert torch.allclose(grad_torch, torch.from_numpy(grad_np), rtol=1e-6, atol=1e-9)


def test_a_batch_scores_the_mean_of_its_meshes():
    batch = _random_mesh(2)
    for loss in (lambda m: rectangular_loss(m, 60.0, 40.0, 1.0, 2.0, 3.0), smoothness_loss):
        assert torch.isclose(loss(batch), (loss(batch[:1]) + loss(batch[1:])) / 2, rtol=1e-5)


def _autograd_reference(mesh: torch.Tensor, width: float, height: float, weights: tuple) -> torch.Tensor:
    """The paper's terms written directly in torch ops, differentiated by autograd (the oracle)."""
    horizontal, vertical = mesh[:, :, 1:] - mesh[:, :, :-1], mesh[:, 1:] - mesh[:, :-1]
    rows, cols = mesh.shape[1] - 1, mesh.shape[2] - 1
    shape = (horizontal[..., 1].abs() * cols / height).mean() + (vertical[..., 0].abs() * rows / width).mean()
    size = (horizontal[..., 0].abs() * cols / width - 1).abs().mean() + (
        vertical[..., 1].abs() * rows / height - 1
    ).abs().mean()
    fold = torch.relu(-horizontal[..., 0]).mean() + torch.relu(-vertical[..., 1]).mean()
    return weights[0] * shape + weights[1] * size + weights[2] * fold


def _bending_reference(displacement: torch.Tensor) -> torch.Tensor:
    along_cols = displacement[:, :, 2:] - 2 * displacement[:, :, 1:-1] + displacement[:, :, :-2]
    along_rows = displacement[:, 2:] - 2 * displacement[:, 1:-1] + displacement[:, :-2]
    return along_cols.pow(2).mean() + along_rows.pow(2).mean()


def _value_and_grad(loss, tensor: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    tensor = tensor.detach().requires_grad_()
    value = loss(tensor)
    (grad,) = torch.autograd.grad(value, tensor)
    return value.detach(), grad


def test_closed_form_agrees_with_autograd_of_the_plain_formulas():
    one_cell = regular_mesh(4, 5, 60.0, 40.0)  # every edge one cell (exact here): l_size's kink
    folded = one_cell.clone()
    folded[0, 2, 3] += torch.tensor([-20.0, 7.0])
    grid = torch.randn(1, 2, 5, 6, generator=torch.Generator().manual_seed(3))
    cases = [one_cell, folded, _random_mesh(2), _random_mesh(3, torch.float64)]
    cases.append(one_cell - grid.permute(0, 2, 3, 1))  # non-contiguous, as the adaptation passes it
    for weights in ((1.0, 1.0, 10.0), (0.0, 1.0, 0.0), (2.0, 0.0, 3.0)):
        for mesh in cases:
            value, grad = _value_and_grad(lambda m, w=weights: rectangular_loss(m, 60.0, 40.0, *w), mesh)
            want_value, want_grad = _value_and_grad(
                lambda m, w=weights: _autograd_reference(m, 60.0, 40.0, w), mesh
            )
            assert grad.dtype == mesh.dtype and grad.shape == mesh.shape
            assert torch.isclose(value, want_value, rtol=1e-5, atol=1e-7)
            assert torch.allclose(grad, want_grad, rtol=1e-5, atol=1e-7)
    for displacement in [*cases, grid.permute(0, 2, 3, 1)]:
        value, grad = _value_and_grad(smoothness_loss, displacement)
        want_value, want_grad = _value_and_grad(_bending_reference, displacement)
        assert torch.isclose(value, want_value, rtol=1e-5) and torch.allclose(
            grad, want_grad, rtol=1e-5, atol=1e-7
        )


def test_a_second_derivative_is_refused_not_silently_wrong():
    mesh = _random_mesh(1).requires_grad_()
    (grad,) = torch.autograd.grad(smoothness_loss(mesh), mesh, create_graph=True)
    with pytest.raises(RuntimeError):
        grad.sum().backward()


def test_a_half_precision_mesh_takes_the_torch_formulas():
    for dtype in (torch.bfloat16, torch.float16):
        mesh = _random_mesh(2).to(dtype)
        value, grad = _value_and_grad(lambda m: rectangular_loss(m, 60.0, 40.0), mesh)
        want, want_grad = _value_and_grad(lambda m: rectangular_loss(m, 60.0, 40.0), mesh.float())
        assert grad.dtype == dtype and torch.isclose(value.float(), want, rtol=0.02)
        # rounded halfway, a few edges land on the other side of a kink: compare the whole gradient
        assert (grad.float() - want_grad).norm() < 0.05 * want_grad.norm()


@pytest.mark.parametrize(("rows", "cols"), [(1, 1), (1, 4), (4, 1)])
def test_a_grid_one_cell_long_has_no_bending_along_that_axis(rows, cols):
    """Second differences need three control points: a one-cell axis adds nothing (it divided by
    zero before), the other axis still counts."""
    mesh = regular_mesh(rows, cols, 40.0, 40.0)
    bent = mesh.clone()
    bent[:, rows // 2, cols // 2] += 1.0
    bent.requires_grad_()
    value = smoothness_loss(bent)
    value.backward()
    assert torch.isfinite(bent.grad).all()
    assert (float(value) == 0) == (rows == 1 and cols == 1)

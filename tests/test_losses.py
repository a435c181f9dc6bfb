"""PoseNet and learned losses against hand computation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from vs_lightning.errors import VSLightningError
from vs_lightning.models.losses import LearnedPoseLoss, PoseNetLoss


pytestmark = pytest.mark.usefixtures("one_torch_thread")

PRED = torch.tensor([[0.10, -0.02, 0.30, 0.90, 0.10, -0.20, 0.05],
                     [0.00, 0.05, -0.10, -0.70, 0.00, 0.10, 0.60]])
TARGET = torch.tensor([[0.12, 0.00, 0.25, 2.00, 0.00, 0.00, 0.00],   # non-unit q: normalised
                       [0.01, 0.05, -0.12, 0.80, 0.00, 0.00, -0.60]])


def _hand(pred, target, unit, norm, beta):
    p, t = pred.double().numpy(), target.double().numpy()
    s = 1000.0 if unit == "mm" else 1.0
    total_t, total_q = [], []
    for a, b in zip(p, t):
        dt = (a[:3] - b[:3]) * s
        q = b[3:] / np.linalg.norm(b[3:])
        dq = min(np.linalg.norm(a[3:] - q), np.linalg.norm(a[3:] + q))
        if norm == "squared":
            total_t.append(0.5 * dt @ dt)
            total_q.append(0.5 * dq**2)
        else:
            total_t.append(np.linalg.norm(dt))
            total_q.append(dq)
    lt, lq = np.mean(total_t), np.mean(total_q)
    return lt + beta * lq, lt, lq


@pytest.mark.parametrize("unit", ["m", "mm"])
@pytest.mark.parametrize("norm", ["l2", "squared"])
def test_posenet_matches_hand_computation(unit, norm):
    beta = 5e5 if (unit, norm) == ("mm", "squared") else 1.7
    out = PoseNetLoss(beta=beta, translation_unit=unit, norm=norm)(PRED, TARGET)
    loss, lt, lq = _hand(PRED, TARGET, unit, norm, beta)
    assert float(out["loss_t"]) == pytest.approx(lt, rel=1e-5)
    assert float(out["loss_q"]) == pytest.approx(lq, rel=1e-5)
    assert float(out["loss"]) == pytest.approx(loss, rel=1e-5)


def test_paper_setting_balances_50mm_against_007():
    # docs/paper.md: 1/2 * 50^2 = 1250  ~  5e5 * 1/2 * 0.07^2 = 1225
    pred = torch.tensor([[0.05, 0.0, 0.0, 1.0, 0.07, 0.0, 0.0]])
    target = torch.tensor([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    out = PoseNetLoss(beta=5e5, translation_unit="mm", norm="squared")(pred, target)
    assert float(out["loss_t"]) == pytest.approx(1250.0, rel=1e-5)
    assert float(5e5 * out["loss_q"]) == pytest.approx(1225.0, rel=1e-4)


def test_quaternion_sign_invariance():
    loss = PoseNetLoss(beta=10.0)
    flipped = TARGET.clone()
    flipped[:, 3:] *= -1
    assert torch.allclose(loss(PRED, TARGET)["loss"], loss(PRED, flipped)["loss"])
    no_min = PoseNetLoss(beta=10.0, sign_invariant=False)
    assert not torch.allclose(no_min(PRED, TARGET)["loss"], no_min(PRED, flipped)["loss"])


def test_beta_changes_the_balance():
    pred = PRED.clone().requires_grad_(True)
    ratios = []
    for beta in (0.1, 1.0, 100.0):
        pred.grad = None
        PoseNetLoss(beta=beta)(pred, TARGET)["loss"].backward()
        g = pred.grad
        ratios.append(float(g[:, 3:].norm() / g[:, :3].norm()))
    assert ratios[0] < ratios[1] < ratios[2]
    assert ratios[2] / ratios[1] == pytest.approx(100.0, rel=1e-4)


def test_zero_error_gradient_is_finite():
    target = TARGET.clone()
    target[:, 3:] /= target[:, 3:].norm(dim=1, keepdim=True)
    pred = target.clone().requires_grad_(True)
    out = PoseNetLoss(beta=1.0)(pred, target)
    out["loss"].backward()
    assert float(out["loss"].detach()) < 1e-5 and torch.isfinite(pred.grad).all()


def test_learned_loss_formula_and_gradients():
    loss = LearnedPoseLoss(s_x_init=0.5, s_q_init=-2.0, translation_unit="m", norm="l2")
    out = loss(PRED, TARGET)
    _, lt, lq = _hand(PRED, TARGET, "m", "l2", 0.0)
    expected = lt * math.exp(-0.5) + 0.5 + lq * math.exp(2.0) - 2.0
    assert float(out["loss"].detach()) == pytest.approx(expected, rel=1e-5)
    out["loss"].backward()
    assert loss.s_x.grad is not None and loss.s_q.grad is not None
    assert {n for n, _ in loss.named_parameters()} == {"s_x", "s_q"}
    # beta sets the starting balance: exp(s_x - s_q) = beta
    b = LearnedPoseLoss(beta=250.0)
    assert math.exp(float(b.s_x - b.s_q)) == pytest.approx(250.0, rel=1e-5)


def test_bad_settings_raise():
    with pytest.raises(VSLightningError, match="translation_unit"):
        PoseNetLoss(translation_unit="cm")
    with pytest.raises(VSLightningError, match="norm"):
        PoseNetLoss(norm="l1")
    with pytest.raises(VSLightningError, match="beta"):
        LearnedPoseLoss(beta=-1.0)


def test_rigid_flow_matches_hand_computation():
    from vs_lightning.models.losses import flow_epe, rigid_flow

    depth = torch.full((2, 96, 128), 2.0)
    K = torch.tensor([[83.1, 0, 63.5], [0, 83.1, 47.5], [0, 0, 1.0]]).expand(2, 3, 3)
    T = torch.eye(4).repeat(2, 1, 1)
    T[0, 0, 3] = 0.1  # desired camera 10 cm to the right: content moves left by f*t/Z pixels
    flow, valid = rigid_flow(depth, K, T, (24, 32))
    assert flow.shape == (2, 2, 24, 32) and bool(valid.all())
    torch.testing.assert_close(flow[0, 0], torch.full((24, 32), -0.1 * 83.1 / 2.0 / 4.0), atol=1e-4, rtol=0)
    assert float(flow[0, 1].abs().max()) < 1e-5 and float(flow[1].abs().max()) < 1e-5  # identity: no flow
    assert float(flow_epe(flow, flow, valid)) == 0.0  # exact: ‖f − f‖ of equal operands
    depth[1] = 0.0  # no depth: nothing valid, EPE 0 rather than NaN
    flow, valid = rigid_flow(depth, K, T, (24, 32))
    assert not bool(valid[1].any()) and torch.isfinite(flow_epe(flow, torch.zeros_like(flow), valid))



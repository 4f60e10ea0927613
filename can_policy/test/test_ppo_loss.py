"""PPO losses on hand-computed batches."""

import math

from can_policy.model.inference import gaussian_log_prob
from can_policy.rl.ppo import clipped_surrogate, compensation_penalty, normalize, value_loss
import pytest
import torch


def test_clipped_surrogate_hand_batch():
    ratio = torch.tensor([0.5, 1.0, 1.5, 1.1])
    adv = torch.tensor([1.0, -1.0, 2.0, -2.0])
    # Per sample max(-A r, -A clip(r, 0.8, 1.2)):
    #   r=0.5, A=1:  max(-0.5, -0.8) = -0.5   (pessimistic: the unclipped term)
    #   r=1.0, A=-1: max(1.0, 1.0)   = 1.0
    #   r=1.5, A=2:  max(-3.0, -2.4) = -2.4   (clipped)
    #   r=1.1, A=-2: max(2.2, 2.2)   = 2.2
    loss = clipped_surrogate(ratio.log(), adv, 0.2)
    assert float(loss) == pytest.approx((-0.5 + 1.0 - 2.4 + 2.2) / 4, abs=1e-6)


def test_clipped_surrogate_gradient_zero_when_clipped():
    log_ratio = torch.tensor([math.log(1.5)], requires_grad=True)
    clipped_surrogate(log_ratio, torch.tensor([2.0]), 0.2).backward()
    assert float(log_ratio.grad) == 0.0
    log_ratio = torch.tensor([math.log(1.1)], requires_grad=True)
    clipped_surrogate(log_ratio, torch.tensor([2.0]), 0.2).backward()
    assert float(log_ratio.grad) == pytest.approx(-2.0 * 1.1, rel=1e-6)


def test_value_loss_plain_and_clipped():
    v = torch.tensor([1.0, 3.0])
    ret = torch.tensor([0.0, 1.0])
    assert float(value_loss(v, ret)) == pytest.approx(0.5 * (1.0 + 4.0) / 2)
    old = torch.tensor([0.9, 1.0])
    # clipped values: 0.9 + clip(0.1) = 1.0; 1.0 + clip(2.0, 0.2) = 1.2
    # max((1-0)^2, (1-0)^2) = 1; max((3-1)^2, (1.2-1)^2) = 4
    assert float(value_loss(v, ret, old, 0.2)) == pytest.approx(0.5 * (1.0 + 4.0) / 2)
    v2 = torch.tensor([0.5])
    # unclipped (0.5 - 0)^2 = 0.25; clipped 1.0 + clip(-0.5, 0.2) = 0.8 -> 0.64: max 0.64
    assert float(value_loss(v2, torch.tensor([0.0]), torch.tensor([1.0]), 0.2)) == \
        pytest.approx(0.5 * 0.64)


def test_compensation_penalty_is_mean_squared_norm():
    mean = torch.tensor([[3.0, 4.0], [0.0, 1.0]])
    assert float(compensation_penalty(mean)) == pytest.approx((25.0 + 1.0) / 2)


def test_advantage_normalization():
    adv = normalize(torch.tensor([1.0, 2.0, 3.0, 4.0]))
    assert float(adv.mean()) == pytest.approx(0.0, abs=1e-7)
    assert float(adv.std()) == pytest.approx(1.0, abs=1e-6)


def test_gaussian_log_prob_matches_torch_normal():
    mean = torch.tensor([[0.1, -0.2], [1.0, 2.0]], dtype=torch.float64)
    log_std = torch.tensor([-0.5, 0.3], dtype=torch.float64)
    sample = torch.tensor([[0.0, 0.0], [1.5, 1.0]], dtype=torch.float64)
    scale = 2.0
    ours = gaussian_log_prob(sample, mean, log_std, scale)
    ref = torch.distributions.Normal(mean, scale * log_std.exp()).log_prob(sample).sum(-1)
    torch.testing.assert_close(ours, ref, rtol=1e-12, atol=1e-12)

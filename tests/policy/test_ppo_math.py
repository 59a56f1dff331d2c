import math

import pytest
import torch

from conav_drake.policy.ppo_math import compute_gae, gaussian_entropy, gaussian_log_prob, ppo_loss


def test_gae_by_hand():
    # Two steps, one env; the episode ends after step 0, so step 1 bootstraps from next_value only.
    rewards = torch.tensor([[1.0], [2.0]])
    values = torch.tensor([[0.5], [1.0]])
    ended = torch.tensor([[True], [False]])
    next_value = torch.tensor([3.0])
    gamma, lam = 0.9, 0.8
    adv, ret = compute_gae(rewards, values, ended, next_value, gamma, lam)
    delta1 = 2.0 + 0.9 * 3.0 - 1.0  # 3.7
    delta0 = 1.0 - 0.5  # no bootstrap across the end
    torch.testing.assert_close(adv, torch.tensor([[delta0], [delta1]]))
    torch.testing.assert_close(ret, adv + values)


def test_gae_lambda_one_is_discounted_return():
    rewards = torch.tensor([[1.0], [1.0], [1.0]])
    values = torch.zeros(3, 1)
    _, ret = compute_gae(rewards, values, torch.zeros(3, 1, dtype=torch.bool), torch.tensor([10.0]), 0.5, 1.0)
    torch.testing.assert_close(ret[:, 0], torch.tensor([1 + 0.5 + 0.25 + 1.25, 1 + 0.5 + 2.5, 1 + 5.0]))


def test_gaussian_log_prob_and_entropy_match_torch():
    mean = torch.tensor([[0.1, -0.2]])
    log_std = torch.tensor([-0.5, 0.3])
    action = torch.tensor([[0.4, 0.0]])
    dist = torch.distributions.Normal(mean, log_std.exp())
    torch.testing.assert_close(gaussian_log_prob(action, mean, log_std), dist.log_prob(action).sum(-1))
    torch.testing.assert_close(gaussian_entropy(log_std, torch.Size([1])), dist.entropy().sum(-1))


def test_ppo_loss_by_hand():
    old = torch.log(torch.tensor([0.5, 0.5]))
    new = torch.log(torch.tensor([0.8, 0.3]))  # ratios 1.6 and 0.6
    adv = torch.tensor([1.0, -1.0])
    new_v = torch.tensor([1.0, 3.0])
    old_v = torch.tensor([0.0, 2.0])
    ret = torch.tensor([2.0, 2.0])
    loss, d = ppo_loss(new, old, adv, new_v, old_v, ret, torch.tensor([1.0, 1.0]), 0.2, 0.5, 0.5, 0.01)
    # Policy: min(1.6*1, 1.2*1) = 1.2 and min(0.6*-1, 0.8*-1) = -0.8 -> loss -(1.2 - 0.8)/2 = -0.2.
    assert d["policy_loss"] == pytest.approx(-0.2)
    # Value: env0 unclipped (1-2)^2 = 1, clipped 0.5 -> (0.5-2)^2 = 2.25, max 2.25;
    # env1 unclipped 1, clipped 2.5 -> 0.25, max 1; 0.5 * mean = 0.8125.
    assert d["value_loss"] == pytest.approx(0.8125)
    assert float(loss) == pytest.approx(-0.2 + 0.5 * 0.8125 - 0.01 * 1.0)
    assert d["clip_fraction"] == pytest.approx(1.0)
    assert d["approx_kl"] == pytest.approx(((0.6 - math.log(1.6)) + (-0.4 - math.log(0.6))) / 2)

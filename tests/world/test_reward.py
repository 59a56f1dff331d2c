"""Eq. 5/6 branch by branch, in the printed order, and the outcome classification."""

import numpy as np
import pytest

from conav_drake.config import ConfigError
from conav_drake.world.config import RewardConfig
from conav_drake.world.reward import OUTCOME_NAMES, episode_outcome, paper_reward

R = RewardConfig()
INF = np.inf


def _reward(d_min, d_pr=0.1, d_o=INF, d_goal=3.0, previous=3.5):
    return float(paper_reward(R, np.array([d_min]), np.array([d_pr]), np.array([d_o]), np.array([d_goal]), np.array([previous]), 0.25)[0])


@pytest.mark.parametrize(
    "kwargs, expected",
    [
        (dict(d_min=-0.01, d_pr=0.5, d_o=0.0, d_goal=0.0), -20.0),  # collision wins over everything
        (dict(d_min=1.0, d_pr=0.26, d_o=0.0), -20.0),  # contact loss
        (dict(d_min=1.0, d_o=0.29), -20.0),  # static obstacle closer than 0.3 m (Eq. 6)
        (dict(d_min=0.1, d_goal=0.1), 2.5 * (0.1 - 0.25)),  # discomfort before the goal, as printed
        (dict(d_min=0.3, d_goal=0.2), 10.0),  # goal
        (dict(d_min=0.3, d_goal=3.0, previous=3.5), 2 * 0.5),  # progress
        (dict(d_min=0.0, d_goal=3.0, previous=3.0), 0.0),  # d_min = 0 is neither collision nor discomfort
        (dict(d_min=1.0, d_pr=0.25), 2 * 0.5),  # exactly 0.25 m is still contact
    ],
)
def test_reward_branches(kwargs, expected):
    assert _reward(**kwargs) == pytest.approx(expected)


def test_contact_strain_costs_running_steps_beyond_its_distance_only():
    strained = RewardConfig(contact_strain_factor=5.0, contact_strain_distance_m=0.10)

    def reward(config, d_min=1.0, d_pr=0.1, d_goal=3.0):
        return float(paper_reward(config, np.array([d_min]), np.array([d_pr]), np.array([INF]), np.array([d_goal]),
                                  np.array([3.5]), 0.25)[0])

    assert reward(strained, d_pr=0.18) == pytest.approx(2 * 0.5 - 5.0 * 0.08)  # progress less the strain
    assert reward(strained, d_min=0.1, d_pr=0.2) == pytest.approx(2.5 * (0.1 - 0.25) - 5.0 * 0.1)
    assert reward(strained, d_pr=0.10) == reward(R, d_pr=0.10) == 1.0  # within the distance: the paper's
    # Terminal steps keep the paper's values.
    assert reward(strained, d_pr=0.26) == -20.0
    assert reward(strained, d_min=-0.1, d_pr=0.2) == -20.0
    assert reward(strained, d_pr=0.2, d_goal=0.1) == 10.0
    with pytest.raises(ConfigError, match="contact_strain_distance_m"):
        RewardConfig(contact_strain_distance_m=0.3)
    with pytest.raises(ConfigError, match="contact_strain_factor"):
        RewardConfig(contact_strain_factor=-1.0)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("collision_reward", 5.0, r"collision_reward: must be in \[-1000.0, 0.0\]"),
    ("contact_loss_reward", float("nan"), "contact_loss_reward: must be finite"),
    ("static_collision_reward", float("-inf"), "static_collision_reward: must be finite"),
    ("success_reward", -1.0, r"success_reward: must be in \[0.0, 1000.0\]"),
    ("progress_factor", float("inf"), "progress_factor: must be finite"),
    ("discomfort_factor", -2.5, "discomfort_factor: must be in"),
])
def test_reward_values_are_checked(field, value, message):
    from conav_drake.config import from_dict
    from conav_drake.world.config import ScenarioConfig

    with pytest.raises(ConfigError, match=message):
        from_dict(ScenarioConfig, {"reward": {field: value}})


def test_time_cost_charges_every_running_step_and_no_terminal_one():
    timed = RewardConfig(time_cost_per_step=0.05)

    def reward(config, **kwargs):
        d = dict(d_min=1.0, d_pr=0.1, d_o=INF, d_goal=3.0, previous=3.5) | kwargs
        return float(paper_reward(config, np.array([d["d_min"]]), np.array([d["d_pr"]]), np.array([d["d_o"]]),
                                  np.array([d["d_goal"]]), np.array([d["previous"]]), 0.25)[0])

    assert reward(timed) == pytest.approx(2 * 0.5 - 0.05)  # progress less the cost
    assert reward(timed, d_goal=3.5) == pytest.approx(-0.05)  # standing still pays it too
    assert reward(timed, d_min=0.1) == pytest.approx(2.5 * (0.1 - 0.25) - 0.05)
    # Terminal: contact loss, collision, static collision, the goal, and the goal reached inside
    # the discomfort zone (whose reward is the discomfort term, still without the cost).
    for terminal in (dict(d_pr=0.26), dict(d_min=-0.1), dict(d_o=0.2), dict(d_goal=0.1), dict(d_min=0.1, d_goal=0.1)):
        assert reward(timed, **terminal) == reward(R, **terminal)
    with pytest.raises(ConfigError, match="time_cost_per_step"):
        RewardConfig(time_cost_per_step=-0.1)


def test_eq5_is_eq6_without_static_obstacles():
    assert _reward(1.0, d_o=INF) == _reward(1.0, d_o=1e9)


@pytest.mark.parametrize(
    "d_min, d_pr, d_o, d_goal, steps, expected",
    [
        (-0.1, 0.5, 0.0, 0.0, 100, "collision_dynamic"),
        (0.5, 0.3, 0.0, 0.0, 100, "contact_loss"),
        (0.5, 0.1, 0.2, 0.0, 100, "collision_static"),
        (0.1, 0.1, 1.0, 0.2, 100, "success"),
        (0.5, 0.1, 1.0, 1.0, 100, "timeout"),
        (0.5, 0.1, 1.0, 1.0, 99, "running"),
    ],
)
def test_outcome_classification(d_min, d_pr, d_o, d_goal, steps, expected):
    out = episode_outcome(R, *(np.array([v]) for v in (d_min, d_pr, d_o, d_goal)), 0.25, np.array([steps]), 100)
    assert OUTCOME_NAMES[int(out[0])] == expected

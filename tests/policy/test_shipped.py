"""Every shipped checkpoint loads and walks its patient to the goal in its own scenario."""

import numpy as np
import pytest

from conav_drake.evaluate import run_episodes, summarize
from conav_drake.policy.runner import load_any_policy, policy_variant, scenario_for_policy
from conav_drake.policy.shipped import SHIPPED_MODELS
from conav_drake.world.config import scenario_config
from conav_drake.world.world import CoNavWorld

EPISODES = 16


@pytest.mark.parametrize("model", SHIPPED_MODELS)
def test_a_shipped_policy_reaches_the_goal_in_its_scenario(model):
    scene = "ward_crossing" if policy_variant(model) == "v2" else "circle_crossing"
    scenario = scenario_for_policy(scenario_config(scene, humans=5, crowd_reacts=True), model)
    world = CoNavWorld(scenario, EPISODES, seed=3)
    policy = load_any_policy(model, world)
    records = run_episodes(world, policy, EPISODES)
    rates = summarize(records)["metrics"]
    # A trained policy succeeds in 70-90 % of such episodes (README, Tables 1-2); random weights
    # or a checkpoint read into the wrong inputs reach none.
    assert rates["success"] >= 0.4, (model, rates)
    assert np.all(np.isfinite(policy.last_value))

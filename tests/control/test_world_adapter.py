"""The safety layer's view of the fast world: the gait-velocity estimate the filter reads."""

import dataclasses

import numpy as np
import pytest

from conav_drake.config import ConfigError
from conav_drake.control.safety_filter import SafetyFilter, SafetyFilterConfig
from conav_drake.control.world_adapter import (
    EKF_TICK_GAIN,
    FilterLayer,
    GaitVelocityEstimate,
    SafetyStack,
    episode_batch,
)
from conav_drake.evaluate import run_episodes, summarize
from conav_drake.perception.ekf import GaitEkf, GaitEkfConfig
from conav_drake.world.config import scenario_config
from conav_drake.world.world import CoNavWorld


def _ekf_share_of_a_step(step_s: float, tick_s: float, period_s: float, config: GaitEkfConfig) -> float:
    """The share of a gait-velocity step (0.9 -> 0.3 m/s at step_s after a scan, the hands
    measured without noise every period_s) that the EKF's velocity shows tick_s after the step."""
    ekf, before, after = GaitEkf(config), 0.9, 0.3
    start = 3.0 + step_s  # 3 s at 0.9 m/s first: the estimate has settled

    def position(t):
        return before * t if t < start else before * start + after * (t - start)

    for scan in range(int((start + tick_s) / period_s + 1e-9) + 1):
        z = np.array([position(scan * period_s), 0.0])
        if not ekf.initialised:
            ekf.initialise(z, config.midpoint_std_m)
        else:
            ekf.predict(period_s)
            ekf.update(z, config.midpoint_std_m)
    return (before - ekf.velocity[0]) / (before - after)


def test_the_default_gain_is_the_diagram_ekfs_response_one_tick_after_a_step():
    from conav_drake.diagram import CoNavDiagramConfig

    diagram = CoNavDiagramConfig()
    config = GaitEkfConfig(acceleration_std_mps2=diagram.ekf_acceleration_std_mps2,
                           midpoint_std_m=diagram.ekf_midpoint_std_m)
    tick = scenario_config("circle_crossing").dt_s
    shares = [_ekf_share_of_a_step(phase, tick, diagram.lidar_period_s, config)
              for phase in np.linspace(0.0, diagram.lidar_period_s, 10, endpoint=False)]
    assert 0.45 < min(shares) and max(shares) < 0.8  # where the step falls between scans matters
    assert np.mean(shares) == pytest.approx(EKF_TICK_GAIN, abs=0.01)


def test_the_estimate_lags_the_observation_and_restarts_with_each_episode():
    estimate = GaitVelocityEstimate(0.5)
    np.testing.assert_array_equal(estimate(np.array([[1.0, 0.0], [0.0, 2.0]]), np.array([0, 1])),
                                  [[1.0, 0.0], [0.0, 2.0]])  # the first observation as it is
    # An observation that reverses within a tick: the estimate moves half way.
    np.testing.assert_allclose(estimate(np.array([[-1.0, 0.0], [0.0, 0.0]]), np.array([0, 2])),
                               [[0.0, 0.0], [0.0, 0.0]])  # row 1 is a new episode: its observation
    np.testing.assert_allclose(estimate.memory()["velocity"], [[0.0, 0.0], [0.0, 0.0]])
    raw = GaitVelocityEstimate(1.0)
    for observed in ([[0.3, 0.1]], [[-0.7, 0.2]]):
        np.testing.assert_array_equal(raw(np.array(observed), np.array([4])), observed)
    restored = GaitVelocityEstimate(0.5)
    restored.set_memory(estimate.memory())
    for tracker in (estimate, restored):
        np.testing.assert_allclose(tracker(np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([0, 2])), [[0.5, 0.5]] * 2)
    # Episode ids repeat after a seeded reset: restart() makes the rows take their next observation.
    estimate.restart(np.array([True, False]))
    np.testing.assert_allclose(estimate(np.array([[3.0, 3.0], [3.0, 3.0]]), np.array([0, 2])), [[3.0, 3.0], [1.75, 1.75]])
    estimate.restart()
    assert estimate.memory() == {}
    for gain in (0.0, 1.5):
        with pytest.raises(ConfigError, match=r"gait_velocity_gain: must be in \[1e-06, 1.0\]"):
            GaitVelocityEstimate(gain)


def test_the_filter_layer_reads_the_estimate_and_the_hands_as_the_ekf_held_them():
    scenario = scenario_config("circle_crossing", humans=5)
    world = CoNavWorld(scenario, 3, seed=4)
    world.reset()
    actions = np.tile([0.9, 0.0], (3, 1))
    for _ in range(2):  # the coupled patient follows a tick late: walking after the second step
        observation, *_ = world.step(actions)
    assert np.all(np.linalg.norm(world.patient_velocity, axis=1) > 0.1)
    config = SafetyFilterConfig.for_scenario(scenario)
    layer = FilterLayer(world, config, gait_velocity_gain=0.4, patient_position_age_s=0.05)
    layer(observation, actions)
    first = np.array(observation["patient_velocity"], dtype=float)
    flipped = dict(observation, patient_velocity=-first - 0.5)
    expected = first + 0.4 * (flipped["patient_velocity"] - first)
    held = world.patient_position - 0.05 * world.patient_velocity
    reference = SafetyFilter(config, batch_size=3)
    reference.filter_batch(episode_batch(world, observation, patient_velocity=first, patient_position=held),
                           actions)  # the same warm start
    want = reference.filter_batch(episode_batch(world, flipped, patient_velocity=expected, patient_position=held),
                                  actions)
    np.testing.assert_array_equal(layer(flipped, actions), np.stack([result.u for result in want]))
    np.testing.assert_allclose(layer.gait_velocity.velocity, expected)
    with pytest.raises(ConfigError, match=r"patient_position_age_s: must be in \[0.0, 0.25\]"):
        FilterLayer(world, config, patient_position_age_s=0.3)


def test_with_the_plants_base_and_its_lag_rows_the_filter_keeps_v1_deploy_moving():
    # Session 12: reading the raw observed gait velocity, this layer timed out in 66 % of these
    # episodes (a two-tick limit cycle with the coupled patient, docs/control.md session 13).
    from conav_drake.policy.runner import load_any_policy, scenario_for_policy

    scenario = scenario_for_policy(scenario_config("circle_crossing", humans=5, crowd_reacts=True, base="plant"),
                                   "v1_deploy")
    config = SafetyFilterConfig.for_scenario(scenario)
    assert config.base_lag_s == scenario.robot.velocity_time_constant_s > 0.0
    world = CoNavWorld(scenario, 32, seed=500)
    stack = SafetyStack(load_any_policy("v1_deploy", world), FilterLayer(world, config))
    metrics = summarize(run_episodes(world, stack, 64))["metrics"]
    assert metrics["success"] >= 0.8 and metrics["contact_loss"] <= 0.05, metrics
    assert dataclasses.replace(config, base_lag_s=0.0) == SafetyFilterConfig.for_scenario(
        scenario_for_policy(scenario_config("circle_crossing", humans=5, crowd_reacts=True), "v1_deploy"))


def test_a_safety_layer_env_reset_with_the_same_seed_repeats_its_commands():
    from conav_drake.control.world_adapter import SafetyLayerEnv
    from conav_drake.world.envs import CoNavVectorEnv

    scenario = scenario_config("circle_crossing", humans=3)
    env = SafetyLayerEnv(CoNavVectorEnv(scenario, 4, seed=5), SafetyFilterConfig.for_scenario(scenario))
    runs = []
    for _ in range(2):
        env.reset(seed=5)
        runs.append([env.step(np.tile([0.8, 0.3], (4, 1)))[4]["safe_action"] for _ in range(6)])
    np.testing.assert_array_equal(runs[0], runs[1])
    state = env.state_dict()
    del state["gait_velocity"]  # as saved before the estimate existed
    with pytest.raises(ConfigError, match="saved before the filter read the gait velocity through GaitVelocityEstimate"):
        env.load_state_dict(state)


def test_a_base_slower_than_the_filter_models_is_refused_by_name(tmp_path):
    slow = tmp_path / "slow.yaml"
    slow.write_text("kind: circle_crossing\nrobot: {velocity_time_constant_s: 0.2}\n")
    with pytest.raises(ConfigError, match=r"robot.velocity_time_constant_s: the safety filter models a base lag "
                                          r"of at most half a tick \(0.125 s\), got 0.2"):
        SafetyFilterConfig.for_scenario(scenario_config(str(slow)))

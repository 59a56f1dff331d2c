"""CoNavPolicy: the fast world's observation and policy at 4 Hz with zero-order hold."""

import numpy as np
import pytest
import torch

from conav_drake.policy.network import CoNavNetwork, NetworkConfig
from conav_drake.policy.runner import LearnedPolicy
from conav_drake.systems.conav_policy import CoNavPolicy, nearest_beams
from conav_drake.world.config import SCENARIO_DIR, scenario_config
from conav_drake.world.policies import make_policy
from conav_drake.world.world import CoNavWorld

TINY = dict(edge_embedding_size=8, edge_rnn_size=16, attention_size=8, node_embedding_size=8, node_rnn_size=16, head_size=16)


def make_world(humans=4, seed=0):
    world = CoNavWorld(scenario_config("circle_crossing", humans=humans), 1, seed)
    world.reset(seed=seed)
    return world


def fix_inputs(system, context, world, patient_velocity=(0.0, 0.0), patient_position=(np.nan, np.nan)):
    system.get_input_port(0).FixValue(context, np.array([*world.robot_position[0], *world.robot_velocity[0]]))
    system.get_input_port(1).FixValue(context, [float(world.robot_heading[0])])
    system.get_input_port(2).FixValue(context, np.hstack([world.human_position[0], world.human_velocity[0]]).ravel())
    system.get_input_port(3).FixValue(context, np.array([*patient_position, *patient_velocity], dtype=float))


def test_scripted_policy_matches_the_fast_world():
    world = make_world()
    system = CoNavPolicy(world, lambda observer: make_policy("straight", observer))
    context = system.CreateDefaultContext()
    fix_inputs(system, context, world)
    system.ExecuteForcedEvents(context)
    command = system.get_output_port(0).Eval(context)
    reference = make_world()
    expected = make_policy("straight", reference)(reference.observe(np.array([0]), reset=True))[0]
    np.testing.assert_allclose(command, expected)
    assert np.isnan(system.get_output_port(1).Eval(context)[0])  # scripted: no critic


def test_learned_policy_keeps_its_recurrent_state_in_the_context():
    torch.manual_seed(0)
    network = CoNavNetwork(NetworkConfig(variant="v1", **TINY))
    world = make_world()
    system = CoNavPolicy(world, lambda observer: LearnedPolicy(network, 1, observer.config.humans))
    first = system.CreateDefaultContext()
    fix_inputs(system, first, world, patient_velocity=(0.3, 0.0))
    fresh = system.CreateDefaultContext()
    fix_inputs(system, fresh, world, patient_velocity=(0.3, 0.0))
    system.ExecuteForcedEvents(first)
    a1 = system.get_output_port(0).Eval(first).copy()
    system.ExecuteForcedEvents(first)
    a2 = system.get_output_port(0).Eval(first).copy()
    system.ExecuteForcedEvents(fresh)
    np.testing.assert_allclose(system.get_output_port(0).Eval(fresh), a1)  # same first step
    assert not np.allclose(a1, a2)  # the second step saw a different recurrent state
    # The same as running the network by hand for two steps.
    policy = LearnedPolicy(network, 1, world.config.humans)
    observer = make_world()
    observer_obs = observer.observe(np.array([0]), reset=True)
    observer_obs["patient_velocity"] = np.array([[0.3, 0.0]], dtype=np.float32)
    policy(observer_obs)
    second = observer.observe(np.array([0]), reset=False)
    second["patient_velocity"] = np.array([[0.3, 0.0]], dtype=np.float32)
    np.testing.assert_allclose(policy(second)[0], a2, rtol=1e-5, atol=1e-6)
    assert np.isfinite(system.get_output_port(1).Eval(first)[0])  # the critic's value


def test_a_policy_trained_with_the_patient_offset_reads_it_from_the_estimate():
    import dataclasses

    scenario = scenario_config("circle_crossing", humans=4)
    scenario = dataclasses.replace(scenario, observation=dataclasses.replace(scenario.observation, patient_offset=True))
    world = CoNavWorld(scenario, 1, 0)
    world.reset(seed=0)
    network = CoNavNetwork(NetworkConfig(variant="v1", patient_offset=True, **TINY))
    system = CoNavPolicy(world, lambda observer: LearnedPolicy(network, 1, observer.config.humans))
    context = system.CreateDefaultContext()
    hands = world.handle_position()[0] + [-0.12, 0.05]
    fix_inputs(system, context, world, patient_velocity=(0.3, 0.0), patient_position=hands)
    system.ExecuteForcedEvents(context)
    # The estimate's offset exactly (the observer adds no noise), and its gait velocity.
    np.testing.assert_allclose(system.last_observation["patient_offset"][0], [-0.12, 0.05], atol=1e-6)
    np.testing.assert_allclose(system.last_observation["patient_velocity"][0], [0.3, 0.0], atol=1e-6)
    fix_inputs(system, context, world, patient_velocity=(0.0, 0.0))  # the EKF has no patient
    system.ExecuteForcedEvents(context)
    np.testing.assert_array_equal(system.last_observation["patient_offset"][0], [0.0, 0.0])
    assert np.all(np.isfinite(system.get_output_port(0).Eval(context)))


def test_the_observer_reads_the_estimates_gait_velocity_without_the_fast_worlds_lag():
    scenario = scenario_config(str(SCENARIO_DIR / "circle_crossing_ekf_lag.yaml"), humans=4)
    assert scenario.observation.patient_velocity_lag_gain < 1.0
    world = CoNavWorld(scenario, 1, 0)
    world.reset(seed=0)
    network = CoNavNetwork(NetworkConfig(variant="v1", **TINY))
    system = CoNavPolicy(world, lambda observer: LearnedPolicy(network, 1, observer.config.humans))
    context = system.CreateDefaultContext()
    for velocity in ((0.0, 0.0), (0.8, 0.1)):  # a step: the EKF's lag is already in its estimate
        fix_inputs(system, context, world, patient_velocity=velocity)
        system.ExecuteForcedEvents(context)
        np.testing.assert_allclose(system.last_observation["patient_velocity"][0], velocity, atol=1e-6)
    assert world.config.observation.patient_velocity_lag_gain < 1.0  # the world passed in is untouched


def test_command_is_clipped_to_v_max():
    world = make_world()

    class Fast:
        def __call__(self, observation):
            return np.array([[3.0, 4.0]])

        def reset(self, done):
            pass

    system = CoNavPolicy(world, lambda observer: Fast())
    context = system.CreateDefaultContext()
    fix_inputs(system, context, world)
    system.ExecuteForcedEvents(context)
    np.testing.assert_allclose(system.get_output_port(0).Eval(context), [0.6, 0.8])


def test_lidar_policies_need_the_front_scan():
    import dataclasses

    config = scenario_config("circle_crossing", humans=2)
    config = dataclasses.replace(config, observation=dataclasses.replace(config.observation, lidar=True))
    world = CoNavWorld(config, 1, 0)
    world.reset(seed=0)
    with pytest.raises(ValueError, match="front_lidar_angles"):
        CoNavPolicy(world, lambda observer: make_policy("straight", observer))
    angles = np.linspace(-2.356, 2.356, 1081)
    system = CoNavPolicy(world, lambda observer: make_policy("straight", observer), front_lidar_angles=angles)
    assert system.get_input_port(4).get_name() == "front_ranges"
    np.testing.assert_array_equal(nearest_beams(angles, angles[::12]), np.arange(0, 1081, 12))


@pytest.mark.parametrize("lidar_format", ["ranges", "points"])
def test_the_front_scan_becomes_the_observations_lidar_vector(lidar_format):
    import dataclasses

    from conav_drake.world.observation import lidar_beam_angles, lidar_features

    config = scenario_config("circle_crossing", humans=2)
    observation = dataclasses.replace(config.observation, lidar=True, lidar_format=lidar_format)
    world = CoNavWorld(dataclasses.replace(config, observation=observation), 1, 0)
    world.reset(seed=0)
    angles = np.linspace(-2.356, 2.356, 1081)
    system = CoNavPolicy(world, lambda observer: make_policy("straight", observer), front_lidar_angles=angles)
    context = system.CreateDefaultContext()
    fix_inputs(system, context, world)
    scan = 1.0 + 0.004 * np.arange(len(angles))  # each beam its own range
    system.get_input_port(4).FixValue(context, scan)
    system.ExecuteForcedEvents(context)
    beams = nearest_beams(angles, lidar_beam_angles(observation))
    assert beams[len(beams) // 2] == 540 and beams[0] == 0 and beams[-1] == 1080  # 3 deg steps over 270 deg
    sampled = scan[beams][None]
    expected = lidar_features(sampled, world.robot_heading[:1], observation)
    np.testing.assert_allclose(system.last_observation["lidar"], expected, rtol=1e-6)
    assert system.last_observation["lidar"].shape == (1, observation.lidar_beams * (1 if lidar_format == "ranges" else 2))


def test_the_policy_acts_every_dt_and_holds_its_command_in_between():
    from pydrake.systems.analysis import Simulator

    world = make_world()
    calls = []

    class Counting:
        def __call__(self, observation):
            calls.append(len(calls))
            return np.array([[0.1 * len(calls), 0.0]])

        def reset(self, done):
            pass

    system = CoNavPolicy(world, lambda observer: Counting())
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    fix_inputs(system, context, world)
    held = {}
    for t in (0.05, 0.1, 0.2, 0.3, 0.4, 0.45, 0.55, 0.7):  # 4 Hz: ticks at 0, 0.25 and 0.5 s
        simulator.AdvanceTo(t)
        held[t] = system.get_output_port(0).Eval(context)[0]
    assert len(calls) == 3
    assert [held[t] for t in (0.05, 0.1, 0.2)] == pytest.approx([0.1] * 3)  # the first tick's command, held
    assert [held[t] for t in (0.3, 0.4, 0.45)] == pytest.approx([0.2] * 3)
    assert [held[t] for t in (0.55, 0.7)] == pytest.approx([0.3] * 2)

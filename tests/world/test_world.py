"""The batched world: seeding, placement, FOV masking, observation, configs, gymnasium API."""

import argparse
import dataclasses
import json

import numpy as np
import pytest

from conav_drake.config import ConfigError, from_dict, load_yaml
from conav_drake.platform import (
    BASE_MAX_ACCELERATION_MPS2,
    BASE_VELOCITY_TIME_CONSTANT_S,
    FRONT_LIDAR_XY_YAW,
    HANDLE_IN_BASE,
)
from conav_drake.world.config import (
    SCENARIO_DIR,
    ObservationConfig,
    RewardConfig,
    RobotConfig,
    ScenarioConfig,
    scenario_config,
)
from conav_drake.world.envs import CoNavEnv, CoNavVectorEnv
from conav_drake.world.policies import make_policy
from conav_drake.world.world import CoNavWorld, base_lag_s, base_response, command_for_displacement


def _run(config, batch, seed, steps, policy="straight"):
    world = CoNavWorld(config, batch, seed=seed)
    obs = world.reset()
    controller = make_policy(policy, world)
    trace = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = world.step(controller(obs))
        trace.append((reward.copy(), info["outcome"].copy(), obs["spatial_edges"].copy()))
    return trace


@pytest.mark.parametrize("name", ["circle_crossing", "hospital_corridor"])
def test_same_seed_is_bit_identical_and_other_seed_differs(name):
    config = scenario_config(name, humans=5)
    a, b, c = _run(config, 8, 3, 30), _run(config, 8, 3, 30), _run(config, 8, 4, 30)
    assert all(np.array_equal(x, y) for s, t in zip(a, b) for x, y in zip(s, t))
    assert not all(np.array_equal(s[0], t[0]) for s, t in zip(a, c))


def test_reset_places_everyone_apart_and_patient_at_the_handle():
    config = scenario_config("circle_crossing", humans=17)
    world = CoNavWorld(config, 64, seed=0)
    world.reset()
    gap = np.linalg.norm(world.human_position[:, :, None] - world.human_position[:, None], axis=-1)
    need = world.human_radius[:, :, None] + world.human_radius[:, None] + config.reward.discomfort_distance_m
    off_diagonal = ~np.eye(17, dtype=bool)
    assert np.all(gap[:, off_diagonal] >= need[:, off_diagonal])
    robot_gap = np.linalg.norm(world.human_position - world.robot_position[:, None], axis=-1)
    assert np.all(robot_gap >= world.human_radius + config.robot.radius_m + config.reward.discomfort_distance_m)
    assert np.all(np.linalg.norm(world.robot_goal - world.robot_position, axis=-1) >= 6.0)
    np.testing.assert_allclose(world.patient_position, world.handle_position())
    # The handle is behind the robot, opposite its heading (towards the goal).
    heading = np.stack([np.cos(world.robot_heading), np.sin(world.robot_heading)], -1)
    np.testing.assert_allclose(np.sum((world.handle_position() - world.robot_position) * heading, -1), HANDLE_IN_BASE[0])


def test_placement_is_bounded_and_reports_impossible_density():
    # 50 humans with mirrored goals cannot fit a 6 m circle (DS-RNN would loop forever).
    with pytest.raises(ConfigError, match="density is too high"):
        CoNavWorld(dataclasses.replace(scenario_config("circle_crossing", humans=50), placement_restarts=3), 2, seed=0).reset()
    # On a larger circle 50 humans fit.
    roomy = from_dict(ScenarioConfig, {"humans": 50, "circle_crossing": {"circle_radius_m": 25.0}})
    world = CoNavWorld(roomy, 4, seed=0)
    world.reset()
    assert world.human_present.all()


@pytest.mark.parametrize("model", ["orca", "social_force"])
def test_no_humans_with_obstacles(model):
    config = from_dict(ScenarioConfig, {"kind": "hospital_corridor", "humans": 0, "crowd": {"model": model}})
    trace = _run(config, 2, 0, 5, policy="orca")
    assert all(np.all(np.isfinite(r)) for r, _, _ in trace)


def test_hospital_corridor_counts_obstacles_and_free_start():
    config = scenario_config("hospital_corridor")
    world = CoNavWorld(config, 32, seed=1)
    world.reset()
    counts = world.human_present.sum(axis=1)
    assert counts.min() >= 2 and counts.max() <= 7
    d = world.distances()
    assert np.all(d["d_o"] > config.reward.static_distance_m)
    assert np.all(d["d_min"] > 0)


def test_fov_masks_humans_outside_70_degrees():
    config = scenario_config("circle_crossing", humans=2)
    world = CoNavWorld(config, 1, seed=0)
    world.reset()
    world.robot_position[:] = 0.0
    world.robot_heading[:] = 0.0
    world.human_position[0] = [[3.0, 3.0 * np.tan(np.radians(34.0))], [3.0, 3.0 * np.tan(np.radians(36.0))]]
    assert world.visible(np.array([0])).tolist() == [[True, False]]
    world.robot_heading[:] = np.pi  # looking the other way
    assert world.visible(np.array([0])).tolist() == [[False, False]]


def test_unseen_humans_as_in_dsrnn():
    config = scenario_config("circle_crossing", humans=1)
    world = CoNavWorld(config, 1, seed=0)
    world.reset()
    world.robot_position[:] = 0.0
    world.robot_heading[:] = 0.0
    world.human_position[0, 0] = [-3.0, 0.0]  # behind: never seen
    world.human_velocity[0, 0] = [0.5, 0.0]
    world.last_seen[:] = [15.0, 15.0, 0.0, 0.0]
    obs = world.observe(np.array([0]), reset=False)
    np.testing.assert_allclose(obs["spatial_edges"][0, 0], [15.0, 15.0])
    world.human_position[0, 0] = [3.0, 0.0]  # in view: seen exactly
    world.observe(np.array([0]), reset=False)
    world.human_position[0, 0] = [-3.0, 0.0]  # out of view again: extrapolated at the last velocity
    obs = world.observe(np.array([0]), reset=False)
    np.testing.assert_allclose(obs["spatial_edges"][0, 0], [3.0 + 0.25 * 0.5, 0.0], atol=1e-6)


def test_observation_layout_and_lidar():
    config = from_dict(ScenarioConfig, {"kind": "hospital_corridor", "humans": 4,
                                        "observation": {"lidar": True, "lidar_beams": 37, "lidar_format": "ranges"}})
    env = CoNavVectorEnv(config, 3, seed=0)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    node = obs["robot_node"]
    world = env.world
    np.testing.assert_allclose(node[:, 0:2], world.robot_position, atol=1e-5)
    np.testing.assert_allclose(node[:, 4:6], world.robot_goal, atol=1e-5)
    assert np.all(node[:, 6] == 1.0) and np.allclose(node[:, 8], config.robot.radius_m)
    assert obs["lidar"].shape == (3, 37)
    # The corridor is 3 m wide: some beam hits a wall within its half width plus the lidar offset.
    assert np.all(obs["lidar"].min(axis=1) < 2.0)


@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5])
def test_lidar_points_are_world_axes_end_points_whatever_the_heading(heading):
    # A wall along y = 1 m in the ward: the beams that hit it end on it, in world axes relative to
    # the robot, so the network sees the same wall for every base heading.
    config = from_dict(ScenarioConfig, {"kind": "ward_crossing", "humans": 0, "observation": {"lidar": True}})
    ranges_config = dataclasses.replace(config, observation=dataclasses.replace(config.observation, lidar_format="ranges"))
    points_world, ranges_world = CoNavWorld(config, 1, seed=0), CoNavWorld(ranges_config, 1, seed=0)
    for world in (points_world, ranges_world):
        world.reset()
        world.robot_position[:] = [0.0, 0.0]
        world.robot_heading[:] = heading
        world.edges.mask[:] = False
        world.edges.start[0, 0], world.edges.end[0, 0], world.edges.mask[0, 0] = [-20.0, 1.0], [20.0, 1.0], True
    points = points_world.observe(np.array([0]), reset=True)["lidar"].reshape(-1, 2)
    ranges = ranges_world.observe(np.array([0]), reset=True)["lidar"][0]
    hits = ranges < config.observation.lidar_max_range_m - 1e-3
    assert hits.sum() >= 3
    np.testing.assert_allclose(points[hits, 1], 1.0, atol=1e-4)
    mount = np.array([np.cos(heading), np.sin(heading)]) * FRONT_LIDAR_XY_YAW[0]
    np.testing.assert_allclose(np.linalg.norm(points - mount, axis=1), ranges, atol=1e-4)


def test_lidar_format_is_checked():
    with pytest.raises(ConfigError, match="lidar_format: must be one of"):
        from_dict(ScenarioConfig, {"observation": {"lidar_format": "polar"}})


def test_unseen_position_is_checked():
    with pytest.raises(ConfigError, match="unseen_position_m y: must be finite"):
        from_dict(ScenarioConfig, {"observation": {"unseen_position_m": [15.0, float("nan")]}})
    with pytest.raises(ConfigError, match="unseen_position_m: must be two numbers"):
        ObservationConfig(unseen_position_m=(1.0, 2.0, 3.0))


def test_single_env_follows_its_constructor_seed():
    config = scenario_config("circle_crossing", humans=3)
    first, second = (CoNavEnv(config, seed=7).reset()[0] for _ in range(2))
    for key in first:
        np.testing.assert_array_equal(first[key], second[key])
    other = CoNavEnv(config, seed=8).reset()[0]
    assert not np.array_equal(first["robot_node"], other["robot_node"])


def test_gymnasium_env_checker_and_vector_autoreset():
    from gymnasium.utils.env_checker import check_env

    check_env(CoNavEnv(scenario_config("circle_crossing", humans=3)), skip_render_check=True)
    env = CoNavVectorEnv(scenario_config("circle_crossing", humans=3), 4, seed=0)
    obs, _ = env.reset(seed=0)
    ended_any = False
    for _ in range(120):
        obs, reward, terminated, truncated, info = env.step(np.tile([[1.0, 0.0]], (4, 1)))
        assert env.observation_space.contains(obs)
        if np.any(terminated | truncated):
            ended_any = True
            assert "final_obs" in info and np.all(info["_final_obs"] == (terminated | truncated))
    assert ended_any


def test_actions_are_capped_and_checked():
    # No humans and a lenient contact distance, so the first step ends no episode.
    config = from_dict(ScenarioConfig, {"humans": 0, "reward": {"contact_distance_m": 10.0}})
    world = CoNavWorld(config, 2, seed=0)
    world.reset()
    world.step(np.array([[3.0, 4.0], [0.3, 0.0]]))
    np.testing.assert_allclose(np.linalg.norm(world.robot_velocity, axis=1), [1.0, 0.3])
    with pytest.raises(ValueError, match="actions"):
        world.step(np.array([[np.nan, 0.0], [0.0, 0.0]]))



def test_the_base_follows_its_command_first_order_and_acceleration_limited():
    tau, a_max, dt = BASE_VELOCITY_TIME_CONSTANT_S, BASE_MAX_ACCELERATION_MPS2, 0.25

    def euler(v, u, limit, h=1e-5):  # v' = clip((u - v) / tau, +-limit) per axis
        x = np.zeros_like(v)
        for _ in range(round(dt / h)):
            x, v = x + h * v, v + h * np.clip((u - v) / tau, -limit, limit)
        return x, v

    # Rows: saturating for part of the step, unsaturated, reversing, and (v0 -1, u 2) saturated all step.
    v0 = np.array([[1.0, -0.4], [0.0, 0.1], [0.5, 0.5], [-1.0, 0.0]])
    u = np.array([[0.0, 0.3], [0.9, 0.12], [-0.5, 0.5], [2.0, 0.0]])
    for limit in (None, a_max):
        displacement, velocity = base_response(v0, u, dt, tau, limit)
        x, v = euler(v0, u, np.inf if limit is None else limit)
        np.testing.assert_allclose(displacement, x, atol=2e-5)
        np.testing.assert_allclose(velocity, v, atol=2e-5)
    # Only the limit (tau = 0): a ramp at a_max, then the command; at 2 m/s^2 the ramp fills the step.
    displacement, velocity = base_response(np.array([[1.0, 0.0]]), np.zeros((1, 2)), dt, 0.0, 4.0)
    np.testing.assert_allclose(displacement, [[1.0 / (2 * 4.0), 0.0]])
    np.testing.assert_allclose(velocity, [[0.0, 0.0]])
    displacement, velocity = base_response(np.array([[1.0, 0.0]]), np.zeros((1, 2)), dt, 0.0, 2.0)
    np.testing.assert_allclose(displacement, [[0.1875, 0.0]])
    np.testing.assert_allclose(velocity, [[0.5, 0.0]])
    # From 1 m/s a stop command runs the plant's base on 0.08 m (first order alone: 0.05 m).
    assert 0.080 < base_response(np.array([[1.0, 0.0]]), np.zeros((1, 2)), dt, tau, a_max)[0][0, 0] < 0.086
    assert 0.049 < base_lag_s(dt, tau) < 0.051 and base_lag_s(dt, 0.0) == 0.0
    # Instantaneous: the command over the whole step, the same bits as before the option.
    command = np.array([[0.3, 0.7]])
    displacement, velocity = base_response(np.array([[1.0, 0.0]]), command, dt, 0.0)
    assert np.array_equal(displacement, dt * command) and velocity is command
    # The inverse: the command whose response moves the base a given displacement.
    target = np.array([[0.1, -0.05], [0.2, 0.0]])
    found = command_for_displacement(np.array([[1.0, 0.0], [0.3, 0.3]]), target, dt, tau, a_max, 2.0)
    np.testing.assert_allclose(base_response(np.array([[1.0, 0.0], [0.3, 0.3]]), found, dt, tau, a_max)[0], target, atol=1e-12)
    unreachable = command_for_displacement(np.array([[1.0, 0.0]]), np.array([[-0.5, 0.0]]), dt, tau, a_max, 2.0)
    np.testing.assert_allclose(unreachable, [[-2.0, 0.0]], atol=1e-12)
    # Unsaturated (small changes, or no limit): the first-order closed form.
    small = command_for_displacement(np.array([[0.5, 0.2]]), np.array([[0.13, 0.06]]), dt, tau, None, 2.0)
    np.testing.assert_allclose(base_response(np.array([[0.5, 0.2]]), small, dt, tau)[0], [[0.13, 0.06]], atol=1e-15)
    with pytest.raises(ValueError, match="displacement: must be finite"):
        command_for_displacement(np.zeros((1, 2)), np.array([[np.nan, 0.0]]), dt, tau, a_max, 2.0)

    # In the world: both episodes at 1 m/s, then told to stop.
    def stop_from_full_speed(base):
        config = dataclasses.replace(scenario_config("circle_crossing", humans=0, base=base),
                                     reward=from_dict(ScenarioConfig, {"reward": {"contact_distance_m": 10.0}}).reward)
        world = CoNavWorld(config, 2, seed=0)
        world.reset()
        for _ in range(12):  # reaches 1 m/s within a few time constants
            world.step(np.tile([[1.0, 0.0]], (2, 1)))
        before, velocity = world.robot_position.copy(), world.robot_velocity.copy()
        world.step(np.zeros((2, 2)))
        return world.robot_position - before, world.robot_velocity, velocity

    moved, end_velocity, velocity = stop_from_full_speed("plant")
    expected = base_response(velocity, np.zeros((2, 2)), dt, tau, a_max)
    np.testing.assert_allclose(moved, expected[0], rtol=1e-9)
    np.testing.assert_allclose(end_velocity, expected[1], atol=1e-12)
    assert np.all(moved[:, 0] > 0.07)
    assert np.array_equal(stop_from_full_speed("instant")[0], np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="robot.velocity_time_constant_s"):
        from_dict(ScenarioConfig, {"robot": {"velocity_time_constant_s": -0.1}})
    with pytest.raises(ConfigError, match="robot.max_acceleration_mps2"):
        from_dict(ScenarioConfig, {"robot": {"max_acceleration_mps2": 0.0}})
    with pytest.raises(ConfigError, match=r"base: must be one of \['instant', 'plant'\]"):
        scenario_config("circle_crossing", base="tank")
    plant = scenario_config("circle_crossing", base="plant").robot
    assert (plant.velocity_time_constant_s, plant.max_acceleration_mps2) == (tau, a_max)


def test_patient_follow_moves_the_plants_base_as_it_moves_the_instant_one():
    # Its command compensates the lag and the acceleration limit: over the step the handle moves
    # as the instantaneous base moves it, so the hands-handle offset after the step is the same.
    def displacements(base):
        config = dataclasses.replace(scenario_config("circle_crossing", humans=0, base=base),
                                     patient=from_dict(ScenarioConfig, {"patient": {"stop_rate_per_s": 0.0}}).patient)
        world = CoNavWorld(config, 16, seed=5)
        observation = world.reset()
        policy = make_policy("patient_follow", world)
        world.robot_velocity[:] = 0.3 * np.stack([np.cos(world.robot_heading), np.sin(world.robot_heading)], -1)
        world.patient_position += 0.05  # a patient 7 cm off the handle
        start = world.robot_position.copy()
        command = policy(observation)
        world.step(command)
        return world.robot_position - start, command

    (instant, instant_command), (lagging, lagging_command) = displacements("instant"), displacements("plant")
    assert np.all(np.linalg.norm(lagging_command, axis=1) <= 1.0)  # under the cap, so nothing was clipped
    np.testing.assert_allclose(lagging, instant, atol=1e-12)
    assert not np.allclose(lagging_command, instant_command)


def test_slow_episodes_cap_the_speed_per_episode():
    # A share of episodes runs under a per-episode cap drawn from slow_speed_mps; the rest (and every
    # episode at probability 0, with the default random streams) at max_speed_mps.
    def speeds(robot: dict, envs: int = 200) -> tuple[np.ndarray, np.ndarray]:
        config = from_dict(ScenarioConfig, {"humans": 0, "robot": robot, "reward": {"contact_distance_m": 10.0}})
        world = CoNavWorld(config, envs, seed=3)
        world.reset()
        world.step(np.tile([[3.0, 4.0]], (envs, 1)))
        first = np.linalg.norm(world.robot_velocity, axis=1)
        world.step(np.tile([[3.0, 4.0]], (envs, 1)))
        np.testing.assert_array_equal(np.linalg.norm(world.robot_velocity, axis=1), first)  # kept over the episode
        return first, world.robot_position

    capped, _ = speeds({"slow_episode_probability": 0.5, "slow_speed_mps": [0.4, 0.6]})
    slow = capped < 1.0 - 1e-9
    assert 0.35 < slow.mean() < 0.65
    assert np.all((capped[slow] >= 0.4) & (capped[slow] <= 0.6)) and np.all(capped[~slow] == 1.0)
    assert capped[slow].std() > 0.03  # drawn, not one value
    all_slow, _ = speeds({"slow_episode_probability": 1.0, "slow_speed_mps": [0.5, 0.5]})
    np.testing.assert_allclose(all_slow, 0.5)
    # Off (the default), the world draws exactly what it drew before the option existed (values
    # recorded with commit 50f0b48's code).
    world = CoNavWorld(from_dict(ScenarioConfig, {"humans": 3, "reward": {"contact_distance_m": 10.0}}), 4, seed=3)
    world.reset()
    for _ in range(3):
        world.step(np.tile([[0.6, 0.8]], (4, 1)))
    np.testing.assert_allclose(world.robot_position, [[-4.52221, -2.558274], [-3.299336, -3.620366],
                                                      [6.214015, -4.582151], [3.335893, 4.14062]], atol=1e-6)
    np.testing.assert_allclose(world.human_position[:, 0], [[-5.094976, 0.540292], [1.732849, -5.216152],
                                                            [5.148852, 0.641665], [-5.239619, 0.51597]], atol=1e-6)
    # A lower top speed needs no slow_speed_mps of its own while slow episodes are off.
    assert from_dict(ScenarioConfig, {"robot": {"max_speed_mps": 0.6}}).robot.max_speed_mps == 0.6
    with pytest.raises(ConfigError, match="slow_speed_mps"):
        from_dict(ScenarioConfig, {"robot": {"slow_episode_probability": 0.5, "slow_speed_mps": [0.8, 0.4]}})
    with pytest.raises(ConfigError, match="slow_episode_probability"):
        from_dict(ScenarioConfig, {"robot": {"slow_episode_probability": 1.5}})

def test_config_errors_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match="humans"):
        from_dict(ScenarioConfig, {"humans": -1})
    with pytest.raises(ConfigError, match="crowd.model"):
        from_dict(ScenarioConfig, {"crowd": {"model": "boids"}})
    with pytest.raises(ConfigError, match="free_form"):
        from_dict(ScenarioConfig, {"kind": "free_form"})
    with pytest.raises(ConfigError, match="scenario"):
        scenario_config("mall")
    bad = tmp_path / "bad.yaml"
    bad.write_text("kind: circle_crossing\nrobot: {radius_m: 9}\n")
    with pytest.raises(ConfigError, match="robot.radius_m"):
        scenario_config(str(bad))


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.yaml")))
def test_shipped_scenarios_load_and_run(path):
    config = load_yaml(ScenarioConfig, path)
    world = CoNavWorld(config, 2, seed=0)
    obs = world.reset()
    policy = make_policy("orca", world)
    for _ in range(5):
        obs, reward, *_ = world.step(policy(obs))
        assert np.all(np.isfinite(reward))
    assert world.steps.max() >= 1  # the episodes advanced (a reset puts a row back at 0)
    for key, value in obs.items():
        assert np.all(np.isfinite(value)), key
        assert world.single_observation_space[key].contains(value[0].astype(world.single_observation_space[key].dtype)), key


def test_social_force_crowd_in_the_world():
    config = from_dict(ScenarioConfig, {"kind": "hospital_corridor", "humans": 5, "crowd": {"model": "social_force", "react_to_robot": True}})
    trace = _run(config, 4, 0, 20)
    assert all(np.all(np.isfinite(r)) for r, _, _ in trace)


def _evaluate(tmp_path, name, *extra):
    from conav_drake.commands import evaluate

    parser = argparse.ArgumentParser()
    evaluate.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / f"{name}.json"
    args = parser.parse_args(["evaluate", "--engine", "fast", "--json", str(out), *extra])
    assert args.func(args) == 0
    return out.read_text()


def test_evaluate_command_json_and_reproducibility(tmp_path, capsys):
    argv = ["--policy", "straight", "--scenario", "circle_crossing", "--humans", "5", "--episodes", "40", "--seed", "7", "--batch", "16"]
    first, second = _evaluate(tmp_path, "a", *argv), _evaluate(tmp_path, "b", *argv)
    assert first == second
    summary = json.loads(first)
    assert summary["episodes"] == 40
    rates = [summary["metrics"][k] for k in ("success", "collision_dynamic", "collision_static", "contact_loss", "timeout")]
    assert sum(rates) == pytest.approx(1.0)
    assert "nav_time_s" in summary["metrics"]
    outcomes = summary["outcomes"]  # episode by episode, agreeing with the rates
    assert len(outcomes) == 40 and outcomes.count("success") == round(40 * summary["metrics"]["success"])
    assert "Success rate (%)" in capsys.readouterr().out


def test_evaluate_rejects_unknown_policy(tmp_path):
    with pytest.raises(ConfigError, match="policy"):
        _evaluate(tmp_path, "c", "--policy", "teleport", "--scenario", "circle_crossing", "--episodes", "2")


def test_evaluate_with_the_plants_base(tmp_path, capsys):
    argv = ["--policy", "straight", "--scenario", "circle_crossing", "--humans", "5", "--episodes", "16", "--seed", "7"]
    default = json.loads(_evaluate(tmp_path, "default", *argv))
    plant = json.loads(_evaluate(tmp_path, "plant", *argv, "--base", "plant"))
    assert plant["metrics"]["path_length_m"] != default["metrics"]["path_length_m"]
    assert (plant["base"], default["base"]) == ("plant", "instant")
    assert RobotConfig(velocity_time_constant_s=0.05).base_model == "custom"
    assert json.loads(_evaluate(tmp_path, "instant", *argv, "--base", "instant")) == default
    with pytest.raises(SystemExit):
        _evaluate(tmp_path, "bad", *argv, "--base", "tank")
    assert "argument --base: invalid choice: 'tank'" in capsys.readouterr().err
    from conav_drake.commands import evaluate

    parser = argparse.ArgumentParser()
    evaluate.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["evaluate", "--engine", "drake", *argv, "--base", "plant"])
    with pytest.raises(ConfigError, match="--base and --contact-loss apply to --engine fast only"):
        args.func(args)
    # The fast world's safety filter models the scenario's base, as the diagram's models the plant's.
    from conav_drake.control.safety_filter import SafetyFilterConfig

    assert SafetyFilterConfig.for_scenario(scenario_config("circle_crossing", base="plant")).base_lag_s == \
        BASE_VELOCITY_TIME_CONSTANT_S
    assert SafetyFilterConfig.for_scenario(scenario_config("circle_crossing")).base_lag_s == 0.0
    # The Drake engine's base is the plant: a scenario with the fast world's base model is refused.
    from conav_drake.diagram import CoNavDiagramConfig, episode_world

    lagging = tmp_path / "lagging.yaml"
    lagging.write_text("kind: circle_crossing\nrobot: {velocity_time_constant_s: 0.05}\n")
    with pytest.raises(ConfigError, match="robot.velocity_time_constant_s, robot.max_acceleration_mps2: the fast world's model"):
        episode_world(CoNavDiagramConfig(scenario=str(lagging), humans=0))


@pytest.mark.parametrize("model", ["orca", "social_force"])
def test_humans_avoid_the_robot_only_when_they_react(model):
    gaps = {}
    for react in (False, True):
        config = from_dict(ScenarioConfig, {"humans": 1, "crowd": {"model": model, "react_to_robot": react,
                                                                   "randomize_attributes": False, "goal_change_chance": 0.0}})
        world = CoNavWorld(config, 1, seed=0)
        world.reset()
        world.robot_position[:] = 0.0
        world.robot_goal[:] = [0.0, -5.0]  # the robot waits; its goal is elsewhere
        world.patient_position[:] = world.handle_position()
        world.human_position[0, 0] = [4.0, 0.05]
        world.human_goal[0, 0] = [-4.0, 0.05]
        closest = np.inf
        for _ in range(20):
            world.step(np.zeros((1, 2)))
            closest = min(closest, float(world.distances()["d_min"][0]))
            if world.steps[0] == 0:  # the episode ended (a collision) and was reset
                closest = min(closest, -1.0)
                break
        gaps[react] = closest
    assert gaps[False] < 0.0  # DS-RNN's default: the crowd walks through the robot
    assert gaps[True] > 0.0


def test_evaluate_at_the_drake_starts_and_behind_the_safety_layer(tmp_path):
    # --starts drake: episode k is the one-episode world seeded seed + k (the Drake engine's starts).
    from conav_drake.evaluate import run_episodes
    from conav_drake.world.reward import OUTCOME_NAMES

    argv = ["--policy", "straight", "--scenario", "circle_crossing", "--humans", "0", "--episodes", "6", "--seed", "3",
            "--starts", "drake"]
    alone = json.loads(_evaluate(tmp_path, "alone", *argv))
    scenario = scenario_config("circle_crossing", humans=0)
    expected = []
    for k in range(6):
        world = CoNavWorld(scenario, 1, seed=3 + k)
        expected.append(OUTCOME_NAMES[run_episodes(world, make_policy("straight", world), 1)["outcome"][0]])
    assert alone["outcomes"] == expected and alone["batch"] == 1 and alone["starts"] == "drake"
    pooled = json.loads(_evaluate(tmp_path, "pooled", *argv, "--workers", "2"))  # episodes in two processes
    assert pooled["outcomes"] == alone["outcomes"] and pooled["metrics"] == alone["metrics"]
    with pytest.raises(ConfigError, match="--workers: the fast engine runs its batch in one process"):
        _evaluate(tmp_path, "batch", *argv[:-2], "--workers", "2")
    # The straight policy jumps to 1 m/s and loses the patient; the layer keeps contact.
    assert "contact_loss" in alone["outcomes"]
    # The starts are episode_world's (the Drake engine's) also where furniture takes random draws.
    from conav_drake.diagram import CoNavDiagramConfig, episode_world

    class FirstObservation:
        def __init__(self, policy):
            self.policy, self.first = policy, None

        def __call__(self, observation):
            self.first = observation["robot_node"][0, :2] if self.first is None else self.first
            return self.policy(observation)

        def reset(self, done):
            self.policy.reset(done)

    ward = scenario_config("ward_crossing", humans=2, crowd_reacts=True)
    for seed in (4, 5):
        drake = episode_world(CoNavDiagramConfig(scenario="ward_crossing", humans=2, seed=seed, policy="straight"))
        world = CoNavWorld(ward, 1, seed=seed)
        recorder = FirstObservation(make_policy("straight", world))
        run_episodes(world, recorder, 1, seed=seed)
        np.testing.assert_allclose(recorder.first, drake.robot_position[0], atol=1e-5)  # the node is float32
    layered = json.loads(_evaluate(tmp_path, "layer", *argv, "--safety-layer"))
    assert layered["safety_layer"] and "contact_loss" not in layered["outcomes"]
    with pytest.raises(ConfigError, match="--engine fast only"):
        _evaluate(tmp_path, "drake", *argv[:-2], "--engine", "drake", "--safety-layer")


def test_episodes_can_go_on_after_a_contact_loss_for_the_papers_counting(tmp_path, capsys):
    from conav_drake.evaluate import run_episodes, summarize
    from conav_drake.world.reward import CONTACT_LOSS, SUCCESS

    # `straight` jumps to 1 m/s, so the coupled patient falls behind in about half the episodes
    # (docs/world.md); in the empty hall nothing else can go wrong.
    records = {}
    for ends in (True, False):
        scenario = scenario_config("circle_crossing", humans=0, contact_loss_ends_episode=ends)
        world = CoNavWorld(scenario, 8, seed=3)
        records[ends] = run_episodes(world, make_policy("straight", world), 24)
    ended, going_on = records[True], records[False]
    assert np.any(ended["outcome"] == CONTACT_LOSS)
    lost = going_on["contact_lost"] > 0
    assert 0 < lost.sum() < 24 and not np.any(going_on["outcome"] == CONTACT_LOSS)
    assert np.all(going_on["outcome"] == SUCCESS)  # the lost patients' robots reach the goal too

    # Our counting is the same either way; the paper's needs the episodes that went on.
    ours, papers = summarize(ended)["metrics"], summarize(going_on)["metrics"]
    assert np.isnan(ours["success_paper_counting"])
    assert papers["success_paper_counting"] == 1.0
    assert papers["contact_loss"] == pytest.approx(lost.mean())
    assert papers["success"] == pytest.approx(1.0 - lost.mean())

    argv = ["--policy", "straight", "--scenario", "circle_crossing", "--humans", "0", "--episodes", "24", "--seed", "3",
            "--batch", "8"]
    summary = json.loads(_evaluate(tmp_path, "going_on", *argv, "--contact-loss", "continues"))
    assert summary["contact_loss_counting"] == "continues" and summary["metrics"]["success_paper_counting"] == 1.0
    assert summary["outcomes"].count("contact_loss") == lost.sum()  # episode by episode in our counting
    assert "Success, paper's counting (%)" in capsys.readouterr().out
    assert json.loads(_evaluate(tmp_path, "ended", *argv))["contact_loss_counting"] == "ends"
    assert "paper's counting" not in capsys.readouterr().out  # not measurable when a loss ends the episode
    going_on_yaml = tmp_path / "going_on.yaml"  # a scenario's own setting holds unless the flag is given
    going_on_yaml.write_text("kind: circle_crossing\nreward: {contact_loss_ends_episode: false}\n")
    argv[argv.index("circle_crossing")] = str(going_on_yaml)
    from_yaml = json.loads(_evaluate(tmp_path, "from_yaml", *argv))
    assert from_yaml["contact_loss_counting"] == "continues" and from_yaml["metrics"] == summary["metrics"]
    assert json.loads(_evaluate(tmp_path, "flag", *argv, "--contact-loss", "ends"))["contact_loss_counting"] == "ends"
    # The diagram's episodes end at a contact loss: such a scenario is refused there.
    from conav_drake.diagram import CoNavDiagramConfig, episode_world

    with pytest.raises(ConfigError, match="reward.contact_loss_ends_episode: false is the fast world's evaluation"):
        episode_world(CoNavDiagramConfig(scenario=str(going_on_yaml), humans=0))
    from conav_drake.commands import evaluate

    parser = argparse.ArgumentParser()
    evaluate.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["evaluate", "--engine", "drake", *argv[:-2], "--contact-loss", "continues"])
    with pytest.raises(ConfigError, match="--base and --contact-loss apply to --engine fast only"):
        args.func(args)


def test_both_countings_from_episode_records():
    from conav_drake.evaluate import summarize
    from conav_drake.world.reward import COLLISION_DYNAMIC, CONTACT_LOSS, SUCCESS, TIMEOUT

    outcome = np.array([SUCCESS, SUCCESS, COLLISION_DYNAMIC, TIMEOUT])
    nan = np.full(4, np.nan)
    records = {"outcome": outcome, "nav_time_s": np.array([10.0, 12.0, np.nan, np.nan]), "path_length_m": nan,
               "min_human_distance_m": nan, "intimate_share": nan, "mean_jerk_mps3": nan}
    went_on = summarize({**records, "contact_lost": np.array([1.0, 0.0, 1.0, 0.0])})["metrics"]
    assert (went_on["success"], went_on["contact_loss"], went_on["collision_dynamic"], went_on["timeout"]) == \
        (0.25, 0.5, 0.0, 0.25)
    assert went_on["success_paper_counting"] == 0.5 and went_on["nav_time_s"] == 12.0  # over our successes
    # Records without `contact_lost` (the Drake engine's): the outcomes as they are.
    drake = summarize(records)["metrics"]
    assert (drake["success"], drake["success_paper_counting"], drake["contact_loss"]) == (0.5, 0.5, 0.0)
    ended = summarize({**records, "outcome": np.array([SUCCESS, CONTACT_LOSS, COLLISION_DYNAMIC, TIMEOUT])})["metrics"]
    assert ended["success"] == 0.25 and np.isnan(ended["success_paper_counting"])


def test_a_contact_loss_counts_only_where_the_outcome_says_so():
    from conav_drake.evaluate import run_episodes
    from conav_drake.world.reward import CONTACT_LOSS, loses_contact

    # Eq. 6's order: a collision in the same step comes first.
    reward = RewardConfig()
    assert list(loses_contact(reward, np.array([-0.1, 0.1, 0.1]), np.array([0.3, 0.3, 0.2]))) == [False, True, False]
    # A step that is both (a human on the robot, the hands 1 m off the handle): the collision.
    from conav_drake.world.reward import COLLISION_DYNAMIC

    scenario = scenario_config("circle_crossing", humans=10, crowd_reacts=False)
    world = CoNavWorld(scenario, 2, seed=0)
    world.reset()
    world.human_position[0, 0] = world.robot_position[0]
    world.patient_position[0] = world.handle_position()[0] + np.array([1.0, 0.0])
    _, _, _, _, info = world.step(np.zeros((2, 2)))
    assert info["outcome"][0] == COLLISION_DYNAMIC and info["contact_lost"][0] == 0.0
    # Humans who walk through the robot: the record agrees with the outcome over many episodes.
    world = CoNavWorld(scenario, 16, seed=0)
    records = run_episodes(world, make_policy("straight", world), 96)
    assert np.array_equal(records["contact_lost"] > 0, records["outcome"] == CONTACT_LOSS)


def test_a_one_step_episode_has_no_mean_jerk():
    """Eq. 7's patient loses contact at once in most episodes: no jerk term, NaN (not 0, which
    would pull the mean down), as the Drake engine records it."""
    world = CoNavWorld(scenario_config("circle_crossing", humans=2, patient_model="paper"), 16, seed=3)
    world.reset(seed=3)
    steps, jerks = [], []
    for _ in range(6):
        _, _, terminated, truncated, info = world.step(np.tile([[0.8, 0.0]], (16, 1)))
        ended = terminated | truncated
        steps += list(info["steps"][ended])
        jerks += list(info["mean_jerk_mps3"][ended])
    steps, jerks = np.array(steps), np.array(jerks)
    assert (steps == 1).any() and (steps >= 3).any()
    assert np.isnan(jerks[steps == 1]).all()
    assert np.isfinite(jerks[steps >= 2]).all()

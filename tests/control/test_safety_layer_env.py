"""Training with the safety layer in the loop: SafetyLayerEnv and `conav train --filter --stop`."""

import json

import numpy as np
import pytest

from conav_drake.cli import main
from conav_drake.control.safety_filter import SafetyFilterConfig
from conav_drake.control.safety_stop import stop_before_contact_loss
from conav_drake.control.world_adapter import EKF_POSITION_AGE_S, EKF_TICK_GAIN, SafetyLayerEnv
from conav_drake.world.config import scenario_config
from conav_drake.world.envs import CoNavVectorEnv


def make_env(**layers):
    return SafetyLayerEnv(CoNavVectorEnv(scenario_config("circle_crossing", humans=5), 8, seed=3), **layers)


def test_the_world_executes_the_filtered_command():
    env = make_env(filter_config=SafetyFilterConfig())
    env.reset(seed=3)
    raw = np.tile([3.0, 0.0], (env.num_envs, 1))  # three times the speed limit
    _, _, terminated, truncated, info = env.step(raw)
    safe = info["safe_action"]
    assert np.all(np.linalg.norm(safe, axis=-1) <= 1.0 + 1e-4)
    running = ~(terminated | truncated)
    np.testing.assert_allclose(env.world.robot_velocity[running], safe[running])


def test_the_stop_holds_the_base_and_clears_on_episode_end():
    env = make_env(stop_config=stop_before_contact_loss())
    env.reset(seed=3)
    # The patient 0.22 m from the handle: past the 0.20 m stop, not yet the 0.25 m contact loss.
    env.world.patient_position[:] = env.world.handle_position() + [0.0, 0.22]
    _, _, terminated, truncated, info = env.step(np.tile([0.5, 0.0], (env.num_envs, 1)))
    assert np.all(info["safe_action"] == 0.0)
    assert env.stop_layer.stop.stopped[~(terminated | truncated)].all()
    env.stop_layer.reset(np.ones(env.num_envs, dtype=bool))
    assert not env.stop_layer.stop.stopped.any()


def test_needs_a_layer_and_a_reset():
    with pytest.raises(ValueError, match="filter_config, a stop_config or both"):
        make_env()
    with pytest.raises(RuntimeError, match="reset"):
        make_env(stop_config=stop_before_contact_loss()).step(np.zeros((8, 2)))


def test_train_cli_with_filter_and_stop_records_them(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--model", "v1", "--humans", "3", "--steps", "64", "--num-envs", "2", "--filter", "--stop",
                 "--out", str(out), "--no-progress"]) == 0
    from conav_drake.policy.checkpoint import read_metadata

    training = read_metadata(out / "policy.safetensors")["training"]
    command = training["command"]
    assert "--filter" in command and "--stop" in command
    assert json.dumps(command)
    # What the filter does beyond its defaults is part of the run's settings, so --resume checks it.
    assert training["safety_layer"] == {"filter": True, "stop": True, "gait_velocity_gain": EKF_TICK_GAIN,
                                        "patient_position_age_s": EKF_POSITION_AGE_S, "base_lag_s": 0.0}

"""Training with the safety layer in the loop: SafetyLayerEnv and `conav train --filter --stop`."""

import json

import numpy as np
import pytest

from conav_drake.cli import main
from conav_drake.config import ConfigError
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
                                        "patient_position_age_s": EKF_POSITION_AGE_S, "base_lag_s": 0.0,
                                        "layered_share": 1.0}


def test_a_layered_share_filters_its_rows_only():
    env = make_env(filter_config=SafetyFilterConfig(), layered_share=0.25)  # rows 0 and 1 of 8
    assert env.layered_rows.tolist() == [True] * 2 + [False] * 6
    env.reset(seed=3)
    raw = np.tile([3.0, 0.0], (env.num_envs, 1))
    safe = env.step(raw)[4]["safe_action"]
    assert np.all(np.linalg.norm(safe[:2], axis=-1) <= 1.0 + 1e-4)
    np.testing.assert_array_equal(safe[2:], raw[2:])  # the world caps these itself
    assert env.filter_layer.calls == 2  # the filter solved the layered rows alone
    everywhere = make_env(filter_config=SafetyFilterConfig())  # the same rows, layered with all
    everywhere.reset(seed=3)
    np.testing.assert_array_equal(everywhere.step(raw)[4]["safe_action"][:2], safe[:2])
    stop_only = make_env(stop_config=stop_before_contact_loss(), layered_share=0.5)
    stop_only.reset(seed=3)
    stop_only.world.patient_position[:] = stop_only.world.handle_position() + [0.0, 0.22]  # past the stop
    held = stop_only.step(np.tile([0.5, 0.0], (8, 1)))[4]["safe_action"]
    assert np.all(held[:4] == 0.0) and np.all(held[4:] == [0.5, 0.0])
    with pytest.raises(ConfigError, match="layered_share"):
        make_env(filter_config=SafetyFilterConfig(), layered_share=1.5)
    with pytest.raises(ConfigError, match=r"layered_share: 0.05 of 8 environments puts the layer in front of none"):
        make_env(filter_config=SafetyFilterConfig(), layered_share=0.05)


def test_train_cli_records_a_layer_share_and_refuses_it_alone(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--model", "v1", "--humans", "3", "--steps", "64", "--num-envs", "2", "--filter",
                 "--layer-share", "0.5", "--out", str(out), "--no-progress"]) == 0
    from conav_drake.policy.checkpoint import read_metadata

    assert read_metadata(out / "policy.safetensors")["training"]["safety_layer"]["layered_share"] == 0.5
    capsys.readouterr()
    for flags, message in ((["--layer-share", "0.5"], "--layer-share: applies to --filter and --stop only"),
                           (["--filter", "--layer-share", "2"], "--layer-share: must be in [0.0, 1.0], got 2.0"),
                           (["--filter", "--layer-share", "0.1"], "--layer-share: 0.1 of 2 environments")):
        assert main(["train", "--model", "v1", "--steps", "64", "--num-envs", "2", *flags,
                     "--out", str(tmp_path / "x")]) != 0
        assert message in capsys.readouterr().err
    # The share is part of the run's settings, so a resume cannot change it.
    argv = ["train", "--model", "v1", "--humans", "3", "--steps", "64", "--num-envs", "2", "--filter",
            "--out", str(out), "--no-progress", "--resume"]
    assert main(argv) == 2
    assert "started with safety_layer.layered_share = 0.5, not 1.0" in capsys.readouterr().err

import pytest
import torch
from test_network import BATCH, HUMANS, make_obs

from conav_drake.policy.checkpoint import (
    CheckpointError,
    load_policy,
    load_weights_into,
    read_metadata,
    save_policy,
    warm_start,
)
from conav_drake.policy.network import CoNavNetwork, NetworkConfig


def test_round_trip(tmp_path):
    torch.manual_seed(0)
    network = CoNavNetwork(NetworkConfig(variant="v2"))
    path = tmp_path / "p.safetensors"
    save_policy(path, network, observation={"max_humans": 10}, training={"steps": 123})
    assert path.stat().st_mode & 0o777 == 0o644  # readable by others, like the shipped models
    loaded, metadata = load_policy(path)
    assert loaded.config == network.config
    assert metadata["observation"] == {"max_humans": 10} and metadata["training"]["steps"] == 123
    for (name, a), (_, b) in zip(network.state_dict().items(), loaded.state_dict().items()):
        torch.testing.assert_close(a, b, msg=name)


def test_mismatched_architecture(tmp_path):
    path = tmp_path / "v1.safetensors"
    save_policy(path, CoNavNetwork(NetworkConfig(variant="v1")))
    with pytest.raises(CheckpointError, match="architecture mismatch.*variant"):
        load_policy(path, expected=NetworkConfig(variant="v2"))
    with pytest.raises(CheckpointError, match="architecture mismatch.*edge_rnn_size"):
        load_weights_into(CoNavNetwork(NetworkConfig(variant="v1", edge_rnn_size=64)), path)


def test_corrupt_and_foreign_files(tmp_path):
    good = tmp_path / "good.safetensors"
    save_policy(good, CoNavNetwork(NetworkConfig(variant="dsrnn")))
    data = good.read_bytes()
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated.safetensors"):
        load_policy(truncated)
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"\x00" * 64)
    with pytest.raises(CheckpointError, match="not a readable safetensors file"):
        read_metadata(garbage)
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_policy(tmp_path / "missing.safetensors")
    from safetensors.torch import save_file

    foreign = tmp_path / "foreign.safetensors"
    save_file({"x": torch.zeros(2)}, str(foreign))
    with pytest.raises(CheckpointError, match="not a conav-drake policy checkpoint"):
        load_policy(foreign)


def test_a_policy_runs_with_the_observation_it_was_trained_on(tmp_path):
    # What the network reads (lidar format, goal input) comes from its checkpoint, whatever the
    # scenario file says; the rest of the scenario is the caller's.
    import dataclasses

    from conav_drake.config import ConfigError, to_dict
    from conav_drake.policy.runner import load_any_policy, scenario_for_policy, scenario_for_variant
    from conav_drake.world.config import scenario_config
    from conav_drake.world.world import CoNavWorld

    ward = scenario_config("ward_crossing")
    trained = dataclasses.replace(ward, observation=dataclasses.replace(ward.observation, lidar_format="ranges", goal_input="waypoint",
                                                                                   goal_offset=True, patient_offset=True))
    path = tmp_path / "v2.safetensors"
    save_policy(path, CoNavNetwork(NetworkConfig(variant="v2", patient_offset=True)), observation=to_dict(trained))
    evaluated = scenario_for_policy(dataclasses.replace(ward, humans=10), str(path))
    assert evaluated.humans == 10
    observed = evaluated.observation
    assert (observed.lidar, observed.lidar_format, observed.goal_input, observed.goal_offset, observed.patient_offset) == (
        True, "ranges", "waypoint", True, True)
    # A world without the offset cannot feed that network.
    with pytest.raises(ConfigError, match="patient offset"):
        load_any_policy(str(path), CoNavWorld(scenario_for_variant(ward, "v2"), 1, seed=0))
    assert scenario_for_policy(ward, "orca") is ward


def test_the_sampling_policy_draws_around_the_mean():
    # The sampled action is the mean plus exp(log_std) noise, seeded, and needs no gradients.
    import numpy as np

    from conav_drake.policy.runner import load_any_policy, scenario_for_policy
    from conav_drake.world.config import scenario_config
    from conav_drake.world.world import CoNavWorld

    world = CoNavWorld(scenario_for_policy(scenario_config("circle_crossing", humans=5), "v1"), 64, seed=0)
    observation = world.reset()
    mean = load_any_policy("v1", world)(observation)
    sampled = load_any_policy("v1", world, deterministic=False)(observation)
    again = load_any_policy("v1", world, deterministic=False)(observation)
    np.testing.assert_array_equal(sampled, again)
    noise = sampled - mean
    assert 0.1 < noise.std() < 0.3  # the shipped V1's std is about 0.2 m/s per axis
    assert abs(noise.mean()) < 0.1


def _saved(tmp_path, name, **config):
    torch.manual_seed(1)
    network = CoNavNetwork(NetworkConfig(**config))
    path = tmp_path / f"{name}.safetensors"
    save_policy(path, network, training={"steps": 7})
    return network, path


def test_warm_start_gives_new_inputs_zero_weights_and_keeps_the_function(tmp_path):
    source, path = _saved(tmp_path, "v1", variant="v1")
    torch.manual_seed(2)
    network = CoNavNetwork(NetworkConfig(variant="v1", patient_offset=True, patient_path="attention_and_node"))
    fresh = {name: t.clone() for name, t in network.state_dict().items()}
    report = warm_start(network, path)
    assert report["widened"] == ["patient_edge.embed.0.weight", "node.weight_ih"]
    assert set(report["new"]) == {"patient_embed.0.weight", "patient_embed.0.bias"}
    assert report["dropped"] == [] and report["training"] == {"steps": 7}
    state = network.state_dict()
    for name in report["copied"]:
        torch.testing.assert_close(state[name], source.state_dict()[name], msg=name)
    for name in report["new"]:
        torch.testing.assert_close(state[name], fresh[name], msg=name)
    # The offset and the patient block start out ignored: the warm network acts as its source.
    plain = make_obs(torch.Generator().manual_seed(3))
    with_offset = dict(plain, patient_offset=torch.randn(BATCH, 2, generator=torch.Generator().manual_seed(4)))
    hidden = network.initial_hidden(BATCH, HUMANS)
    torch.testing.assert_close(network(with_offset, hidden).mean, source(plain, source.initial_hidden(BATCH, HUMANS)).mean)
    with_offset["patient_offset"] += 0.3
    torch.testing.assert_close(network(with_offset, hidden).mean, source(plain, source.initial_hidden(BATCH, HUMANS)).mean)


def test_warm_start_v2_from_v1_adds_the_lidar_edge(tmp_path):
    source, path = _saved(tmp_path, "v1", variant="v1", patient_offset=True)
    network = CoNavNetwork(NetworkConfig(variant="v2", patient_offset=True, lidar_beams=182))
    report = warm_start(network, path)
    assert report["widened"] == ["node.weight_ih"]
    assert all(name.startswith(("lidar_edge.", "lidar_embed.")) for name in report["new"])
    node = network.state_dict()["node.weight_ih"]
    width = network.config.node_embedding_size
    torch.testing.assert_close(node[:, : 2 * width], source.state_dict()["node.weight_ih"])
    assert torch.count_nonzero(node[:, 2 * width:]) == 0


def test_warm_start_refuses_what_does_not_fit(tmp_path):
    _, path = _saved(tmp_path, "v1_patient_node", variant="v1", patient_path="attention_and_node")
    # Same shape, but RNN_n's third block is the lidar here and the patient edge there.
    with pytest.raises(CheckpointError, match=r"node.weight_ih \(inputs \['attention', 'robot_node', 'patient'\]"):
        warm_start(CoNavNetwork(NetworkConfig(variant="v2")), path)
    _, path = _saved(tmp_path, "small", variant="v1", edge_rnn_size=64)
    with pytest.raises(CheckpointError, match=r"spatial_edge.rnn.weight_ih.*'edge_rnn_size': \(64, 192\)"):
        warm_start(CoNavNetwork(NetworkConfig(variant="v1")), path)
    (tmp_path / "junk.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable safetensors file"):
        warm_start(CoNavNetwork(NetworkConfig(variant="v1")), tmp_path / "junk.safetensors")


def test_weights_that_do_not_fit_or_are_not_finite_are_named(tmp_path):
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    good = tmp_path / "good.safetensors"
    save_policy(good, CoNavNetwork(NetworkConfig(variant="dsrnn")))
    with safe_open(str(good), framework="pt") as handle:
        metadata = handle.metadata()  # the good file's architecture, with other tensors below
    state = load_file(str(good))
    name = next(iter(state))

    def saved(path_name, tensors):
        path = tmp_path / path_name
        save_file(tensors, str(path), metadata=metadata)
        return path

    missing = saved("missing.safetensors", {k: v for k, v in state.items() if k != name})
    with pytest.raises(CheckpointError, match=rf"do not fit the dsrnn architecture: missing: {name}$"):
        load_policy(missing)
    misshapen = saved("misshapen.safetensors", {**state, name: torch.zeros(3)})
    with pytest.raises(CheckpointError, match=rf"misshapen: {name} \(3,\) \(expected"):
        load_policy(misshapen)
    nan = saved("nan.safetensors", {**state, name: torch.full_like(state[name], float("nan"))})
    with pytest.raises(CheckpointError, match=rf"do not fit the dsrnn architecture: non-finite \(NaN or inf\): {name}$"):
        load_policy(nan)

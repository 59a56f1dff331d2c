import pytest
import torch

from conav_drake.config import ConfigError
from conav_drake.policy.network import (
    CoNavNetwork,
    NetworkConfig,
    count_parameters,
    parameter_breakdown,
    reset_hidden,
)

BATCH, HUMANS = 4, 6


def make_obs(generator: torch.Generator, lidar_beams: int = 91, batch: int = BATCH, humans: int = HUMANS):
    return {
        "spatial_edges": torch.randn(batch, humans, 2, generator=generator),
        "visible_mask": torch.rand(batch, humans, generator=generator) > 0.3,
        "robot_node": torch.randn(batch, 9, generator=generator),
        "robot_temporal_edge": torch.randn(batch, 4, generator=generator),
        "patient_velocity": torch.randn(batch, 2, generator=generator),
        "lidar": torch.rand(batch, lidar_beams, generator=generator) * 10,
    }


@pytest.fixture(params=["dsrnn", "v1", "v2"])
def network(request):
    torch.manual_seed(0)
    return CoNavNetwork(NetworkConfig(variant=request.param))


def test_shapes(network):
    obs = make_obs(torch.Generator().manual_seed(1))
    out = network(obs, network.initial_hidden(BATCH, HUMANS))
    assert out.mean.shape == (BATCH, 2)
    assert out.value.shape == (BATCH,)
    extra = {"dsrnn": 0, "v1": 1, "v2": 2}[network.config.variant]
    assert out.attention.shape == (BATCH, HUMANS + extra)
    assert out.hidden["spatial"].shape == (BATCH, HUMANS, network.config.edge_rnn_size)
    assert set(out.hidden) == set(network.initial_hidden(1, 1))


def test_attention_weights_sum_to_one_and_ignore_masked(network):
    obs = make_obs(torch.Generator().manual_seed(2))
    obs["visible_mask"][0] = False  # nobody in view in episode 0
    out = network(obs, network.initial_hidden(BATCH, HUMANS))
    sums = out.attention.sum(dim=1)
    if network.config.variant == "dsrnn":
        assert sums[0] == 0  # nothing to attend to
        torch.testing.assert_close(sums[1:], torch.ones(BATCH - 1))
    else:
        torch.testing.assert_close(sums, torch.ones(BATCH))
    assert torch.all(out.attention[:, :HUMANS][~obs["visible_mask"]] == 0)
    assert torch.all(torch.isfinite(out.mean))


def test_attention_is_eq3_scaled_by_the_square_root_of_the_attended_count(network):
    obs = make_obs(torch.Generator().manual_seed(6))
    with torch.no_grad():
        network.query.weight.mul_(30.0)  # scores of a trained size: at initialisation they are ~0
    out = network(obs, network.initial_hidden(BATCH, HUMANS))
    h = out.hidden  # each edge's output s at this step
    values = [h["spatial"]] + [h[name][:, None] for name in network.edge_names if name != "robot"]
    v = torch.cat(values, dim=1)
    extra = v.shape[1] - HUMANS  # the patient (and the lidar) are always attended
    mask = torch.cat([obs["visible_mask"], torch.ones(BATCH, extra, dtype=torch.bool)], dim=1)
    with torch.no_grad():
        raw = torch.einsum("bmk,bk->bm", network.query(v), network.key(h["robot"]))
    for b in range(BATCH):
        attended = mask[b]
        n_plus_one = int(attended.sum())
        if n_plus_one == 0:
            continue
        expected = torch.zeros(v.shape[1])
        expected[attended] = torch.softmax(raw[b, attended] / n_plus_one**0.5, dim=0)
        torch.testing.assert_close(out.attention[b], expected)
        if n_plus_one > 1:  # the scale matters: unscaled scores give other weights
            unscaled = torch.softmax(raw[b, attended], dim=0)
            assert (unscaled - expected[attended]).abs().max() > 1e-3


def test_unseen_human_does_not_change_output_now_or_later(network):
    obs = make_obs(torch.Generator().manual_seed(3))
    obs["visible_mask"][:, 2] = False
    moved = {k: v.clone() for k, v in obs.items()}
    moved["spatial_edges"][:, 2] += 5.0  # the unseen human walks elsewhere
    h1 = network.initial_hidden(BATCH, HUMANS)
    a, b = network(obs, h1), network(moved, h1)
    torch.testing.assert_close(a.mean, b.mean)
    torch.testing.assert_close(a.value, b.value)
    # Next step: the human becomes visible at the same place in both; histories must match.
    for o in (obs, moved):
        o["visible_mask"][:, 2] = True
        o["spatial_edges"][:, 2] = 1.0
    torch.testing.assert_close(network(obs, a.hidden).mean, network(moved, b.hidden).mean)


def test_variable_number_of_humans_padding_is_inert(network):
    gen = torch.Generator().manual_seed(4)
    obs = make_obs(gen, humans=3)
    padded = {k: v.clone() for k, v in obs.items()}
    padded["spatial_edges"] = torch.cat([obs["spatial_edges"], torch.randn(BATCH, 5, 2, generator=gen)], 1)
    padded["visible_mask"] = torch.cat([obs["visible_mask"], torch.zeros(BATCH, 5, dtype=torch.bool)], 1)
    a = network(obs, network.initial_hidden(BATCH, 3))
    b = network(padded, network.initial_hidden(BATCH, 8))
    torch.testing.assert_close(a.mean, b.mean)


def test_parameter_counts_are_stable_and_near_the_paper():
    counts = {v: count_parameters(CoNavNetwork(NetworkConfig(variant=v))) for v in ("dsrnn", "v1", "v2")}
    assert counts == {"dsrnn": 471_685, "v1": 620_485, "v2": 811_909}
    assert abs(counts["v1"] - 613_294) / 613_294 < 0.02  # paper, Sec. 4.2.1
    # Paper, Sec. 4.2.2 / Fig. 5: V2's lidar edge joins the attention only (lidar_path "attention",
    # 774,981, within 2 %); our default also feeds it to the node RNN ("attention_and_node", +37k,
    # docs/policy.md, session 3), and the shipped V2's waypoint inputs add more (817,861).
    assert abs(counts["v2"] - 766_617) / 766_617 < 0.07
    paper_path = count_parameters(CoNavNetwork(NetworkConfig(variant="v2", lidar_path="attention")))
    assert abs(paper_path - 766_617) / 766_617 < 0.02
    assert parameter_breakdown(CoNavNetwork(NetworkConfig(variant="v1")))["total"] == counts["v1"]


def test_lidar_path_feeds_the_node_only_when_asked():
    gen = torch.Generator().manual_seed(5)
    for path in ("attention", "attention_and_node"):
        torch.manual_seed(0)
        network = CoNavNetwork(NetworkConfig(variant="v2", lidar_path=path))
        assert hasattr(network, "lidar_embed") == (path == "attention_and_node")
        obs = make_obs(gen)
        out = network(obs, network.initial_hidden(BATCH, HUMANS))
        assert out.mean.shape == (BATCH, 2)
    with pytest.raises(ConfigError, match="lidar_path: must be one of"):
        NetworkConfig(variant="v2", lidar_path="node")


@pytest.mark.parametrize("variant", ["v1", "v2"])
def test_patient_path_feeds_the_patient_edge_to_the_node_only_when_asked(variant):
    gen = torch.Generator().manual_seed(7)
    torch.manual_seed(0)
    paper = CoNavNetwork(NetworkConfig(variant=variant, patient_offset=True))
    torch.manual_seed(0)
    network = CoNavNetwork(NetworkConfig(variant=variant, patient_offset=True, patient_path="attention_and_node"))
    assert not hasattr(paper, "patient_embed") and hasattr(network, "patient_embed")
    # The embedding (H -> E, with bias) and RNN_n's wider input (E more columns in its 3 gates).
    c = network.config
    extra = c.edge_rnn_size * c.node_embedding_size + c.node_embedding_size + 3 * c.node_rnn_size * c.node_embedding_size
    assert count_parameters(network) - count_parameters(paper) == extra
    obs = make_obs(gen)
    obs["patient_offset"] = torch.zeros(BATCH, 2)
    hidden = network.initial_hidden(BATCH, HUMANS)
    # With the attention's weight on the patient forced to zero, the offset still reaches the action.
    with torch.no_grad():
        network.key.weight.zero_()
        network.query.weight.zero_()
    obs["visible_mask"] = torch.ones_like(obs["visible_mask"])
    still = network(obs, hidden)
    obs["patient_offset"] = torch.full((BATCH, 2), 0.2)
    moved = network(obs, hidden)
    assert torch.allclose(moved.attention, still.attention)
    assert not torch.allclose(moved.mean, still.mean)
    with pytest.raises(ConfigError, match="patient_path: must be one of"):
        NetworkConfig(variant=variant, patient_path="node")
    with pytest.raises(ConfigError, match="patient_path: variant 'dsrnn' has no patient edge"):
        NetworkConfig(variant="dsrnn", patient_path="attention_and_node")


@pytest.mark.parametrize("variant", ["v1", "v2"])
def test_the_patient_offset_joins_the_patient_edges_input(variant):
    gen = torch.Generator().manual_seed(6)
    torch.manual_seed(0)
    plain = CoNavNetwork(NetworkConfig(variant=variant))
    network = CoNavNetwork(NetworkConfig(variant=variant, patient_offset=True))
    # Two more inputs of RNN_p's embedding, nothing else.
    assert count_parameters(network) - count_parameters(plain) == 2 * network.config.edge_embedding_size
    assert network.config.observation_keys == plain.config.observation_keys + ("patient_offset",)
    obs = make_obs(gen)
    obs["patient_offset"] = torch.zeros(BATCH, 2)
    hidden = network.initial_hidden(BATCH, HUMANS)
    still = network(obs, hidden).mean
    obs["patient_offset"] = torch.full((BATCH, 2), 0.2)
    assert not torch.allclose(network(obs, hidden).mean, still)  # the offset reaches the action
    with pytest.raises(ConfigError, match="patient_offset: variant 'dsrnn' has no patient edge"):
        NetworkConfig(variant="dsrnn", patient_offset=True)


def test_reset_hidden_zeroes_only_finished_episodes(network):
    hidden = {k: torch.ones_like(v) for k, v in network.initial_hidden(BATCH, HUMANS).items()}
    done = torch.tensor([True, False, True, False])
    reset = reset_hidden(hidden, done)
    for h in reset.values():
        assert torch.all(h[done] == 0) and torch.all(h[~done] == 1)


@pytest.mark.parametrize("field, value", [("variant", "v3"), ("edge_rnn_size", 0), ("lidar_beams", 1.5)])
def test_bad_config(field, value):
    with pytest.raises(ConfigError, match=field):
        NetworkConfig(**{field: value})

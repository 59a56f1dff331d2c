"""The ablation grid, its config, the fast-world adapters and the `conav ablate` command."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from conav_drake import cli
from conav_drake.config import ConfigError, from_dict
from conav_drake.control.ablation import AblationConfig, Cell, cells_of, run_cell, run_grid, write_report
from conav_drake.control.safety_filter import SafetyFilterConfig
from conav_drake.control.safety_stop import SafetyStopConfig
from conav_drake.control.world_adapter import FilterLayer, SafetyStack, StopLayer, episode_states
from conav_drake.world.config import scenario_config
from conav_drake.world.policies import make_policy
from conav_drake.world.world import CoNavWorld

TINY = dict(policies=["straight"], filters=["off", "osqp"], stops=["on"], humans=[3],
            scenarios=["circle_crossing"], episodes=3, batch=3, workers=1)


def test_grid_order_and_per_policy_episodes():
    config = from_dict(AblationConfig, {**TINY, "policies": ["straight", "mpc"], "episodes_per_policy": {"mpc": 2}})
    cells = cells_of(config)
    assert [(c.policy, c.filter) for c in cells] == [("straight", "off"), ("straight", "osqp"), ("mpc", "off"), ("mpc", "osqp")]
    assert [c.episodes for c in cells] == [3, 3, 2, 2]


def test_missing_checkpoint_of_a_learned_arm_is_an_error_naming_it(tmp_path):
    config = from_dict(AblationConfig, {**TINY, "policies": ["straight", "v1"],
                                        "checkpoints": {"v1": str(tmp_path / "v1.safetensors")}})
    with pytest.raises(ConfigError, match=r"'v1' does not exist yet .*v1.safetensors"):
        config.check_checkpoints()


def test_learned_arms_run_the_shipped_models_from_any_directory(tmp_path, monkeypatch):
    from conav_drake.policy.shipped import shipped_checkpoint

    monkeypatch.chdir(tmp_path)
    config = from_dict(AblationConfig, {**TINY, "policies": ["v1", "dsrnn"], "checkpoints": {"dsrnn": "mine.safetensors"}})
    assert config.checkpoint_of("v1") == shipped_checkpoint("v1") and config.checkpoint_of("v1").is_file()
    assert str(config.checkpoint_of("dsrnn")) == "mine.safetensors"  # a listed path: from the working directory
    with pytest.raises(ConfigError, match="'dsrnn' does not exist yet"):
        config.check_checkpoints()
    with pytest.raises(ConfigError, match=r"checkpoints: 'orca' is not one of \['v1'"):
        from_dict(AblationConfig, {**TINY, "checkpoints": {"orca": "x.safetensors"}})
    with pytest.raises(ConfigError, match=r"checkpoints.v1: must be a .safetensors policy checkpoint, got 'v1.md'"):
        from_dict(AblationConfig, {**TINY, "checkpoints": {"v1": "v1.md"}})
    with pytest.raises(ConfigError, match=r"checkpoints.dsrnn: 'dsrnn' is not in policies \['straight'\]"):
        from_dict(AblationConfig, {**TINY, "checkpoints": {"dsrnn": "mine.safetensors"}})
    mislabelled = from_dict(AblationConfig, {**TINY, "policies": ["v1"], "checkpoints": {"v1": str(shipped_checkpoint("v2"))}})
    with pytest.raises(ConfigError, match=r"checkpoints.v1: .*v2.safetensors is a v2 network, not the v1 that 'v1' is"):
        mislabelled.check_checkpoints()
    shipped = from_dict(AblationConfig, {**TINY, "policies": ["v1"]})
    assert run_cell(shipped, Cell("circle_crossing", 3, "v1", "osqp", "on", 1))["episodes"] == 1  # from tmp_path


@pytest.mark.parametrize(
    "override, message",
    [({"filter_variants": {"osqp": {"speed_limits": []}}},
      r"filter_variants.osqp.obstacle_margin_m: 0.05 m is not above hospital_corridor's static collision distance"),
     ({"policies": ["mpc"], "mpc": {"obstacle_margin_m": 0.3}}, r"mpc.obstacle_margin_m: 0.3 m is not above"),
     ({"filter_variants": {"osqp": {"obstacle_margin_m": 0.35, "dt_s": 0.1}}},
      r"filter_variants.osqp.dt_s: 0.1 s is not hospital_corridor's control tick \(0.25 s\)"),
     ({"policies": ["mpc"], "mpc": {"obstacle_margin_m": 0.35, "dt_s": 0.1}}, r"mpc.dt_s: 0.1 s is not hospital_corridor's control tick")],
)
def test_a_grid_whose_layer_would_steer_into_furniture_stops_before_it_starts(override, message):
    config = from_dict(AblationConfig, {**TINY, "scenarios": ["hospital_corridor"], **override})
    with pytest.raises(ConfigError, match=message):
        run_grid(config, progress=False)
    from_dict(AblationConfig, {**TINY, "scenarios": ["hospital_corridor"]}).check_scenarios()  # the defaults pass


@pytest.mark.parametrize(
    "override, field",
    [({"policies": ["teleport"]}, "policies"), ({"filters": ["cbf"]}, "filters"),
     ({"scenarios": ["moon"]}, "scenarios"), ({"episodes": 0}, "episodes"),
     ({"stops": ["maybe"]}, "stops"), ({"seed": -1}, r"seed: must be an integer >= 0"),
     # A nested config's error names its place, even where the field's name starts like it.
     ({"stop": {"stop_distance_m": -1}}, r"^stop\.stop_distance_m: must be > 0"),
     ({"policies": ["orca", "straight", "orca"]}, r"policies: each value once, got 'orca' more than once"),
     ({"humans": [5, 5]}, r"humans: each value once, got 5 more than once")],
)
def test_bad_config_fields_are_named(override, field):
    with pytest.raises(ConfigError, match=field):
        from_dict(AblationConfig, {**TINY, **override})


def test_conav_ablate_reports_a_missing_checkpoint_in_one_line(tmp_path, capsys):
    path = tmp_path / "ablation.yaml"
    path.write_text(json.dumps({**TINY, "policies": ["dsrnn"], "checkpoints": {"dsrnn": "nowhere.safetensors"}}))
    assert cli.main(["ablate", "--config", str(path)]) == 2
    assert "'dsrnn' does not exist yet" in capsys.readouterr().err


def test_a_cell_is_deterministic_and_reports_the_safety_layer():
    config = from_dict(AblationConfig, TINY)
    cell = Cell("circle_crossing", 3, "straight", "osqp", "on", 3)
    first, second = run_cell(config, cell), run_cell(config, cell)
    np.testing.assert_equal(first["metrics"], second["metrics"])  # NaN-aware
    assert first["episodes"] == 3
    assert 0.0 <= first["filter"]["intervention_rate"] <= 1.0
    assert sum(first["filter"]["outcomes"].values()) == first["filter"]["calls"]
    assert "stopped_share" in first["stop"]


def test_process_pool_gives_the_same_numbers_as_one_process(tmp_path):
    config = from_dict(AblationConfig, {**TINY, "episodes": 2, "batch": 2})
    serial = run_grid(config, progress=False)
    pooled = run_grid(dataclasses.replace(config, workers=2), progress=False)
    np.testing.assert_equal([r["metrics"] for r in serial], [r["metrics"] for r in pooled])  # NaN-aware
    paths = write_report(config, pooled, tmp_path)
    table = paths["markdown"].read_text()
    assert "| circle_crossing | 3 | straight | osqp | on |" in table and "Filter effect" in table
    assert json.loads(paths["json"].read_text())["cells"][1]["filter"]["calls"] > 0
    for name in ("success_vs_collision", "intervention_rate", "solve_time_histogram"):
        assert paths[name].stat().st_size > 0


def test_adapter_states_match_the_world():
    world = CoNavWorld(scenario_config("hospital_corridor", humans=4), 2, seed=1)
    obs = world.reset()
    states = episode_states(world, obs)
    assert len(states) == 2
    for b, state in enumerate(states):
        np.testing.assert_allclose(state.handle_position(), world.handle_position()[b])
        np.testing.assert_allclose(state.contact_distance(), np.linalg.norm(world.handle_position()[b] - world.patient_position[b]))
        assert state.obstacle_segments.shape[0] == world.edges.mask[b].sum() > 0
        in_range = np.linalg.norm(world.human_position[b] - world.robot_position[b], axis=1) <= 10.0
        np.testing.assert_array_equal(state.human_mask, world.human_present[b] & in_range)


def test_filtered_commands_respect_the_cap_and_the_stop_zeroes_them_when_contact_is_lost():
    world = CoNavWorld(scenario_config("circle_crossing", humans=5), 4, seed=2)
    obs = world.reset()
    stack = SafetyStack(make_policy("straight", world), FilterLayer(world, SafetyFilterConfig()),
                        StopLayer(world, SafetyStopConfig(stop_distance_m=0.2, resume_distance_m=0.15)))
    actions = stack(obs)
    assert np.all(np.linalg.norm(actions, axis=1) <= 1.0 + 1e-6)
    world.patient_position[1] += np.array([0.0, 0.22])  # d_pr = 0.22 > 0.2 in episode 1 only
    actions = stack(obs)
    np.testing.assert_array_equal(actions[1], [0.0, 0.0])
    assert np.all(np.linalg.norm(actions[[0, 2, 3]], axis=1) > 0)


def test_the_stop_layer_looks_ahead_along_the_command():
    world = CoNavWorld(scenario_config("circle_crossing", humans=0), 2, seed=2)
    world.reset()
    world.patient_position[:] = world.handle_position() - np.array([0.1, 0.0])  # d_pr = 0.1 m
    offset = world.handle_position() - world.patient_position
    away = offset / np.linalg.norm(offset, axis=1, keepdims=True)  # the handle leaving the hands
    layer = StopLayer(world, SafetyStopConfig(stop_distance_m=0.15, resume_distance_m=0.1, lookahead_s=0.25))
    commands = np.stack([0.4 * away[0], -0.4 * away[1]])  # +0.1 m over the look-ahead, and -0.1 m
    np.testing.assert_array_equal(layer(commands), [[0.0, 0.0], commands[1]])



def test_the_stop_layer_looks_ahead_at_the_speed_the_episode_allows():
    # The same 0.8 m/s command passes the 0.15 m threshold over the look-ahead at full speed
    # (+0.2 m), not in an episode capped at 0.4 m/s (+0.1 m), as the world would move the base.
    world = CoNavWorld(scenario_config("circle_crossing", humans=0), 2, seed=2)
    world.reset()
    world.robot_max_speed[:] = [1.0, 0.4]
    world.patient_position[:] = world.handle_position() - np.array([0.1, 0.0])
    offset = world.handle_position() - world.patient_position
    away = offset / np.linalg.norm(offset, axis=1, keepdims=True)
    layer = StopLayer(world, SafetyStopConfig(stop_distance_m=0.25, resume_distance_m=0.1, lookahead_s=0.25))
    commands = 0.8 * away
    np.testing.assert_array_equal(layer(commands), [[0.0, 0.0], commands[1]])

def test_ray_tasks_give_the_same_numbers_as_one_process():
    import ray  # noqa: F401  (in the test extra: a missing Ray fails here, it is not skipped)

    config = from_dict(AblationConfig, {**TINY, "episodes": 2, "batch": 2, "humans": [3, 5]})
    serial = run_grid(config, progress=False)
    on_ray = run_grid(dataclasses.replace(config, workers=1), progress=False, ray_address="local")
    assert len(on_ray) == 4  # two filters x two crowds, collected in the grid's order
    assert [r["cell"] for r in on_ray] == [r["cell"] for r in serial]
    np.testing.assert_equal([r["metrics"] for r in serial], [r["metrics"] for r in on_ray])


def test_a_learned_arm_runs_from_its_checkpoint(tmp_path):
    from conav_drake.policy.checkpoint import save_policy
    from conav_drake.policy.ppo import make_network_for

    world = CoNavWorld(scenario_config("circle_crossing", humans=3), 1, seed=0)
    path = tmp_path / "v1.safetensors"
    save_policy(path, make_network_for(world, "v1"))  # untrained: only the plumbing is under test
    config = from_dict(AblationConfig, {**TINY, "policies": ["v1"], "checkpoints": {"v1": str(path)}, "episodes": 1, "batch": 1})
    config.check_checkpoints()
    result = run_cell(config, Cell("circle_crossing", 3, "v1", "osqp", "on", 1))
    assert result["episodes"] == 1
    assert result["filter"]["calls"] > 0


def test_crowd_reacts_overrides_every_cell_and_the_shipped_learned_config_loads():
    cell = Cell("circle_crossing", 10, "straight", "off", "off", 24)
    base = {**TINY, "humans": [10], "episodes": 24, "batch": 24}
    ignoring = run_cell(from_dict(AblationConfig, {**base, "crowd_reacts": False}), cell)["metrics"]
    reacting = run_cell(from_dict(AblationConfig, {**base, "crowd_reacts": True}), cell)["metrics"]
    # A robot driving straight at its goal is run into less often by humans who step aside.
    assert reacting["collision_dynamic"] < ignoring["collision_dynamic"]
    from conav_drake.commands.ablate import DEFAULT_CONFIG
    from conav_drake.config import load_yaml

    shipped = load_yaml(AblationConfig, str(DEFAULT_CONFIG.parent / "learned.yaml"))
    assert shipped.crowd_reacts is True and "v1" in shipped.policies


def test_every_shipped_ablation_config_loads_and_the_default_is_the_issues_grid():
    from pathlib import Path

    from conav_drake.commands.ablate import DEFAULT_CONFIG
    from conav_drake.config import load_yaml

    shipped = sorted(Path(DEFAULT_CONFIG).parent.glob("*.yaml"))
    assert DEFAULT_CONFIG in shipped and len(shipped) > 1
    configs = {path.name: load_yaml(AblationConfig, str(path)) for path in shipped}  # each validates
    default = configs["default.yaml"]
    assert {"v1", "v2", "dsrnn", "mpc", "orca", "straight"} <= set(default.policies)
    assert (default.filters, default.stops, default.humans) == (["off", "osqp"], ["off", "on"], [5, 10, 17])
    assert set(default.scenarios) == {"circle_crossing", "hospital_corridor"}
    assert default.episodes == 500 and default.workers == 2
    assert default.crowd_reacts is True  # the shipped policies' crowd; --crowd-reacts no for DS-RNN's
    assert len(cells_of(default)) == len(default.policies) * 2 * 2 * 3 * 2


def test_conav_ablate_writes_its_tables_and_plots(tmp_path, capsys):
    path = tmp_path / "ablation.yaml"
    path.write_text(json.dumps({**TINY, "policies": ["straight"], "humans": [5], "episodes": 4, "batch": 4, "workers": 1}))
    assert cli.main(["ablate", "--config", str(path), "--output-dir", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "| straight |" in printed
    written = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"ablation.json", "ablation.md"} <= written and any(name.endswith(".png") for name in written)


def test_conav_ablate_overrides_the_episodes_per_policy_and_the_crowd(tmp_path, capsys):
    path = tmp_path / "ablation.yaml"
    path.write_text(json.dumps({**TINY, "policies": ["straight", "orca"], "filters": ["off"], "humans": [2],
                                "episodes_per_policy": {"orca": 4}}))
    out = tmp_path / "out"
    argv = ["ablate", "--config", str(path), "--output-dir", str(out), "--episodes", "2"]
    assert cli.main([*argv, "--episodes-per-policy", "orca=1", "--crowd-reacts", "yes"]) == 0
    report = json.loads((out / "ablation.json").read_text())
    assert sorted((c["cell"]["policy"], c["episodes"]) for c in report["cells"]) == [("orca", 1), ("straight", 2)]
    assert report["config"]["crowd_reacts"] is True
    capsys.readouterr()
    # Without --episodes the config's counts stay, and the option's are set over them.
    path.write_text(json.dumps({**TINY, "policies": ["straight", "orca"], "filters": ["off"], "humans": [2],
                                "episodes": 2, "episodes_per_policy": {"orca": 3}}))
    assert cli.main([*argv[:-2], "--episodes-per-policy", "straight=1"]) == 0
    report = json.loads((out / "ablation.json").read_text())
    assert sorted((c["cell"]["policy"], c["episodes"]) for c in report["cells"]) == [("orca", 3), ("straight", 1)]
    capsys.readouterr()
    for items, message in ((["orca"], "each item must be POLICY=N"), (["orca=x"], "each item must be POLICY=N"),
                           (["teleport=3"], "episodes_per_policy: 'teleport' is not one of"),
                           (["mpc=3"], "episodes_per_policy: 'mpc' is not in policies ['straight', 'orca']"),
                           (["orca=1", "orca=2"], "'orca' is given twice")):
        assert cli.main([*argv, "--episodes-per-policy", *items]) == 2
        assert message in capsys.readouterr().err


def test_the_privileged_reference_arms_run_as_the_world_policies_do():
    from conav_drake.evaluate import run_episodes, summarize
    from conav_drake.world.config import scenario_config
    from conav_drake.world.policies import make_policy
    from conav_drake.world.world import CoNavWorld

    config = from_dict(AblationConfig, {**TINY, "policies": ["guide", "patient_follow"], "filters": ["off"], "stops": ["off"]})
    for name in config.policies:
        cell = run_cell(config, Cell("circle_crossing", 3, name, "off", "off", 3))
        world = CoNavWorld(scenario_config("circle_crossing", humans=3), 3, seed=config.seed)
        alone = summarize(run_episodes(world, make_policy(name, world), 3))["metrics"]
        assert cell["metrics"]["success"] == alone["success"] and cell["metrics"]["path_length_m"] == alone["path_length_m"]

"""The full co-navigation Diagram: typed config, an episode end to end, the CLI around it."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from conav_drake.cli import main
from conav_drake.config import ConfigError
from conav_drake.diagram import (
    CoNavDiagramConfig,
    graphviz_string,
    load_diagram_config,
    make_conav_diagram,
    run_episode,
)
from conav_drake.platform import CONTACT_DISTANCE_M
from conav_drake.robot import ActuationConfig
from conav_drake.world.config import scenario_config

REPO = Path(__file__).resolve().parents[1]
FAST = dict(policy="straight", perception="ground_truth", humans=3, seed=1)


def test_config_typo_is_an_error_naming_the_field(tmp_path):
    path = tmp_path / "diagram.yaml"
    path.write_text("polcy: orca\n")
    with pytest.raises(ConfigError, match="polcy"):
        load_diagram_config(path)
    path.write_text("perception: lidar_magic\n")
    with pytest.raises(ConfigError, match="perception: must be one of \\['ground_truth', 'ekf'\\]"):
        load_diagram_config(path)
    path.write_text("plant:\n  time_step: 0.005\nhumans: 4\n")
    config = load_diagram_config(path)
    assert config.plant.time_step == 0.005 and config.humans == 4
    with pytest.raises(ConfigError, match="plant.time_step"):
        load_diagram_config(path, plant=type(config.plant)(time_step=0.0))


def test_bad_values_of_the_embedded_drake_configs_and_nested_typos_are_clear_errors(tmp_path):
    from pydrake.multibody.plant import AddMultibodyPlant
    from pydrake.systems.framework import DiagramBuilder

    from conav_drake.diagram import PLANT_CHOICES

    path = tmp_path / "diagram.yaml"
    for text, message in (
        ("simulator:\n  integration_scheme: bogus\n", r"simulator.integration_scheme: must be one of \['bogacki"),
        ("plant:\n  discrete_contact_approximation: sapp\n",
         r"plant.discrete_contact_approximation: must be one of \['', 'tamsi', 'sap'"),
        ("plant:\n  time_stepp: 0.01\n", r"plant.time_stepp: not a field of MultibodyPlantConfig; the fields are \['time_step'"),
        ("safety_stop:\n  stop_distanc: 0.2\n", r"safety_stop.stop_distanc: not a field of SafetyStopConfig"),
        ("policy: teleport\n", r"policy: must be a scripted policy \['straight', 'orca'.*a shipped model \['v1'"),
        ("humans: [1\n", r"not valid YAML at line 2, column 1: expected ',' or ']'"),
        ("plant:\n", r"plant: must be a mapping of MultibodyPlantConfig fields \['time_step'.*got None"),
        ("safety_stop: 0.2\n", r"safety_stop: must be a mapping of SafetyStopConfig fields"),
        ("- 1\n", r"the file: must be a mapping of CoNavDiagramConfig fields"),
        ("1: 2\n", r"1: not a field of CoNavDiagramConfig"),
        ("# nothing\n", r"is empty"),
        ("filter_contact_margin_m: wide\n", r"filter_contact_margin_m: must be a number, got 'wide'"),
        ("plant:\n  time_step: true\n", r"plant.time_step: must be a number, got True"),
        ("humans: five\n", r"humans: must be a number, got 'five'"),  # an optional field
        ("filter: maybe\n", r"filter: must be true or false, got 'maybe'"),
        # Drake checks these only at build time, some by ending the process.
        ("plant:\n  time_step: .nan\n", r"plant.time_step: must be finite and > 0"),
        ("stop_period_s: null\nplant:\n  time_step: .nan\n", r"plant.time_step: must be finite and > 0"),
        ("plant:\n  stiction_tolerance: -1.0\n", r"plant.stiction_tolerance: must be > 0, got -1.0"),
        ("plant:\n  penetration_allowance: 0.0\n", r"plant.penetration_allowance: must be > 0"),
        ("simulator:\n  max_step_size: -1.0\n", r"simulator.max_step_size: must be > 0"),
        ("simulator:\n  target_realtime_rate: -1.0\n", r"simulator.target_realtime_rate: must be in \[0.0, inf\]"),
    ):
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_diagram_config(path)
    # YAML 1.1 reads 1e-3 as text; Drake's loader reads it as the number it is.
    path.write_text("plant:\n  time_step: 1e-3\n")
    assert load_diagram_config(path).plant.time_step == 1e-3
    # The table of allowed strings is Drake's own: each builds a plant.
    for name, allowed in PLANT_CHOICES.items():
        for value in allowed:
            config = type(CoNavDiagramConfig().plant)(time_step=0.01, **{name: value})
            AddMultibodyPlant(config, DiagramBuilder())


def test_the_python_api_checks_the_types_the_yaml_path_checks():
    for name, value in (("filter", "false"), ("stop", "no"), ("lidar_noise", 0), ("crowd_reacts", "no")):
        with pytest.raises(ConfigError, match=f"{name}: must be true"):
            CoNavDiagramConfig(**{name: value})
    with pytest.raises(ConfigError, match="humans: must be a whole number or null, got 2.5"):
        CoNavDiagramConfig(humans=2.5)
    assert CoNavDiagramConfig(crowd_reacts=None, humans=3).humans == 3
    assert type(CoNavDiagramConfig(humans=np.int64(4)).humans) is int
    # With the stop off no stop period has to fit the plant's step.
    assert CoNavDiagramConfig(stop=False, plant=type(CoNavDiagramConfig().plant)(time_step=0.1)).stop is False


def test_values_that_need_the_scenario_are_errors_when_the_config_loads(tmp_path):
    # Checked by load_diagram_config, before `conav simulate` prints its header or starts Meshcat.
    path = tmp_path / "diagram.yaml"
    for text, message in (
        ("seed: -1\n", r"seed: must be an integer >= 0, got -1"),
        ("humans: -3\n", r"humans: must be in \[0, 500\], got -3"),
        ("scenario: nosuch\n", r"nosuch"),
        ("stop_period_s: 0.07\n", r"stop_period_s: must divide the control tick dt = 0.25 s"),
        ("lidar_period_s: 100\n", r"lidar_period_s: must be at most the control tick dt = 0.25 s, got 100"),
        ("front_lidar_period_s: 0.5\n", r"front_lidar_period_s: must be at most the control tick"),
        ("ekf_midpoint_std_m: 0\n", r"ekf_midpoint_std_m: must be > 0, got 0"),
        ("ekf_acceleration_std_mps2: -1\n", r"ekf_acceleration_std_mps2: must be > 0, got -1"),
    ):
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_diagram_config(path)
    with pytest.raises(ConfigError, match=r"seed: must be an integer"):
        load_diagram_config(None, seed=True)
    path.write_text("stop: false\nstop_period_s: 0.07\n")  # no stop, so no stop period to fit
    assert load_diagram_config(path).stop_period_s == 0.07


def test_the_stop_acts_before_the_monitors_contact_loss_and_is_configurable(tmp_path):
    default = CoNavDiagramConfig()
    assert default.safety_stop.stop_distance_m < CONTACT_DISTANCE_M  # else it could never act first
    assert default.safety_stop.lookahead_s > 0
    before = load_diagram_config(str(REPO / "configs/diagram/per_tick_stop.yaml"))  # sessions 3-6, documented
    assert (before.stop_period_s, before.safety_stop.lookahead_s) == (None, 0.0)
    path = tmp_path / "diagram.yaml"
    path.write_text("safety_stop:\n  stop_distance_m: 0.22\n  resume_ticks: 3\n")
    config = load_diagram_config(path)
    assert (config.safety_stop.stop_distance_m, config.safety_stop.resume_ticks) == (0.22, 3)
    built = make_conav_diagram(dataclasses.replace(config, **FAST), log=False)
    assert built.systems["safety_stop"]._logic.config == config.safety_stop
    path.write_text("safety_stop:\n  resume_distance_m: 0.5\n")
    with pytest.raises(ConfigError, match=r"safety_stop.resume_distance_m: must be <= stop_distance_m"):
        load_diagram_config(path)


def _stop_distances(config, times):
    """The stop's last estimated contact distance after simulating to each of `times`."""
    from pydrake.systems.analysis import Simulator

    from conav_drake.diagram import initialize_context

    built = make_conav_diagram(config, log=False)
    simulator = Simulator(built.diagram)
    initialize_context(built, simulator.get_mutable_context())
    simulator.Initialize()
    stop = built.systems["safety_stop"]
    distances = []
    for t in times:
        simulator.AdvanceTo(t)
        stop_context = stop.GetMyContextFromRoot(simulator.get_context())
        distances.append(float(stop.GetOutputPort("contact_distance").Eval(stop_context)[0]))
    return distances


def test_the_stop_can_check_between_control_ticks():
    # Control ticks at 0 and 0.25 s (+5 ms for the stop); the robot moves in between.
    per_tick = _stop_distances(CoNavDiagramConfig(**FAST, stop_period_s=None), (0.03, 0.08, 0.2))
    assert per_tick[0] == per_tick[1] == per_tick[2]  # checked once per control tick only
    assert CoNavDiagramConfig().stop_period_s == 0.05  # the default: after every scan and tick
    per_scan = _stop_distances(CoNavDiagramConfig(**FAST), (0.03, 0.08, 0.2))
    assert per_scan[0] == per_tick[0]  # the same first check
    assert per_scan[1] != per_scan[0] and per_scan[2] != per_scan[1]  # re-checked at 0.055 and 0.155 s
    with pytest.raises(ConfigError, match=r"stop_period_s: must divide the control tick dt = 0.25 s"):
        make_conav_diagram(CoNavDiagramConfig(**FAST, stop_period_s=0.07), log=False)
    with pytest.raises(ConfigError, match=r"stop_period_s: must divide the control tick"):
        make_conav_diagram(CoNavDiagramConfig(**FAST, stop_period_s=0.5), log=False)  # longer than a tick
    for bad in (0.0, 0.001, math.inf):  # below the plant's 10 ms step, or never
        with pytest.raises(ConfigError, match=r"stop_period_s: must be null or finite and >= plant.time_step"):
            CoNavDiagramConfig(stop_period_s=bad)
    for bad in (-0.1, None):
        with pytest.raises(ConfigError, match=r"lidar_period_s: must be > 0"):
            CoNavDiagramConfig(lidar_period_s=bad)
    with pytest.raises(ConfigError, match=r"safety_stop: must be a SafetyStopConfig"):
        CoNavDiagramConfig(safety_stop=None)


def test_the_filter_gets_the_plants_base_lag_and_the_configured_contact_margin():
    built = make_conav_diagram(CoNavDiagramConfig(**FAST), log=False)
    robot_mass = built.plant.CalcTotalMass(built.plant.CreateDefaultContext(),
                                           [built.robot.base_instance, built.robot.arm_instance])
    lag = built.systems["safety_filter"]._config.base_lag_s
    assert built.systems["safety_filter"]._config.contact_margin_m == CoNavDiagramConfig().filter_contact_margin_m
    wider = make_conav_diagram(CoNavDiagramConfig(**FAST, filter_contact_margin_m=0.06), log=False)
    assert wider.systems["safety_filter"]._config.contact_margin_m == 0.06
    with pytest.raises(ConfigError, match=r"filter_contact_margin_m: must be in \[0.0, 0.2\]"):
        CoNavDiagramConfig(filter_contact_margin_m=0.3)
    assert lag == pytest.approx(robot_mass / ActuationConfig().base_translation_damping)
    assert 0.02 < lag < 0.1  # a ~160 kg base on 3000 N s/m


def test_the_diagram_has_every_box_of_the_data_flow():
    built = make_conav_diagram(CoNavDiagramConfig(policy="straight", humans=3))
    assert {"crowd_generator", "patient_gait", "rear_lidar", "front_lidar", "leg_detector", "gait_ekf",
            "conav_policy", "safety_filter", "safety_stop", "episode_monitor"} <= set(built.systems)
    without = make_conav_diagram(CoNavDiagramConfig(policy="straight", humans=3, filter=False, stop=False, perception="ground_truth"))
    assert not {"safety_filter", "safety_stop", "leg_detector", "gait_ekf"} & set(without.systems)


def test_an_episode_ends_with_an_outcome_and_metrics():
    result = run_episode(CoNavDiagramConfig(**FAST))
    metrics = result["metrics"]
    assert metrics["outcome"] in ("success", "collision_dynamic", "collision_static", "contact_loss", "timeout")
    # The simulation stopped at the tick that decided the outcome.
    assert metrics["simulated_time_s"] == pytest.approx(metrics["steps"] * 0.25, abs=0.02)
    assert metrics["real_time_factor"] > 0
    # The straight policy asks for 1 m/s whatever the patient does, so the filter steps in on some
    # ticks (their contact rows) and, logged once per tick, on no more ticks than the episode had.
    assert 0 < metrics["filter_interventions"] <= metrics["steps"] + 1
    robot = result["logs"]["robot_state"].data()
    assert np.all(np.isfinite(robot))


def test_the_lidars_see_the_crowd_where_it_is_at_the_scan(monkeypatch):
    """Each scan's geometry puts a person where the crowd's human_states says they are at that time."""
    from pydrake.systems.analysis import Simulator

    from conav_drake.diagram import initialize_context
    from conav_drake.systems.planar_lidar import PlanarLidar

    seen, torso = [], []
    scan = PlanarLidar._scan

    def recording_scan(self, context, state):
        query = self.get_input_port(0).Eval(context)
        seen.append((context.get_time(), query.GetPoseInWorld(torso[0]).translation()[:2].copy()))
        return scan(self, context, state)

    monkeypatch.setattr(PlanarLidar, "_scan", recording_scan)  # before the events bind it
    built = make_conav_diagram(CoNavDiagramConfig(**FAST), log=False)
    inspector = built.scene_graph.model_inspector()
    torso += [g for g in inspector.GetAllGeometryIds() if inspector.GetName(g).endswith("human_0_torso")]
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    initialize_context(built, context)
    simulator.Initialize()
    crowd = built.systems["crowd_generator"]
    truth = {}
    for t in (0.1, 0.2, 0.25, 0.3, 0.4, 0.5):
        simulator.AdvanceTo(t)  # the events at t run at the start of the next step
        truth[t] = crowd.GetOutputPort("human_states").Eval(crowd.GetMyContextFromRoot(context))[:2].copy()
    simulator.AdvanceTo(0.51)
    checked = [(t, xy) for t, xy in seen if round(t, 6) in truth]
    assert len(checked) >= 7  # rear scans at 0.1-0.5 s, front scans at 0.25 and 0.5 s
    for t, xy in checked:  # a sample behind would be 5 cm off at walking speed
        np.testing.assert_allclose(xy, truth[round(t, 6)], atol=1e-9)


def test_same_seed_same_episode():
    a = run_episode(CoNavDiagramConfig(**FAST))["metrics"]
    b = run_episode(CoNavDiagramConfig(**FAST))["metrics"]
    for key in ("outcome", "steps", "min_human_distance_m", "path_length_m", "filter_interventions"):
        assert a[key] == b[key], key


def test_graphviz_source_is_stable():
    config = CoNavDiagramConfig(policy="straight", perception="ground_truth")
    assert graphviz_string(config) == graphviz_string(config)
    assert "conav_drake.systems.safety_filter.SafetyFilter" in graphviz_string(config)


def test_simulate_cli_writes_json_plot_and_replay(tmp_path):
    out = tmp_path / "sim.json"
    args = ["simulate", "--policy", "straight", "--perception", "ground_truth", "--humans", "2", "--seed", "3",
            "--json", str(out), "--plot", str(tmp_path / "p.png"), "--html", str(tmp_path / "r.html")]
    assert main(args) == 0
    payload = json.loads(out.read_text())
    (episode,) = payload["episodes"]
    assert {"outcome", "nav_time_s", "min_human_distance_m", "filter_interventions"} <= set(episode)
    assert payload["real_time_factor"] > 0
    assert episode["critic_value"] is None  # a scripted policy has no critic
    html = (tmp_path / "r.html").read_text()
    assert "<script" in html and len(html) > 100_000  # self-contained: the viewer is inlined
    assert (tmp_path / "p.png").stat().st_size > 10_000


def test_simulate_prints_and_writes_a_learned_policys_critic_value_every_tick(tmp_path, capsys):
    out = tmp_path / "sim.json"
    assert main(["simulate", "--policy", "v1", "--perception", "ground_truth", "--humans", "2", "--seed", "3",
                 "--no-html", "--json", str(out), "--plot", str(tmp_path / "p.png")]) == 0
    (episode,) = json.loads(out.read_text())["episodes"]
    values = episode["critic_value"]
    assert episode["outcome"] == "success"
    assert len(values) == round(episode["nav_time_s"] / scenario_config("circle_crossing").dt_s)  # one per tick
    assert None not in values and all(np.isfinite(values)) and len(set(values)) > 1
    assert "critic value V(s):" in capsys.readouterr().out


def test_evaluate_drake_engine_json(tmp_path):
    out = tmp_path / "e.json"
    assert main(["evaluate", "--engine", "drake", "--policy", "straight", "--scenario", "circle_crossing",
                 "--humans", "2", "--episodes", "2", "--perception", "ground_truth", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert summary["episodes"] == 2 and summary["engine"] == "drake"
    assert len(summary["outcomes"]) == 2  # seeds 0 and 1
    assert set(summary["metrics"]) >= {"success", "collision_dynamic", "collision_static", "contact_loss", "timeout", "nav_time_s"}
    assert 0.0 <= summary["intervention_rate"] <= 1.0
    assert 0.0 < summary["control_chain_p99_ms"] < 1e3
    # The ground-truth "estimate" is the patient itself.
    assert summary["patient_position_rmse_m"] == summary["patient_along_track_error_m"] == 0.0
    # Without --seed the config's seed holds; --batch is the fast engine's.
    config = tmp_path / "seeded.yaml"
    config.write_text("seed: 5\n")
    assert main(["evaluate", "--engine", "drake", "--config", str(config), "--policy", "straight", "--scenario",
                 "circle_crossing", "--humans", "2", "--episodes", "1", "--perception", "ground_truth",
                 "--json", str(out)]) == 0
    assert json.loads(out.read_text())["seed"] == 5
    assert main(["evaluate", "--engine", "drake", "--policy", "straight", "--scenario", "circle_crossing",
                 "--batch", "8"]) == 2


def test_the_control_chain_adds_each_ticks_own_scan_detector_ekf_policy_and_filter():
    from types import SimpleNamespace

    from conav_drake.diagram import control_chain_seconds

    def stage(*seconds):
        return SimpleNamespace(tick_seconds=list(seconds))

    scans = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]  # at 0, 0.1, ..., 0.5 s
    built = SimpleNamespace(world=SimpleNamespace(config=SimpleNamespace(dt_s=0.25)), systems={
        "rear_lidar": stage(*scans), "leg_detector": stage(*(10 * x for x in scans)),
        "gait_ekf": stage(*(100 * x for x in scans)), "conav_policy": stage(0.5, 0.25, 0.125),
        "safety_filter": stage(1000.0, 2000.0)})
    # Ticks at 0, 0.25 and 0.5 s use the scans at 0, 0.2 and 0.5 s; the third tick has no filter tick.
    assert control_chain_seconds(built, 0.1) == [1000.5 + 111.0, 2000.25 + 333.0, 0.125 + 666.0]
    del built.systems["safety_filter"], built.systems["gait_ekf"]  # missing stages count zero
    assert control_chain_seconds(built, 0.1) == [0.5 + 11.0, 0.25 + 33.0, 0.125 + 66.0]


def test_drake_episodes_in_worker_processes_match_one_process(tmp_path, capsys):
    # Each episode depends only on its seed: two spawned workers give the one process's episodes,
    # each in its own place.
    from conav_drake.evaluate import run_drake_episodes

    config = load_diagram_config(None, policy="orca", humans=3, seed=4, perception="ground_truth")
    (serial, serial_figures), (pooled, pooled_figures) = (run_drake_episodes(config, 3, workers=w) for w in (1, 2))
    assert len(set(serial["min_human_distance_m"].tolist())) == 3  # distinct episodes, so an order mix-up would show
    for key, values in serial.items():
        np.testing.assert_array_equal(values, pooled[key], err_msg=key)
    assert serial_figures["intervention_rate"] == pooled_figures["intervention_rate"]
    assert main(["evaluate", "--engine", "drake", "--policy", "orca", "--scenario", "circle_crossing",
                 "--workers", "0"]) == 2
    assert "--workers: must be in [1, 256], got 0" in capsys.readouterr().err


def test_the_diagram_config_pickles_with_its_drake_parts():
    import pickle

    from pydrake.common.yaml import yaml_dump_typed

    config = load_diagram_config(str(REPO / "configs/diagram/per_tick_stop.yaml"), seed=7)  # stop_period_s None
    config = dataclasses.replace(config, plant=type(config.plant)(time_step=0.02))
    copy = pickle.loads(pickle.dumps(config))
    assert copy.stop_period_s is None and copy.seed == 7 and copy.plant.time_step == 0.02
    assert yaml_dump_typed(copy) == yaml_dump_typed(config)


def test_the_in_loop_estimate_error_is_measured_and_the_held_estimate_lags():
    # V1 walks its patient; the EKF's estimate, held at the scan, is read up to 0.1 s later.
    held, carried = (run_episode(CoNavDiagramConfig(policy="v1", humans=2, seed=1000, ekf_predict_to_output_time=p))["metrics"]
                     for p in (False, True))
    for metrics in (held, carried):
        assert 0.0 < metrics["patient_position_rmse_m"] < 0.1 and metrics["patient_tracked_share"] > 0.8
    assert held["patient_along_track_error_m"] < -0.01  # behind the walking patient
    assert abs(carried["patient_along_track_error_m"]) < abs(held["patient_along_track_error_m"]) / 2


def test_unknown_policy_is_a_clear_error(capsys):
    assert main(["simulate", "--policy", "teleport", "--perception", "ground_truth", "--no-html"]) == 2
    assert "teleport" in capsys.readouterr().err


def test_the_detector_crop_and_folding_are_checked_config_fields():
    with pytest.raises(ConfigError, match="detector_crop_x_m: must be in"):
        CoNavDiagramConfig(detector_crop_x_m=0.1)
    with pytest.raises(ConfigError, match="detector_fold_batch_norm: must be true or false"):
        CoNavDiagramConfig(detector_fold_batch_norm="yes")
    with pytest.raises(ConfigError, match="ekf_predict_to_output_time: must be true or false"):
        CoNavDiagramConfig(ekf_predict_to_output_time=1)
    with pytest.raises(ConfigError, match="detector_crop_x_m / detector_crop_y_m: crop x_extent_m: must be a multiple of 8 cells"):
        make_conav_diagram(CoNavDiagramConfig(policy="straight", humans=3, detector_crop_x_m=1.0), log=False)
    built = make_conav_diagram(CoNavDiagramConfig(policy="straight", humans=3), log=False)
    assert built.systems["leg_detector"]._detector.grid.shape == (48, 48)


def test_the_diagram_refuses_the_fast_worlds_slow_training_episodes():
    from conav_drake.diagram import CoNavDiagramConfig, episode_world
    from conav_drake.world.config import SCENARIO_DIR

    slow = str(SCENARIO_DIR / "circle_crossing_slow_episodes.yaml")
    with pytest.raises(ConfigError, match="slow_episode_probability"):
        episode_world(CoNavDiagramConfig(scenario=slow))

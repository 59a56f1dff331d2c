"""scripts/patient_robot_contact.py: run_episode's on_step beside the EpisodeMonitor, which still ends the episode."""

import importlib.util
from pathlib import Path

from conav_drake.diagram import CoNavDiagramConfig, run_episode

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "patient_robot_contact.py"


def test_the_counting_monitor_runs_the_same_episode_as_run_episode():
    spec = importlib.util.spec_from_file_location("patient_robot_contact", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    config = CoNavDiagramConfig(policy="straight", perception="ground_truth", humans=2, seed=1)
    counts = script.contact_counts(config)
    metrics = run_episode(config)["metrics"]
    assert counts["outcome"] == metrics["outcome"]
    # One monitor call per plant step (10 ms) until the episode ends, plus the start.
    assert abs(counts["steps"] - metrics["simulated_time_s"] / config.plant.time_step) <= 2
    assert 0 <= counts["touching"] <= counts["steps"] and counts["max_force_n"] >= 0.0

import json

import pytest

from conav_drake.cli import main


def test_walk_runs_and_reports(tmp_path):
    out = tmp_path / "sim.json"
    plot = tmp_path / "walk.png"
    assert main(["walk", "--json", str(out), "--plot", str(plot)]) == 0
    metrics = json.loads(out.read_text())["metrics"]
    assert metrics["contact_kept"] is True
    assert metrics["max_arm_deviation_rad"] < 1e-3
    assert metrics["final_position_error_m"] < 0.05
    assert metrics["path_length_m"] > 6.0
    assert plot.stat().st_size > 10_000


def test_walk_bad_config_is_one_line_error(tmp_path, capsys):
    config = tmp_path / "walk.yaml"
    config.write_text("max_sped_mps: 2\n")
    assert main(["walk", "--config", str(config), "--plot", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err
    assert "unknown field(s) ['max_sped_mps']" in err and "max_speed_mps" in err


@pytest.mark.parametrize(("yaml_text", "message"), [
    ("waypoints: [[0, 0], [0, 0]]\n", "waypoints[1]: repeats waypoints[0]"),
    ("waypoints: [[0, 0], [.nan, 1]]\n", "waypoints[1]: must be a finite (x, y) pair"),
    ("time_step_s: 5.0\n", "time_step_s: must be in [0.0001, 0.02535], got 5.0"),
])
def test_walk_refuses_paths_and_steps_it_cannot_follow(tmp_path, capsys, yaml_text, message):
    config = tmp_path / "walk.yaml"
    config.write_text(yaml_text)
    assert main(["walk", "--config", str(config), "--plot", str(tmp_path / "p.png")]) == 2
    assert message in capsys.readouterr().err

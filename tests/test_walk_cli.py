import json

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

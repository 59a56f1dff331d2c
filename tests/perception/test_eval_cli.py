"""`conav perception-eval` end to end on a tiny test set: the issue's JSON keys, table and plot."""

import json

import pytest

from conav_drake import cli
from conav_drake.config import ConfigError
from conav_drake.perception.unet import UNet, UNetConfig, load_unet, save_unet


def test_perception_eval_writes_json_table_and_plot(tmp_path):
    config = tmp_path / "eval.yaml"
    config.write_text("episodes: 2\nsteps: 30\ntiming_scans: 5\nocclusion_episodes: 2\nocclusion_start_s: 1.5\n")
    out = tmp_path / "perception.json"
    assert cli.main(["perception-eval", "--json", str(out), "--config", str(config), "--no-progress"]) == 0
    results = json.loads(out.read_text())
    for detector in ("unet", "classical"):
        assert set(results[detector]) >= {"ap_0.3", "ap_0.5", "ms_per_scan"}
        assert 0.0 <= results[detector]["ap_0.3"] <= 1.0 and results[detector]["ms_per_scan"] > 0
    assert set(results["ekf"]) >= {"velocity_rmse_mps", "position_rmse_m", "nees_mean", "nees_bounds",
                                   "identity_switches"}
    assert results["faults"]["empty_scan_detections"] == 0
    assert "| U-Net AP@0.3 |" in out.with_suffix(".md").read_text()
    assert out.with_suffix(".png").stat().st_size > 10_000


def test_bad_config_is_one_line_error(tmp_path, capsys):
    config = tmp_path / "eval.yaml"
    config.write_text("episodes: 0\n")
    assert cli.main(["perception-eval", "--json", str(tmp_path / "x.json"), "--config", str(config)]) == 2
    assert "episodes" in capsys.readouterr().err


def test_negative_odometry_noise_and_an_architecture_file_without_one_are_named(tmp_path, capsys):
    config = tmp_path / "eval.yaml"
    config.write_text("odometry_noise_std: [0.005, -0.1, 0.005]\n")
    assert cli.main(["perception-eval", "--json", str(tmp_path / "x.json"), "--config", str(config)]) == 2
    assert "odometry_noise_std (y): must be in [0.0, 1.0], got -0.1" in capsys.readouterr().err
    weights = tmp_path / "unet.safetensors"
    save_unet(UNet(UNetConfig(base_channels=4, depth=2)), weights, {})
    weights.with_suffix(".json").write_text(json.dumps({"training": {}}))
    with pytest.raises(ConfigError, match=r"unet.json: no 'architecture' .*its fields are \['training'\]"):
        load_unet(weights)
    assert cli.main(["perception-train", "--stop-after", "-3", "--weights", str(tmp_path / "w.safetensors")]) == 2
    assert "--stop-after: must be >= 1" in capsys.readouterr().err

"""scripts/ship_policy.py and scripts/save_training.sh refuse what they cannot ship or save."""

import importlib.util
import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def load_script(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("ship_policy", REPO / "scripts" / "ship_policy.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "DESTINATION", tmp_path / "shipped")
    return module


def test_ship_policy_checks_the_name_the_files_and_the_network(tmp_path, monkeypatch, capsys):
    script = load_script(tmp_path, monkeypatch)
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(REPO / "models/policies/v1.safetensors", run / "policy.safetensors")
    assert script.main(["v9", str(run)]) == 2
    assert "MODEL: must be one of ['v1', 'v2'" in capsys.readouterr().err
    assert script.main(["v1", str(run)]) == 2  # no log.csv: not a training run's folder
    assert "log.csv: not found" in capsys.readouterr().err
    shutil.copyfile(REPO / "models/policies/v1_log.csv", run / "log.csv")
    assert script.main(["v2", str(run)]) == 2
    assert "is a v1 network, not the v2 that 'v2' is" in capsys.readouterr().err
    assert not (tmp_path / "shipped").exists()
    assert script.main(["v1_layer", str(run)]) == 0
    assert {p.name for p in (tmp_path / "shipped").iterdir()} == {"v1_layer.safetensors", "v1_layer_log.csv", "v1_layer.md"}


def test_save_training_refuses_a_run_that_does_not_exist():
    name = "no_such_run_for_the_test"
    done = subprocess.run(["bash", str(REPO / "scripts" / "save_training.sh"), name], capture_output=True, text=True, check=False)
    assert done.returncode == 1 and f"runs/{name}/trainer_state.pt not found" in done.stderr
    assert not (REPO / "models" / "training" / name).exists()

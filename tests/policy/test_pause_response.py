"""scripts/pause_response.py: the per-band comparison of a policy's command with the teacher's."""

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "pause_response.py"


def load_script():
    spec = importlib.util.spec_from_file_location("pause_response", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_step_falls_in_one_band_and_the_teacher_agrees_with_itself():
    script = load_script()
    rows = script.pause_response("guide", "circle_crossing", humans=2, steps=40, envs=4, seed=3)
    assert [row["d_pr_m"] for row in rows] == [list(band) for band in script.BANDS_M]
    assert sum(row["steps"] for row in rows) == 40 * 4
    for row in rows:
        if row["steps"]:
            assert row["distance_to_teacher_mps"] == pytest.approx(0.0, abs=1e-12)
            assert row["toward_patient_mps"] == pytest.approx(row["teacher_toward_patient_mps"], abs=1e-12)

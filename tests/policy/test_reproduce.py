"""`conav reproduce`: the measured cells, the paper's rows and the JSON layout the issue fixes."""

import json

import pytest

from conav_drake.cli import main
from conav_drake.config import ConfigError
from conav_drake.reproduce import markdown_table, reproduce

ROW_KEYS = {"table", "model", "humans", "patient_model", "crowd", "episodes", "success", "collision_dynamic",
            "collision_static", "contact_loss", "timeout", "nav_time_s", "success_paper_counting"}


def test_table_one_rows_for_each_crowd_and_patient_model():
    rows, skipped = reproduce(1, episodes=3, seed=5, models=("v1",), progress=False)
    measured = [r for r in rows if r["model"] == "v1"]
    assert not skipped
    assert {(r["humans"], r["patient_model"], r["crowd"]) for r in measured} == {
        (h, p, c) for h in (5, 10, 17) for p in ("coupled", "paper") for c in ("reacts", "ignores")
    }
    for row in measured:
        assert ROW_KEYS <= set(row)
        outcomes = sum(row[k] for k in ("success", "collision_dynamic", "collision_static", "contact_loss", "timeout"))
        assert outcomes == pytest.approx(1.0)
        # From episodes that went on after a contact loss: measurable in every cell.
        low, high = row["ci95"]["success_paper_counting"]
        assert 0.0 <= low <= row["success_paper_counting"] <= high <= 1.0
    paper = [r for r in rows if r["model"].startswith("paper_")]
    assert {r["model"] for r in paper} == {"paper_dsrnn", "paper_v1"}
    assert "| crowd |" in markdown_table(rows) and "paper's counting |" in markdown_table(rows)


def test_cli_writes_json_and_markdown(tmp_path):
    out = tmp_path / "t1.json"
    code = main(["reproduce", "--table", "1", "--episodes", "2", "--models", "dsrnn", "--crowd", "reacts",
                 "--json", str(out), "--markdown", str(tmp_path / "t1.md")])
    assert code == 0
    rows = json.loads(out.read_text())["rows"]
    assert {r["crowd"] for r in rows if r["model"] == "dsrnn"} == {"reacts"}
    assert (tmp_path / "t1.md").read_text().startswith("| model |")


def test_unknown_crowd_setting_is_a_clear_error():
    with pytest.raises(ConfigError, match="crowd: must be among"):
        reproduce(1, episodes=1, models=("v1",), crowds=("polite",), progress=False)
    with pytest.raises(ConfigError, match=r"models: table 2 measures \['v1', 'v2'\], got \['dsrnn'\]"):
        reproduce(2, episodes=1, models=("dsrnn",), progress=False)


def test_table_two_measures_the_furnished_ward():
    rows, _ = reproduce(2, episodes=2, seed=1, models=("v1",), crowds=("reacts",), progress=False)
    measured = [r for r in rows if r["model"] == "v1"]
    assert {(r["scenario"], r["humans"]) for r in measured} == {("ward_crossing", 5), ("ward_crossing", 10)}
    assert {r["model"] for r in rows if r["model"].startswith("paper_")} == {"paper_soadrl", "paper_v2"}

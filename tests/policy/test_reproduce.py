"""`conav reproduce`: the measured cells, the paper's rows and the JSON layout the issue fixes."""

import json

import pytest

from conav_drake.cli import main
from conav_drake.config import ConfigError
from conav_drake.reproduce import markdown_table, paper_row_for, reproduce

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
    table = markdown_table(rows)
    assert "| crowd |" in table and "paper's counting |" in table
    # The paper's V1 figures beside each measured V1 row: 82 / 18 / NA / 18 % at 5 humans.
    five = next(line for line in table.splitlines() if line.startswith("| v1 | circle_crossing | 5 |"))
    assert five.endswith("| 82.0 / 18.0 / NA / 18.0 |")
    seventeen = next(line for line in table.splitlines() if line.startswith("| v1 | circle_crossing | 17 |"))
    assert seventeen.endswith("| 46.0 / 54.0 / NA / 10.0 |")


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
    assert paper_row_for({"model": "v2", "table": 2, "humans": 5}, rows)["success"] == pytest.approx(0.90)
    # Table 2 has no paper V1 (blind to the map): nothing beside it.
    assert all(line.endswith("|  |") for line in markdown_table(rows).splitlines() if line.startswith("| v1 |"))

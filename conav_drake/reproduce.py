"""The paper's Tables 1 and 2, measured on the fast world beside the printed numbers.

Table 1 (FOV 70 deg, circle crossing): the DS-RNN baseline and V1 at 5 / 10 / 17 humans.
Table 2 (FOV 70 deg, static obstacles): V2 and the map-blind V1 at 5 and 10 humans in the ward
(SOADRL's protocol), and V2 in the corridor; the paper's baseline there is SOADRL (2-7 humans),
which we quote but do not re-implement.

Each measured cell is `episodes` episodes (500 by default, the paper used 50) with the coupled
patient model and again with the paper's literal Eq. 7 model, and with humans that avoid the
robot and patient ("reacts") and that do not ("ignores", DS-RNN's invisible robot). The paper
does not say which it used; with a crowd that ignores a Ridgeback-sized robot even privileged
planners collide in about half the episodes (docs/policy.md), so both are reported. Rates are fractions with Wilson 95%
intervals (conav_drake.evaluate). The paper counts success as 100 - collisions - timeouts,
ignoring contact loss (its V1 row at 5 humans sums to 118 %); we count contact loss as a failure,
so our success excludes it. Each cell is therefore measured twice: with contact loss ending the
episode (every rate in the row), and with episodes going on after a loss
(`RewardConfig.contact_loss_ends_episode` false), which gives `success_paper_counting`, the
success the paper's column counts (conav_drake.evaluate). The second run draws its own episodes
from the same seed.
"""

from __future__ import annotations

import math

from conav_drake.config import ConfigError

RATE_FIELDS = ("success", "collision_dynamic", "collision_static", "contact_loss", "timeout")

# The paper's numbers (percent; None = "NA" or not reported), Kodur & Kyrarini 2023, Tables 1-2.
PAPER_ROWS = [
    # table, model, humans, success, collision_dynamic, collision_static, contact_loss, timeout, nav_time_s
    (1, "paper_dsrnn", 5, 70, 30, None, None, 0, 12.58),
    (1, "paper_v1", 5, 82, 18, None, 18, 0, 10.13),
    (1, "paper_dsrnn", 10, 54, 46, None, None, 0, 13.06),
    (1, "paper_v1", 10, 68, 32, None, 12, 0, 11.93),
    (1, "paper_dsrnn", 17, 40, 60, None, None, 0, 15.05),
    (1, "paper_v1", 17, 46, 54, None, 10, 0, 12.07),
    (2, "paper_soadrl", "2-7", 60, 36, 4, None, 0, None),
    (2, "paper_v2", 5, 90, 8, 2, 10, 0, 11.44),
    (2, "paper_soadrl", "2-7", 60, 36, 2, None, 0, None),
    (2, "paper_v2", 10, 62, 24, 14, 12, 0, 19.0),
]

CELLS = {
    # v1_ppo: the V1 of sessions 3-14, trained by PPO after imitation; v1_offset: V1's network also
    # reading the hands-handle offset (docs/policy.md, sessions 11 and 15).
    1: [(model, "circle_crossing", h) for model in ("dsrnn", "v1", "v1_ppo", "v1_offset") for h in (5, 10, 17)],
    # Table 2's scenes: SOADRL's (its baseline) static obstacles among crossing humans, i.e. the
    # ward hall with furniture; V1, blind to the map, measures what V2's lidar edge adds. V2 in
    # the corridor too, the scene, which defeats even the privileged teacher (docs/world.md).
    2: [("v1", "ward_crossing", h) for h in (5, 10)] + [("v2", "ward_crossing", h) for h in (5, 10)]
    + [("v2", "hospital_corridor", h) for h in (5, 10)],
}
PATIENT_MODELS = ("coupled", "paper")
CROWD_SETTINGS = {"reacts": True, "ignores": False}


def paper_rows(table: int) -> list[dict]:
    rows = []
    for t, model, humans, success, dynamic, static, contact, timeout, nav in PAPER_ROWS:
        if t != table:
            continue
        rate = lambda v: None if v is None else v / 100.0  # noqa: E731
        rows.append({
            "table": t, "model": model, "humans": humans, "patient_model": "paper_eq7", "crowd": "NA", "episodes": 50,
            "success": rate(success), "collision_dynamic": rate(dynamic), "collision_static": rate(static),
            "contact_loss": rate(contact), "timeout": rate(timeout), "nav_time_s": nav,
            "success_paper_counting": rate(success),  # the paper's success column is in its own counting
        })
    return rows


def measure_cell(
    model: str, scenario_name: str, humans: int, patient_model: str, crowd: str, episodes: int, seed: int
) -> dict:
    """One measured cell on the fast world, in both countings of success (module docstring);
    raises ConfigError if the model's checkpoint is missing."""
    from conav_drake.evaluate import run_episodes, summarize
    from conav_drake.policy.runner import load_any_policy, scenario_for_policy
    from conav_drake.world.config import scenario_config
    from conav_drake.world.world import CoNavWorld

    def summary_of(contact_loss_ends_episode: bool) -> dict:
        scenario = scenario_config(scenario_name, humans=humans, patient_model=patient_model,
                                   crowd_reacts=CROWD_SETTINGS[crowd], contact_loss_ends_episode=contact_loss_ends_episode)
        world = CoNavWorld(scenario_for_policy(scenario, model), min(64, episodes), seed=seed)
        return summarize(run_episodes(world, load_any_policy(model, world), episodes))

    summary, going_on = summary_of(True), summary_of(False)
    metrics = summary["metrics"]
    row = {"model": model, "scenario": scenario_name, "humans": humans, "patient_model": patient_model, "crowd": crowd,
           "episodes": episodes}
    row.update({key: metrics[key] for key in RATE_FIELDS})
    row["nav_time_s"] = metrics["nav_time_s"]
    row["success_paper_counting"] = going_on["metrics"]["success_paper_counting"]
    row["ci95"] = {key: summary["ci95"][key] for key in RATE_FIELDS + ("nav_time_s",)}
    row["ci95"]["success_paper_counting"] = going_on["ci95"]["success_paper_counting"]
    return row


def reproduce(
    table: int,
    episodes: int = 500,
    seed: int = 0,
    models: tuple[str, ...] | None = None,
    progress: bool = True,
    crowds: tuple[str, ...] = tuple(CROWD_SETTINGS),
):
    """Measured rows for the table's cells, then the paper's rows. Returns (rows, skipped notes)."""
    from tqdm import tqdm

    if table not in CELLS:
        raise ConfigError(f"table: must be one of {sorted(CELLS)}, got {table!r}")
    unknown = [c for c in crowds if c not in CROWD_SETTINGS]
    if unknown:
        raise ConfigError(f"crowd: must be among {list(CROWD_SETTINGS)}, got {unknown}")
    measured_here = sorted({model for model, _, _ in CELLS[table]})
    if models is not None and not set(models) <= set(measured_here):
        raise ConfigError(f"models: table {table} measures {measured_here}, got {sorted(set(models) - set(measured_here))}")
    cells = [c for c in CELLS[table] if models is None or c[0] in models]
    rows, skipped = [], []
    missing = set()
    work = [(c, crowd, p) for c in cells for crowd in crowds for p in PATIENT_MODELS]
    for (model, scenario, humans), crowd, patient in tqdm(work, desc=f"table {table}", disable=not progress):
        if model in missing:
            continue
        try:
            row = measure_cell(model, scenario, humans, patient, crowd, episodes, seed)
        except ConfigError as error:
            if "no shipped" not in str(error):
                raise
            missing.add(model)
            skipped.append(f"{model}: {error}")
            continue
        rows.append({"table": table, **row})
    return rows + paper_rows(table), skipped


def _pct(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "NA"
    return f"{100 * value:.1f}"


def _with_interval(row: dict, key: str) -> str:
    """A rate in percent, with its 95 % interval where the row was measured."""
    if "ci95" not in row:
        return _pct(row[key])
    low, high = row["ci95"][key]
    return f"{_pct(row[key])} [{_pct(low)}, {_pct(high)}]"


def paper_row_for(row: dict, rows: list[dict]) -> dict | None:
    """The paper's row for a measured one: the same table and humans, and the model's family
    (`v1_ppo` and `v1_offset` are V1s)."""
    family = "paper_" + str(row["model"]).split("_")[0]
    return next((r for r in rows if r["model"] == family and r["table"] == row.get("table") and r["humans"] == row["humans"]),
                None)


def _paper_text(paper: dict | None) -> str:
    if paper is None:
        return ""
    return " / ".join(_pct(paper[key]) for key in ("success", "collision_dynamic", "collision_static", "contact_loss"))


def markdown_table(rows: list[dict]) -> str:
    """Every row, the paper's own last; each measured row also gives the paper's figures for its
    model and human count beside it."""
    header = (
        "| model | scenario | humans | patient | crowd | episodes | success % | dyn. collision % | static collision % "
        "| contact loss % | timeout % | nav time s | success %, paper's counting "
        "| paper: success / dyn. / static collision / contact loss % |"
    )
    lines = [header, "|" + "---|" * 14]
    for r in rows:
        paper = None if str(r["model"]).startswith("paper_") else paper_row_for(r, rows)
        nav = r["nav_time_s"]
        nav_text = "NA" if nav is None or (isinstance(nav, float) and math.isnan(nav)) else f"{nav:.2f}"
        success, paper_counting = (_with_interval(r, key) for key in ("success", "success_paper_counting"))
        lines.append(
            f"| {r['model']} | {r.get('scenario', 'paper')} | {r['humans']} | {r['patient_model']} | {r['crowd']} | {r['episodes']} | {success} | "
            f"{_pct(r['collision_dynamic'])} | {_pct(r['collision_static'])} | {_pct(r['contact_loss'])} | "
            f"{_pct(r['timeout'])} | {nav_text} | {paper_counting} | {_paper_text(paper)} |"
        )
    return "\n".join(lines)

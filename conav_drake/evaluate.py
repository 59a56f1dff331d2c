"""Episodes -> metrics tables: run a policy for K episodes, summarise as the paper's Tables 1-2.

Episodes are counted in the order they start (episode ids), never in the order they finish, so a
batch does not over-represent short episodes (collisions) when it stops at K. Rates come with
Wilson 95% intervals, navigation time (over successes, as the paper) with a Student-t interval.

Two countings of success. Ours (`success`): the goal reached with no collision, no timeout and
contact kept throughout; the outcome rates are exclusive and sum to one. The paper's
(`success_paper_counting`): the goal reached with no collision or timeout, whether or not contact
was lost on the way (its Table 1 reports contact loss beside success, and its V1 row at 5 humans
sums to 118 %). The paper's counting is only measurable in episodes that go on after a contact
loss (`RewardConfig.contact_loss_ends_episode` false); it is NaN when some episode ended at one.
"""

from __future__ import annotations

import math

import numpy as np

from conav_drake.world.reward import CONTACT_LOSS, OUTCOME_NAMES, RUNNING, SUCCESS

RATE_KEYS = ("success", "collision_dynamic", "collision_static", "contact_loss", "timeout")
EPISODE_KEYS = ("nav_time_s", "path_length_m", "min_human_distance_m", "intimate_share", "mean_jerk_mps3")
# What run_episodes records besides the outcome: the metrics and whether contact was lost.
RECORD_KEYS = (*EPISODE_KEYS, "contact_lost")


def run_episodes(world, policy, episodes: int, progress: bool = False, seed: int | None = None) -> dict[str, np.ndarray]:
    """Runs `episodes` episodes (the first K to start after a reset of `world`, re-seeded with
    `seed` when given, as the Drake engine's `episode_world` does); per-episode arrays: the
    world's outcome, EPISODE_KEYS and `contact_lost` (1 where the episode lost contact at some
    step, also when it went on)."""
    from tqdm import tqdm

    records = {key: np.full(episodes, np.nan) for key in RECORD_KEYS}
    outcome = np.full(episodes, RUNNING)
    obs = world.reset(seed=seed)
    first_id = int(world.episode_id.min())  # not 0 when the world was reset before
    bar = tqdm(total=episodes, desc="episodes", disable=not progress, leave=False)
    while np.any(outcome == RUNNING):
        obs, _reward, terminated, truncated, info = world.step(policy(obs))
        ended = terminated | truncated
        policy.reset(ended)
        ids = info["episode_id"] - first_id
        counted = ended & (ids < episodes)
        if counted.any():
            rows, target = np.flatnonzero(counted), ids[counted]
            outcome[target] = info["outcome"][rows]
            for key in RECORD_KEYS:
                records[key][target] = info[key][rows]
            bar.update(len(rows))
    bar.close()
    records["outcome"] = outcome
    return records


def run_episodes_from_drake_starts(scenario, policy: str, episodes: int, seed: int, safety_layer: bool = False,
                                   workers: int = 1, progress: bool = False) -> dict[str, np.ndarray]:
    """Episode k alone in the one-episode world seeded seed + k (the starts the Drake engine
    draws, `diagram.episode_world`), for k < episodes, in `workers` processes; per-episode arrays
    as `run_episodes`. `policy` is what `--policy` takes; `safety_layer` puts the filter and the
    stop in front of it (`world_adapter.behind_safety_layer`). Each episode depends only on its
    seed, so the arrays do not depend on `workers`."""
    from tqdm import tqdm

    from conav_drake.parallel import process_map

    tasks = ((scenario, policy, seed + k, safety_layer) for k in range(episodes))
    per_episode = list(tqdm(process_map(_episode_from_drake_start, tasks, workers), total=episodes,
                            desc="episodes", disable=not progress, leave=False))
    return {key: np.concatenate([records[key] for records in per_episode]) for key in per_episode[0]}


def _episode_from_drake_start(task) -> dict[str, np.ndarray]:
    """One episode of run_episodes_from_drake_starts, task = (scenario, policy, seed, safety_layer)."""
    import torch

    from conav_drake.control.world_adapter import behind_safety_layer
    from conav_drake.policy.runner import load_any_policy
    from conav_drake.world.world import CoNavWorld

    torch.set_num_threads(1)  # small networks: one thread each, the workers are the parallelism
    scenario, policy_name, seed, safety_layer = task
    world = CoNavWorld(scenario, 1, seed=seed)
    policy = load_any_policy(policy_name, world)
    if safety_layer:
        policy = behind_safety_layer(policy, world, scenario)
    return run_episodes(world, policy, 1, seed=seed)


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial rate."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return (low, high)


def mean_interval(values: np.ndarray) -> tuple[float, tuple[float, float]]:
    """Mean and Student-t 95% interval (nan when empty)."""
    from scipy import stats

    values = values[np.isfinite(values)]
    if len(values) == 0:
        return math.nan, (math.nan, math.nan)
    mean = float(values.mean())
    if len(values) == 1:
        return mean, (math.nan, math.nan)
    half = float(stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / math.sqrt(len(values)))
    return mean, (mean - half, mean + half)


def outcome_in_our_counting(records: dict[str, np.ndarray]) -> np.ndarray:
    """Each episode's outcome in our counting: one that lost contact and went on (the paper's
    counting) is a contact loss, whatever followed."""
    outcome = records["outcome"]
    lost = records.get("contact_lost", np.zeros(len(outcome))) > 0
    return np.where(lost, CONTACT_LOSS, outcome)


def summarize(records: dict[str, np.ndarray]) -> dict:
    """{"metrics": ..., "ci95": ..., "episodes": K}; rates as fractions, in both countings of
    success (module docstring). `records` may lack `contact_lost`: the Drake engine's, whose
    episodes end at a contact loss (`diagram.episode_world` refuses contact_loss_ends_episode false)."""
    world_outcome = records["outcome"]
    n = len(world_outcome)
    outcome = outcome_in_our_counting(records)
    metrics, ci = {}, {}

    def rate(key: str, hits: np.ndarray, measurable: bool = True) -> None:
        count = int(np.sum(hits))
        metrics[key] = count / n if n and measurable else math.nan
        ci[key] = list(wilson_interval(count, n)) if measurable else [math.nan, math.nan]

    for key in RATE_KEYS:
        rate(key, outcome == OUTCOME_NAMES.index(key))
    rate("success_paper_counting", world_outcome == SUCCESS, measurable=not np.any(world_outcome == CONTACT_LOSS))
    success = outcome == SUCCESS
    metrics["nav_time_s"], interval = mean_interval(records["nav_time_s"][success])
    ci["nav_time_s"] = list(interval)
    for key in EPISODE_KEYS[1:]:
        metrics[key], interval = mean_interval(records[key])
        ci[key] = list(interval)
    return {"metrics": metrics, "ci95": ci, "episodes": n}


def to_json(summary: dict) -> str:
    """The summary as strict JSON: undefined values (e.g. nav time without successes) become null."""
    import json

    def clean(value):
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v) for v in value]
        return value

    return json.dumps(clean(summary), indent=2, allow_nan=False) + "\n"


_ROWS = (
    ("Success rate (%)", "success", 100.0),
    ("Success, paper's counting (%)", "success_paper_counting", 100.0),
    ("Dynamic collision rate (%)", "collision_dynamic", 100.0),
    ("Static collision rate (%)", "collision_static", 100.0),
    ("Contact loss rate (%)", "contact_loss", 100.0),
    ("Timeout rate (%)", "timeout", 100.0),
    ("Navigation time (s)", "nav_time_s", 1.0),
    ("Min. human distance (m)", "min_human_distance_m", 1.0),
    ("Steps in intimate zone (%)", "intimate_share", 100.0),
    ("Path length (m)", "path_length_m", 1.0),
    ("Mean jerk (m/s^3)", "mean_jerk_mps3", 1.0),
)


def format_table(summary: dict, title: str) -> str:
    """A plain-text table: metric, value, 95% interval."""
    lines = [title, f"{'metric':<28} {'value':>8}   95% CI"]
    for label, key, scale in _ROWS:
        if key == "success_paper_counting" and not math.isfinite(summary["metrics"][key]):
            continue  # not measurable: some episode ended at its contact loss
        value = summary["metrics"][key] * scale
        low, high = (v * scale for v in summary["ci95"][key])
        lines.append(f"{label:<28} {value:>8.2f}   [{low:.2f}, {high:.2f}]")
    lines.append(f"episodes: {summary['episodes']}")
    return "\n".join(lines)


def drake_episode_record(result: dict) -> dict:
    """One Drake episode (conav_drake.diagram.run_episode) in the fast world's record fields."""
    metrics = result["metrics"]
    velocity = result["logs"]["robot_state"].data()[2:].T
    dt = result["built"].world.config.dt_s
    acceleration = np.diff(velocity, axis=0) / dt
    jerk = np.linalg.norm(np.diff(acceleration, axis=0), axis=1) / dt
    return {
        "outcome": OUTCOME_NAMES.index(metrics["outcome"]),
        "nav_time_s": metrics["nav_time_s"],
        "path_length_m": metrics["path_length_m"],
        "min_human_distance_m": metrics["min_human_distance_m"],
        "intimate_share": metrics["intimate_share"],
        "mean_jerk_mps3": float(jerk.mean()) if len(jerk) else math.nan,
    }


ESTIMATE_ERROR_KEYS = ("patient_position_rmse_m", "gait_velocity_rmse_mps", "patient_along_track_error_m")


def run_drake_episodes(config, episodes: int, progress: bool = False, workers: int = 1) -> tuple[dict[str, np.ndarray], dict]:
    """Runs Drake episodes with seeds config.seed .. config.seed + K - 1, in `workers` processes.

    Returns per-episode arrays (as `run_episodes`) and diagram-only figures: the filter's
    intervention rate per tick, the real-time factor, the per-stage tick latency p99 (ms, the
    largest episode p99), the control chain's p99 over all ticks (ms) and the in-loop patient
    estimate's errors (episode means of run_episode's RMSEs and along-track error; NaN where
    nothing was tracked or the perception is the ground truth's). Each episode depends
    only on its seed, so the outcomes do not depend on `workers`; the timings are each process's
    own, measured while the other workers load the machine.
    """
    from tqdm import tqdm

    from conav_drake.parallel import process_map

    records = {key: np.full(episodes, np.nan) for key in EPISODE_KEYS}
    records["outcome"] = np.full(episodes, RUNNING)
    interventions = ticks = 0
    sim_time = wall_time = 0.0
    latencies: dict[str, list[float]] = {}
    chain_ms: list[float] = []
    estimate_errors = {key: [] for key in ESTIMATE_ERROR_KEYS}
    tasks = ((config, k) for k in range(episodes))
    outcomes = process_map(_drake_episode, tasks, workers)
    for k, (record, metrics) in enumerate(tqdm(outcomes, total=episodes, desc="drake episodes",
                                               disable=not progress, leave=False)):
        for key, value in record.items():
            records[key][k] = value
        interventions += metrics["filter_interventions"]
        ticks += metrics["steps"]
        sim_time += metrics["simulated_time_s"]
        wall_time += metrics["wall_time_s"]
        for stage, value in metrics["tick_latency_ms"].items():
            latencies.setdefault(stage, []).append(value)
        chain_ms.extend(metrics["control_chain_ms"])
        for key, values in estimate_errors.items():
            values.append(metrics[key])
    extra = {
        "intervention_rate": interventions / ticks if ticks else math.nan,
        "real_time_factor": sim_time / wall_time if wall_time > 0 else math.nan,
        "tick_latency_p99_ms": {stage: float(np.max(values)) for stage, values in latencies.items()},
        # lidar -> detector -> EKF -> policy -> filter per control tick, p99 over every episode's ticks
        "control_chain_p99_ms": float(np.percentile(chain_ms, 99)) if chain_ms else math.nan,
        **{key: mean_interval(np.array(values))[0] for key, values in estimate_errors.items()},
    }
    return records, extra


_POOLED_METRICS = ("filter_interventions", "steps", "simulated_time_s", "wall_time_s", "tick_latency_ms", "control_chain_ms",
                   *ESTIMATE_ERROR_KEYS)


def _drake_episode(task) -> tuple[dict, dict]:
    """Episode k of a CoNavDiagramConfig, task = (config, k): its record and the metrics
    run_drake_episodes pools (plain data, so a worker process can send them back)."""
    import dataclasses

    import torch

    from conav_drake.diagram import run_episode

    torch.set_num_threads(1)  # small networks: one thread each, the workers are the parallelism
    config, k = task
    result = run_episode(dataclasses.replace(config, seed=config.seed + k))
    return drake_episode_record(result), {key: result["metrics"][key] for key in _POOLED_METRICS}

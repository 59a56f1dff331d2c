"""Safety-layer ablation: a grid of {policy} x {filter} x {stop} x {humans} x {scenario} cells.

Each cell runs `episodes` episodes of the fast world with the policy, optionally the OSQP safety
filter and optionally the Fig. 8 safety stop stacked on it, and summarises them with the shared
metrics (conav_drake.evaluate). Every cell of one (scenario, humans) pair uses the same world seed,
so all arms face the same episode starts (common random numbers); a cell's result depends only on
its own settings, never on which worker ran it or in what order, so any pool size, and Ray, give
the same numbers.

Policies: the scripted `straight` and `orca`, the privileged `guide` and `patient_follow` (they
read the true humans and hands: V1's imitation teacher and its patient-following half, reference
arms for what a policy could do), the CasADi `mpc`, and the learned `v1`, `v2`,
`dsrnn`, `v1_deploy`, `v1_offset`, `v1_ppo`, `v1_layer`: the shipped models (models/policies/, found from any working directory), or
the checkpoints AblationConfig.checkpoints names. A learned arm whose checkpoint does not exist
stops the whole run before any cell starts, with an error naming the policy and the path (no
partial grid that silently lacks an arm).

Static margins: the fast world ends an episode as a static collision at reward.static_distance_m
(0.3 m, Eq. 6), so a filter or MPC whose obstacle_margin_m is not above it would steer the robot
into that range. The defaults here are 0.35 m (the scenarios' 0.3 m plus SafetyFilterConfig's
0.05 m, as SafetyFilterConfig.for_scenario), and a grid whose margins are not above a scenario's
static distance, or whose filter tick differs from the scenario's, stops before any cell starts.

The stop arm stops at stop.stop_distance_m (0.20 m by default here, not the paper's 0.25 m): the
fast world ends an episode as a contact loss the moment d_pr exceeds 0.25 m, so a stop at exactly
0.25 m could never act before the loss; 0.20 m is the paper's rule with a 5 cm margin.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from pathlib import Path
from typing import Literal

import numpy as np

from conav_drake.config import ConfigError, check_range, check_seed, to_dict
from conav_drake.control.mpc import MpcConfig
from conav_drake.control.safety_filter import SafetyFilterConfig
from conav_drake.control.safety_stop import SafetyStopConfig, stop_before_contact_loss
from conav_drake.control.world_adapter import EKF_POSITION_AGE_S, EKF_TICK_GAIN
from conav_drake.policy.shipped import SHIPPED_MODELS, shipped_checkpoint
from conav_drake.world.config import MAX_HUMANS, RewardConfig

SCRIPTED = ("straight", "orca", "guide", "patient_follow")
LEARNED = SHIPPED_MODELS
POLICIES = SCRIPTED + ("mpc",) + LEARNED
SCENARIOS = ("circle_crossing", "hospital_corridor", "ward_crossing")
# At most this many filter solve times per cell are kept for the histogram.
_SOLVE_TIME_SAMPLES = 20_000
# The shipped scenarios' static-collision distance (0.3 m) plus the filter's own obstacle margin,
# as SafetyFilterConfig.for_scenario sets it.
_STATIC_MARGIN_M = RewardConfig.static_distance_m + SafetyFilterConfig.obstacle_margin_m


@dataclasses.dataclass
class AblationConfig:
    policies: list[str] = dataclasses.field(default_factory=lambda: ["straight", "orca", "mpc"])
    # "off" or a key of filter_variants.
    filters: list[str] = dataclasses.field(default_factory=lambda: ["off", "osqp"])
    stops: list[Literal["off", "on"]] = dataclasses.field(default_factory=lambda: ["off", "on"])
    humans: list[int] = dataclasses.field(default_factory=lambda: [5, 10, 17])
    scenarios: list[str] = dataclasses.field(default_factory=lambda: ["circle_crossing", "hospital_corridor"])
    episodes: int = 500
    # Fewer (or more) episodes for some policies, e.g. {mpc: 100}: the MPC costs ~10 ms per tick.
    episodes_per_policy: dict[str, int] = dataclasses.field(default_factory=dict)
    batch: int = 50  # episodes simulated at once in a cell
    seed: int = 0
    workers: int = 2  # local processes; cells are the unit of work
    human_source: Literal["truth", "belief"] = "truth"
    # The filter's gait velocity: the observation's through a first-order lag of this gain per tick
    # (world_adapter.GaitVelocityEstimate; the default is the diagram EKF's, 1 the raw observation).
    gait_velocity_gain: float = EKF_TICK_GAIN
    # The filter reads the hands where they were this long ago (the diagram's EKF estimate is held at
    # its last scan; world_adapter.EKF_POSITION_AGE_S); 0: where they are.
    patient_position_age_s: float = EKF_POSITION_AGE_S
    # Overrides every scenario's crowd.react_to_robot (None: the scenario's own, DS-RNN's False).
    crowd_reacts: bool | None = None
    filter_variants: dict[str, SafetyFilterConfig] = dataclasses.field(
        default_factory=lambda: {"osqp": SafetyFilterConfig(obstacle_margin_m=_STATIC_MARGIN_M)}
    )
    stop: SafetyStopConfig = dataclasses.field(default_factory=stop_before_contact_loss)
    mpc: MpcConfig = dataclasses.field(default_factory=lambda: MpcConfig(obstacle_margin_m=_STATIC_MARGIN_M))
    # A checkpoint path per learned policy (relative paths from the working directory); a learned
    # policy not listed runs its shipped model.
    checkpoints: dict[str, str] = dataclasses.field(default_factory=dict)
    output_dir: str = "runs/ablation"

    def __post_init__(self) -> None:
        for name, allowed, values in (
            ("policies", POLICIES, self.policies),
            ("scenarios", SCENARIOS, self.scenarios),
            ("filters", ("off", *self.filter_variants), self.filters),
        ):
            if not values:
                raise ConfigError(f"{name}: must list at least one of {list(allowed)}")
            for value in values:
                if value not in allowed:
                    raise ConfigError(f"{name}: {value!r} is not one of {list(allowed)}")
        if not self.stops or not self.humans:
            raise ConfigError("stops and humans: must not be empty")
        for name in ("policies", "scenarios", "filters", "stops", "humans"):
            values = list(getattr(self, name))
            repeated = sorted({repr(v) for v in values if values.count(v) > 1})
            if repeated:  # a repeated value would run its cells twice and list them twice
                raise ConfigError(f"{name}: each value once, got {', '.join(repeated)} more than once")
        if "off" in self.filter_variants:
            raise ConfigError("filter_variants: 'off' is reserved for the unfiltered arm")
        for i, count in enumerate(self.humans):
            check_range(f"humans[{i}]", count, 0, MAX_HUMANS)
        check_range("episodes", self.episodes, 1, 10**7)
        for name, count in self.episodes_per_policy.items():
            if name not in POLICIES:
                raise ConfigError(f"episodes_per_policy: {name!r} is not one of {list(POLICIES)}")
            if name not in self.policies:  # a count for an arm that does not run is a slip
                raise ConfigError(f"episodes_per_policy: {name!r} is not in policies {list(self.policies)}")
            check_range(f"episodes_per_policy.{name}", count, 1, 10**7)
        check_seed("seed", self.seed)
        check_range("batch", self.batch, 1, 4096)
        check_range("workers", self.workers, 1, 256)
        check_range("gait_velocity_gain", self.gait_velocity_gain, 1e-6, 1.0)
        check_range("patient_position_age_s", self.patient_position_age_s, 0.0, 0.25)

        for name, path in self.checkpoints.items():
            if name not in LEARNED:
                raise ConfigError(f"checkpoints: {name!r} is not one of {list(LEARNED)}")
            if not str(path).endswith(".safetensors"):
                raise ConfigError(f"checkpoints.{name}: must be a .safetensors policy checkpoint, got {path!r}")
            if name not in self.policies:
                raise ConfigError(f"checkpoints.{name}: {name!r} is not in policies {list(self.policies)}, so it would "
                                  "not run; add it there or drop the checkpoint")

    def checkpoint_of(self, policy: str) -> Path:
        """The checkpoint the learned `policy` runs: the one `checkpoints` names, else the shipped model."""
        return Path(self.checkpoints[policy]) if policy in self.checkpoints else shipped_checkpoint(policy)

    def check_checkpoints(self) -> None:
        """Raises ConfigError for a learned policy in `policies` whose checkpoint file is missing, or
        whose named checkpoint is another network variant than the shipped model it stands for."""
        from conav_drake.policy.runner import policy_variant

        for name in self.policies:
            if name in LEARNED and not self.checkpoint_of(name).is_file():
                raise ConfigError(
                    f"policies: the checkpoint for {name!r} does not exist yet ({self.checkpoint_of(name)}); "
                    f"train it (conav train) or remove {name!r} from policies"
                )
        for name, path in self.checkpoints.items():
            found, shipped = policy_variant(path), policy_variant(name)
            if found != shipped:
                raise ConfigError(f"checkpoints.{name}: {path} is a {found} network, not the {shipped} that "
                                  f"{name!r} is; its results would carry the wrong label")

    def check_scenarios(self) -> None:
        """Raises ConfigError where a filter variant or the MPC would let the robot into a scenario's
        static-collision distance, or a filter variant's tick is not the scenario's."""
        from conav_drake.world.config import scenario_config

        for name in self.scenarios:
            scenario = scenario_config(name)
            static = scenario.reward.static_distance_m
            layers = [(f"filter_variants.{key}", variant) for key, variant in self.filter_variants.items()
                      if key in self.filters]
            if "mpc" in self.policies:
                layers.append(("mpc", self.mpc))
            for field, config in layers:
                if config.obstacle_margin_m <= static:
                    raise ConfigError(
                        f"{field}.obstacle_margin_m: {config.obstacle_margin_m} m is not above {name}'s static "
                        f"collision distance (reward.static_distance_m = {static} m), so it would steer the robot "
                        f"into a static collision; use e.g. {SafetyFilterConfig.for_scenario(scenario).obstacle_margin_m:g}"
                    )
                if not math.isclose(config.dt_s, scenario.dt_s):
                    raise ConfigError(f"{field}.dt_s: {config.dt_s} s is not {name}'s control tick ({scenario.dt_s} s)")


@dataclasses.dataclass(frozen=True)
class Cell:
    scenario: str
    humans: int
    policy: str
    filter: str
    stop: str
    episodes: int

    @property
    def label(self) -> str:
        return f"{self.policy}|filter={self.filter}|stop={self.stop}"


def cells_of(config: AblationConfig) -> list[Cell]:
    """The grid in a fixed order: scenario, humans, policy, filter, stop."""
    return [
        Cell(scenario, humans, policy, filter_name, stop, config.episodes_per_policy.get(policy, config.episodes))
        for scenario, humans, policy, filter_name, stop in itertools.product(
            config.scenarios, config.humans, config.policies, config.filters, config.stops
        )
    ]


def run_cell(config: AblationConfig, cell: Cell) -> dict:
    """Runs one cell; returns its metrics and the safety layer's statistics (plain data)."""
    from conav_drake.control.world_adapter import FilterLayer, MpcPolicy, SafetyStack, StopLayer
    from conav_drake.evaluate import run_episodes, summarize
    from conav_drake.policy.checkpoint import load_policy
    from conav_drake.policy.runner import LearnedPolicy, scenario_for_policy
    from conav_drake.world.config import scenario_config
    from conav_drake.world.policies import make_policy
    from conav_drake.world.world import CoNavWorld

    start = time.perf_counter()
    scenario = scenario_config(cell.scenario, humans=cell.humans, crowd_reacts=config.crowd_reacts)
    if cell.policy in LEARNED:
        scenario = scenario_for_policy(scenario, str(config.checkpoint_of(cell.policy)))
    world = CoNavWorld(scenario, min(config.batch, cell.episodes), seed=config.seed)
    if cell.policy == "mpc":
        policy = MpcPolicy(world, config.mpc, config.human_source)
    elif cell.policy in LEARNED:
        network, _metadata = load_policy(config.checkpoint_of(cell.policy))
        policy = LearnedPolicy(network, world.num_envs, scenario.humans)  # the action mean
    else:
        policy = make_policy(cell.policy, world)
    filter_layer = None
    if cell.filter != "off":
        filter_layer = FilterLayer(world, config.filter_variants[cell.filter], config.human_source,
                                   config.gait_velocity_gain, config.patient_position_age_s)
    stop_layer = StopLayer(world, config.stop) if cell.stop == "on" else None
    records = run_episodes(world, SafetyStack(policy, filter_layer, stop_layer), cell.episodes)
    summary = summarize(records)
    # The grid counts success our way; the paper's counting needs episodes that go on after a
    # contact loss (conav evaluate --contact-loss continues), so it is left out here.
    ours = [key for key in summary["metrics"] if key != "success_paper_counting"]
    result = {
        "cell": dataclasses.asdict(cell),
        "metrics": {key: summary["metrics"][key] for key in ours},
        "ci95": {key: summary["ci95"][key] for key in ours},
        "episodes": summary["episodes"],
        "wall_s": time.perf_counter() - start,
    }
    if filter_layer is not None:
        times_us = np.asarray(filter_layer.solve_times_s) * 1e6
        result["filter"] = {
            **filter_layer.stats(),
            "solve_median_us": float(np.median(times_us)) if len(times_us) else math.nan,
            "solve_p99_us": float(np.percentile(times_us, 99)) if len(times_us) else math.nan,
            "solve_times_us": times_us[:_SOLVE_TIME_SAMPLES].round(2).tolist(),
        }
    if stop_layer is not None:
        result["stop"] = stop_layer.stats()
    if cell.policy == "mpc":
        result["mpc"] = policy.stats()
    return result


def _run_cell_star(args) -> dict:
    return run_cell(*args)


def run_grid(config: AblationConfig, progress: bool = True, ray_address: str | None = None) -> list[dict]:
    """All cells: on a local process pool of config.workers processes (in-process for 1), or as
    Ray tasks when `ray_address` is given ("local" starts a private Ray instance with
    config.workers CPUs; anything else is the address of a running cluster whose workers can
    import conav_drake). Results come back in grid order either way."""
    from tqdm import tqdm

    config.check_checkpoints()
    config.check_scenarios()
    cells = cells_of(config)
    bar = tqdm(total=sum(c.episodes for c in cells), desc="ablation episodes", unit="ep", disable=not progress)
    results = {}

    def collect(output: dict) -> None:
        cell = Cell(**output["cell"])
        results[cell] = output
        bar.update(cell.episodes)
        bar.set_postfix_str(f"{len(results)}/{len(cells)} cells")

    try:
        if ray_address is not None:
            _run_on_ray(config, cells, ray_address, collect)
        else:
            from conav_drake.parallel import process_map

            for output in process_map(_run_cell_star, ((config, cell) for cell in cells), config.workers,
                                      ordered=False):
                collect(output)
    finally:
        bar.close()
    return [results[cell] for cell in cells]


def _run_on_ray(config: AblationConfig, cells: list[Cell], address: str, collect) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError("ray: --ray needs the optional Ray extra (pip install 'conav-drake[ray]')") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address == "local":
            ray.init(num_cpus=config.workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(_run_cell_star)
        pending = [task.remote((config, cell)) for cell in cells]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            collect(ray.get(done[0]))
    finally:
        if started_here:
            ray.shutdown()


# --- reporting ------------------------------------------------------------------------------------
def filter_effects(results: list[dict]) -> list[dict]:
    """For each cell with a filter: collisions and success against the same arm without it."""
    index = {Cell(**r["cell"]): r for r in results}
    effects = []
    for cell, result in index.items():
        if cell.filter == "off":
            continue
        base = index.get(dataclasses.replace(cell, filter="off"))
        if base is None:
            continue
        m, b = result["metrics"], base["metrics"]
        collisions = m["collision_dynamic"] + m["collision_static"]
        base_collisions = b["collision_dynamic"] + b["collision_static"]
        effects.append(
            {
                **dataclasses.asdict(cell),
                "collisions_off": base_collisions,
                "collisions_on": collisions,
                "collision_reduction": (base_collisions - collisions) / base_collisions if base_collisions else math.nan,
                "success_change_points": 100.0 * (m["success"] - b["success"]),
                "contact_loss_on": m["contact_loss"],
            }
        )
    return effects


def _pct(value: float) -> str:
    return "nan" if value is None or not math.isfinite(value) else f"{100 * value:.1f}"


def markdown_tables(results: list[dict], effects: list[dict]) -> str:
    lines = [
        ("| scenario | humans | policy | filter | stop | episodes | success % | dyn. coll. % | static coll. % "
         "| contact loss % | timeout % | nav. time s | interventions % | filter solve p50 / p99 us |"),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        c, m = r["cell"], r["metrics"]
        f = r.get("filter")
        solve = f"{f['solve_median_us']:.0f} / {f['solve_p99_us']:.0f}" if f and math.isfinite(f["solve_median_us"]) else "-"
        nav = f"{m['nav_time_s']:.1f}" if math.isfinite(m["nav_time_s"]) else "nan"
        lines.append(
            f"| {c['scenario']} | {c['humans']} | {c['policy']} | {c['filter']} | {c['stop']} | {r['episodes']} "
            f"| {_pct(m['success'])} | {_pct(m['collision_dynamic'])} | {_pct(m['collision_static'])} "
            f"| {_pct(m['contact_loss'])} | {_pct(m['timeout'])} | {nav} "
            f"| {_pct(f['intervention_rate']) if f else '-'} | {solve} |"
        )
    lines += [
        "",
        "Filter effect (same arm, filter on vs off):",
        "",
        ("| scenario | humans | policy | filter | stop | collisions off % | collisions on % | reduction % "
         "| success change (points) | contact loss on % |"),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in effects:
        lines.append(
            f"| {e['scenario']} | {e['humans']} | {e['policy']} | {e['filter']} | {e['stop']} "
            f"| {_pct(e['collisions_off'])} | {_pct(e['collisions_on'])} | {_pct(e['collision_reduction'])} "
            f"| {e['success_change_points']:+.1f} | {_pct(e['contact_loss_on'])} |"
        )
    return "\n".join(lines) + "\n"


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_plots(results: list[dict], directory: Path) -> list[Path]:
    """success vs collision per arm, intervention rate per arm, filter solve-time histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    scenarios = sorted({r["cell"]["scenario"] for r in results})
    fig, axes = plt.subplots(1, len(scenarios), figsize=(6 * len(scenarios), 5), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios):
        for r in (r for r in results if r["cell"]["scenario"] == scenario):
            c, m = r["cell"], r["metrics"]
            collisions = 100 * (m["collision_dynamic"] + m["collision_static"])
            marker = {"off": "o", "on": "s"}[c["stop"]]
            color = "tab:blue" if c["filter"] == "off" else "tab:orange"
            ax.scatter(collisions, 100 * m["success"], marker=marker, color=color)
            ax.annotate(f"{c['policy']} {c['humans']}h", (collisions, 100 * m["success"]), fontsize=6)
        ax.set_xlabel("collision rate (dynamic + static) %")
        ax.set_ylabel("success rate %")
        ax.set_title(f"{scenario}: blue = no filter, orange = filter; o = no stop, s = stop", fontsize=9)
    paths.append(_save(fig, directory / "success_vs_collision.png"))

    filtered = [r for r in results if "filter" in r]
    if filtered:
        fig, ax = plt.subplots(figsize=(max(6, 0.4 * len(filtered)), 4))
        labels = [f"{r['cell']['scenario'][:8]} {r['cell']['humans']}h {r['cell']['policy']} stop={r['cell']['stop']}"
                  for r in filtered]
        ax.bar(range(len(filtered)), [100 * r["filter"]["intervention_rate"] for r in filtered])
        ax.set_xticks(range(len(filtered)), labels, rotation=90, fontsize=6)
        ax.set_ylabel("filter intervention rate % of ticks")
        paths.append(_save(fig, directory / "intervention_rate.png"))

        times = np.concatenate([np.asarray(r["filter"]["solve_times_us"]) for r in filtered])
        if len(times):
            fig, ax = plt.subplots(figsize=(6, 4))
            ax.hist(times, bins=np.logspace(np.log10(max(times.min(), 1.0)), np.log10(times.max() + 1), 60))
            ax.set_xscale("log")
            ax.set_xlabel("OSQP update + solve + polish time per filtered tick (us)")
            ax.set_ylabel("ticks")
            ax.set_title(f"median {np.median(times):.0f} us, p99 {np.percentile(times, 99):.0f} us")
            paths.append(_save(fig, directory / "solve_time_histogram.png"))
    return paths


def write_report(config: AblationConfig, results: list[dict], directory: Path) -> dict[str, Path]:
    directory.mkdir(parents=True, exist_ok=True)
    effects = filter_effects(results)
    json_path = directory / "ablation.json"
    compact = [{k: v for k, v in r.items() if k != "filter"} | (
        {"filter": {k: v for k, v in r["filter"].items() if k != "solve_times_us"}} if "filter" in r else {}
    ) for r in results]
    json_path.write_text(json.dumps({"config": to_dict(config), "cells": compact, "filter_effects": effects},
                                    indent=2, default=float) + "\n")
    md_path = directory / "ablation.md"
    md_path.write_text(markdown_tables(results, effects))
    plots = write_plots(results, directory)
    return {"json": json_path, "markdown": md_path, **{p.stem: p for p in plots}}

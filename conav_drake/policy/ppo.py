"""Recurrent PPO for the co-navigation networks, in the order it runs (after CleanRL's
ppo_continuous_action.py): collect a rollout with the recurrent policy, compute GAE, run minibatch
epochs of the clipped losses over whole sequences, log, checkpoint.

Hyperparameter defaults are DS-RNN's (Liu et al. 2021, crowd_nav/configs/config.py: 16 envs x 30
steps, 5 epochs, 2 minibatches, clip 0.2, value coef 0.5, grad-norm 0.5, gamma 0.99, lambda 0.95,
linear LR decay) except the learning rate, raised from 4e-5 to 3e-4 so a 2-core CPU run
converges within hours (docs/policy.md gives the measured curves).

Minibatches split environments, never time: each minibatch re-runs whole 30-step sequences from
the recurrent state stored at the rollout's start, resetting it where an episode began, exactly as
the rollout did. Resuming from a checkpoint restores the network, optimizer, RNG streams, the
world's state and the rollout carry-over (observation, recurrent state), so `--resume` continues
bit for bit as an uninterrupted run with the same seed would (tested).
"""

from __future__ import annotations

import csv
import dataclasses
import time
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from tqdm import tqdm

from conav_drake.config import (
    ConfigError,
    check_positive,
    check_range,
    check_seed,
    error_summary,
    first_difference,
    from_dict,
    to_dict,
)
from conav_drake.policy.checkpoint import save_policy
from conav_drake.policy.network import CoNavNetwork, NetworkConfig, reset_hidden
from conav_drake.policy.ppo_math import compute_gae, gaussian_entropy, gaussian_log_prob, ppo_loss
from conav_drake.policy.state import restore_object_state, snapshot_object_state
from conav_drake.world.config import ScenarioConfig

OUTCOMES = ("success", "collision_dynamic", "collision_static", "contact_loss", "timeout")
# PPOConfig fields a resume may change: the checkpoint cadence and whether checkpoints are kept.
_UNCOMPARED_PPO_SETTINGS = ("checkpoint_every_s", "keep_checkpoints")


@dataclasses.dataclass
class PPOConfig:
    num_envs: int = 16
    rollout_steps: int = 30
    learning_rate: float = 3e-4
    anneal_learning_rate: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    update_epochs: int = 5
    num_minibatches: int = 2
    clip_coef: float = 0.2
    value_clip_coef: float | None = 0.2  # None: unclipped value loss
    entropy_coef: float = 0.0
    value_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantages: bool = True
    seed: int = 0
    torch_threads: int = 1
    checkpoint_every_s: float = 300.0
    keep_checkpoints: bool = False  # also keep each checkpoint's policy as checkpoints/policy_UPDATE.safetensors

    def __post_init__(self) -> None:
        for name in ("num_envs", "rollout_steps", "update_epochs", "num_minibatches", "torch_threads"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name}: must be a positive integer, got {value!r}")
        check_range("num_envs", self.num_envs, 1, 4096)  # each env is a whole world episode in memory
        if self.num_envs % self.num_minibatches:
            raise ConfigError(f"num_envs: must be a multiple of num_minibatches ({self.num_minibatches}), "
                              f"got {self.num_envs}")
        check_positive("learning_rate", self.learning_rate)
        check_range("gamma", self.gamma, 0.0, 1.0)
        check_range("gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_positive("clip_coef", self.clip_coef)
        check_range("entropy_coef", self.entropy_coef, 0.0, 1.0)
        if self.value_clip_coef is not None:
            check_positive("value_clip_coef", self.value_clip_coef)
        check_range("value_coef", self.value_coef, 0.0, 100.0)
        check_positive("max_grad_norm", self.max_grad_norm)
        check_seed("seed", self.seed)
        check_positive("checkpoint_every_s", self.checkpoint_every_s)


def to_torch(obs: dict[str, np.ndarray], keys) -> dict[str, torch.Tensor]:
    return {key: torch.as_tensor(obs[key]) for key in keys}


def _stack(items: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    return {key: torch.stack([item[key] for item in items]) for key in items[0]}


def _select(hidden: dict[str, torch.Tensor], envs: torch.Tensor) -> dict[str, torch.Tensor]:
    return {key: value[envs] for key, value in hidden.items()}


class PPOTrainer:
    """Trains `network` on a gymnasium-style vector env (SAME_STEP autoreset, dict observations).

    The env must expose `world` with `snapshot`-able state (numpy arrays and a numpy Generator), as
    `conav_drake.world.envs.CoNavVectorEnv` does.
    """

    def __init__(self, env, network: CoNavNetwork, config: PPOConfig, total_steps: int, out_dir: Path, meta: dict | None = None):
        if env.num_envs != config.num_envs:
            raise ValueError(f"num_envs: env has {env.num_envs}, config says {config.num_envs}")
        self.env = env
        self.network = network
        self.config = config
        self.total_steps = total_steps
        self.out_dir = Path(out_dir)
        self.meta = meta or {}
        self.keys = network.config.observation_keys
        self.steps_per_update = config.num_envs * config.rollout_steps
        self.num_updates = max(1, total_steps // self.steps_per_update)
        self.optimizer = torch.optim.Adam(network.parameters(), lr=config.learning_rate, eps=1e-5)
        self.generator = torch.Generator().manual_seed(config.seed)
        self.update = 0
        self.global_step = 0
        self.wall_time_s = 0.0
        self.step_budget_note: str | None = None  # set by resume() when --steps changed
        obs, _ = env.reset(seed=config.seed)
        self.obs = to_torch(obs, self.keys)
        self.max_humans = self.obs["spatial_edges"].shape[1]
        self.hidden = network.initial_hidden(config.num_envs, self.max_humans)
        self.starts = torch.ones(config.num_envs, dtype=torch.bool)
        self.episode_return = torch.zeros(config.num_envs)

    # ---------------------------------------------------------------------------- rollout
    def collect_rollout(self) -> dict:
        c = self.config
        initial_hidden = self.hidden
        obs_list, starts, actions, log_probs, values, rewards, ended = [], [], [], [], [], [], []
        finished = {"returns": [], "outcomes": [], "nav_time_s": []}
        hidden, obs, start = self.hidden, self.obs, self.starts
        with torch.no_grad():
            for _ in range(c.rollout_steps):
                hidden = reset_hidden(hidden, start)
                out = self.network(obs, hidden)
                action = self.select_action(out, obs)
                obs_list.append(obs)
                starts.append(start)
                actions.append(action)
                log_probs.append(gaussian_log_prob(action, out.mean, out.log_std))
                values.append(out.value)
                next_obs, reward, terminated, truncated, info = self.env.step(action.numpy().astype(np.float64))
                reward = torch.as_tensor(reward, dtype=torch.float32)
                done = torch.as_tensor(np.logical_or(terminated, truncated))
                rewards.append(reward)
                ended.append(done)
                self.episode_return += reward
                for env_index in np.flatnonzero(done.numpy()):
                    finished["returns"].append(float(self.episode_return[env_index]))
                    finished["outcomes"].append(int(info["outcome"][env_index]))
                    finished["nav_time_s"].append(float(info["nav_time_s"][env_index]))
                self.episode_return[done] = 0.0
                hidden, obs, start = out.hidden, to_torch(next_obs, self.keys), done
            next_value = self.network(obs, reset_hidden(hidden, start)).value
        self.hidden, self.obs, self.starts = hidden, obs, start
        self.global_step += self.steps_per_update
        rewards_t, values_t, ended_t = torch.stack(rewards), torch.stack(values), torch.stack(ended)
        advantages, returns = compute_gae(rewards_t, values_t, ended_t, next_value, c.gamma, c.gae_lambda)
        return {
            "obs": _stack(obs_list),
            "starts": torch.stack(starts),
            "actions": torch.stack(actions),
            "log_probs": torch.stack(log_probs),
            "values": values_t,
            "advantages": advantages,
            "returns": returns,
            "initial_hidden": initial_hidden,
            "finished": finished,
        }

    def select_action(self, out, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """The action the rollout executes: a sample of the policy's Gaussian."""
        noise = torch.randn(out.mean.shape, generator=self.generator)
        return out.mean + out.log_std.exp() * noise

    def evaluate_sequence(self, obs, starts, hidden):
        """Re-runs the network over a (T, b) sequence; returns means, log_std and values (T, b)."""
        means, values = [], []
        for t in range(starts.shape[0]):
            hidden = reset_hidden(hidden, starts[t])
            out = self.network({key: value[t] for key, value in obs.items()}, hidden)
            means.append(out.mean)
            values.append(out.value)
            hidden = out.hidden
        return torch.stack(means), out.log_std, torch.stack(values)

    # ----------------------------------------------------------------------------- update
    def update_network(self, batch: dict) -> dict[str, float]:
        c = self.config
        if c.anneal_learning_rate:
            fraction = 1.0 - self.update / self.num_updates
            self.optimizer.param_groups[0]["lr"] = c.learning_rate * max(fraction, 0.0)
        per_minibatch = c.num_envs // c.num_minibatches
        stats: dict[str, list[float]] = {}
        for _ in range(c.update_epochs):
            order = torch.randperm(c.num_envs, generator=self.generator)
            for start in range(0, c.num_envs, per_minibatch):
                envs = order[start : start + per_minibatch]
                obs = {key: value[:, envs] for key, value in batch["obs"].items()}
                mean, log_std, new_values = self.evaluate_sequence(
                    obs, batch["starts"][:, envs], _select(batch["initial_hidden"], envs)
                )
                loss, diagnostics = self.minibatch_loss(batch, envs, mean, log_std, new_values)
                self.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.network.parameters(), c.max_grad_norm)
                self.optimizer.step()
                for key, value in diagnostics.items():
                    stats.setdefault(key, []).append(value)
        self.update += 1
        summary = {key: float(np.mean(values)) for key, values in stats.items()}
        summary["learning_rate"] = self.optimizer.param_groups[0]["lr"]
        return summary

    def minibatch_loss(self, batch: dict, envs: torch.Tensor, mean, log_std, new_values):
        """PPO's clipped loss over the minibatch `envs` of the rollout; returns (loss, diagnostics)."""
        c = self.config
        advantages = batch["advantages"][:, envs]
        if c.normalize_advantages:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        return ppo_loss(
            gaussian_log_prob(batch["actions"][:, envs], mean, log_std),
            batch["log_probs"][:, envs],
            advantages,
            new_values,
            batch["values"][:, envs],
            batch["returns"][:, envs],
            gaussian_entropy(log_std, new_values.shape),
            c.clip_coef,
            c.value_clip_coef,
            c.value_coef,
            c.entropy_coef,
        )

    # ------------------------------------------------------------------- checkpoint/resume
    def run_settings(self) -> dict:
        """What a resumed run must share with the saved one to continue it: the model and its
        network settings, the scenario, the teacher and the PPO settings (not the step budget, the checkpoint cadence or
        whether checkpoints are kept)."""
        ppo = {key: value for key, value in to_dict(self.config).items() if key not in _UNCOMPARED_PPO_SETTINGS}
        return {"ppo": ppo, "network": to_dict(self.network.config),
                **{key: self.meta.get(key) for key in ("model", "scenario", "safety_layer", "imitation")}}

    # The run settings that are configs: an older state's record lacks the fields added since.
    SETTINGS_CONFIGS: ClassVar[dict[str, type]] = {
        "ppo": PPOConfig, "network": NetworkConfig, "scenario": ScenarioConfig,
    }

    def completed_settings(self, saved: dict) -> dict:
        """`saved` (an older state's run_settings) as that run ran: config fields added since it was
        saved at their defaults, and a safety layer in front of every environment (`--layer-share`
        came in session 18). A resume with other values then differs instead of passing unseen."""
        completed = dict(saved)
        for key, cls in self.SETTINGS_CONFIGS.items():
            if isinstance(saved.get(key), dict):
                try:
                    full = to_dict(from_dict(cls, saved[key]))
                except (ConfigError, TypeError, ValueError) as error:
                    raise ConfigError(f"--resume: the run in {self.out_dir} recorded {key} settings that no "
                                      f"longer load ({error_summary(error)}); start the run afresh") from None
                if key == "ppo":
                    full = {name: value for name, value in full.items() if name not in _UNCOMPARED_PPO_SETTINGS}
                completed[key] = full
        layer = saved.get("safety_layer")
        if isinstance(layer, dict) and (layer.get("filter") or layer.get("stop")):
            completed["safety_layer"] = {"layered_share": 1.0, **layer}
        return completed

    def state_dict(self) -> dict:
        return {
            "settings": self.run_settings(),
            "total_steps": self.total_steps,
            "network": self.network.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "update": self.update,
            "global_step": self.global_step,
            "wall_time_s": self.wall_time_s,
            "obs": self.obs,
            "hidden": self.hidden,
            "starts": self.starts,
            "episode_return": self.episode_return,
            "world": snapshot_object_state(self.env.world),
            # A wrapper with state of its own (the safety layer in the loop) saves it too.
            "env": self.env.state_dict() if hasattr(self.env, "state_dict") else {},
        }

    def load_state_dict(self, state: dict) -> None:
        self.network.load_state_dict(state["network"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.update = int(state["update"])
        self.global_step = int(state["global_step"])
        self.wall_time_s = float(state["wall_time_s"])
        self.obs, self.hidden, self.starts = state["obs"], state["hidden"], state["starts"]
        self.episode_return = state["episode_return"]
        restore_object_state(self.env.world, state["world"])
        if hasattr(self.env, "load_state_dict"):
            self.env.load_state_dict(state["env"])

    @property
    def resume_path(self) -> Path:
        return self.out_dir / "trainer_state.pt"

    @property
    def policy_path(self) -> Path:
        return self.out_dir / "policy.safetensors"

    def save(self) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        tmp = self.resume_path.with_suffix(".tmp")
        torch.save(self.state_dict(), tmp)
        tmp.replace(self.resume_path)
        training = {
            **self.meta,
            "ppo": to_dict(self.config),
            "updates": self.update,
            "env_steps": self.global_step,
            "wall_time_s": round(self.wall_time_s, 1),
        }
        save_policy(self.policy_path, self.network, observation=self.meta.get("scenario", {}), training=training)
        if self.config.keep_checkpoints:
            # Training is noisy: later is not always better, so evaluation picks among these.
            kept = self.out_dir / "checkpoints" / f"policy_{self.update:06d}.safetensors"
            kept.parent.mkdir(exist_ok=True)
            kept.write_bytes(self.policy_path.read_bytes())

    def resume(self) -> bool:
        """Loads the last checkpoint in out_dir if there is one; returns whether it did."""
        if not self.resume_path.is_file():
            return False
        try:
            state = torch.load(self.resume_path, weights_only=True)
        except Exception as error:  # torch raises several types for a damaged file
            raise ConfigError(f"{self.resume_path}: cannot resume from a corrupt trainer state ({error_summary(error)}); "
                              "move or delete it to start the run afresh") from None
        if "settings" in state:  # trainer states before session 10 did not record them
            difference = first_difference(self.completed_settings(state["settings"]), self.run_settings())
            if difference:
                path, saved, given = difference
                raise ConfigError(f"--resume: the run in {self.out_dir} was started with {path} = {saved!r}, "
                                  f"not {given!r}; resume it with the same settings (only --steps may change)")
        self.load_state_dict(state)
        self.step_budget_note = self.resumed_step_budget_note(state.get("total_steps"))
        self.truncate_log(self.out_dir / "log.csv", self.update)
        return True

    def resumed_step_budget_note(self, state_total_steps: int | None) -> str | None:
        """A note when --steps differs from the saved run's: the learning rate's linear decay spans
        the step budget, so the continued run is not the uninterrupted run of either budget."""
        if state_total_steps is None or state_total_steps == self.total_steps or not self.config.anneal_learning_rate:
            return None
        return (f"note: --steps {self.total_steps:,} against the saved run's {state_total_steps:,}: the learning "
                "rate's linear decay now spans the new budget (not identical to an uninterrupted run)")

    @staticmethod
    def truncate_log(path: Path, last_update: int) -> None:
        """Drops log rows written after the checkpoint, which the resumed run will redo."""
        if not path.is_file():
            return
        with path.open(newline="") as handle:
            rows = list(csv.DictReader(handle))
        if not rows:
            return
        with path.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(row for row in rows if int(row["update"]) <= last_update)

    # ------------------------------------------------------------------------------- loop
    def train(self, progress: bool = True, stop_after_updates: int | None = None) -> list[dict]:
        """Runs updates until the step budget is spent (or `stop_after_updates` more are done),
        checkpointing every `checkpoint_every_s` and at the end."""
        torch.set_num_threads(self.config.torch_threads)
        last_update = self.num_updates if stop_after_updates is None else min(self.num_updates, self.update + stop_after_updates)
        log_path = self.out_dir / "log.csv"
        self.out_dir.mkdir(parents=True, exist_ok=True)
        rows = []
        last_checkpoint = time.perf_counter()
        bar = tqdm(total=self.num_updates, initial=self.update, desc="ppo", unit="update", disable=not progress)
        while self.update < last_update:
            started = time.perf_counter()
            batch = self.collect_rollout()
            summary = self.update_network(batch)
            elapsed = time.perf_counter() - started
            self.wall_time_s += elapsed
            row = self._log_row(batch["finished"], summary, elapsed)
            rows.append(row)
            self._append_csv(log_path, row)
            bar.update(1)
            bar.set_postfix(success=f"{row['success']:.2f}", ret=f"{row['episode_return']:.1f}", fps=int(row["fps"]))
            if time.perf_counter() - last_checkpoint >= self.config.checkpoint_every_s:
                self.save()
                last_checkpoint = time.perf_counter()
        bar.close()
        self.save()
        return rows

    def _log_row(self, finished: dict, summary: dict, elapsed: float) -> dict:
        outcomes = np.asarray(finished["outcomes"], dtype=int)
        from conav_drake.world.reward import OUTCOME_NAMES

        row = {
            "update": self.update,
            "env_steps": self.global_step,
            "wall_time_s": round(self.wall_time_s, 3),
            "fps": self.steps_per_update / max(elapsed, 1e-9),
            "episodes": len(outcomes),
            "episode_return": float(np.mean(finished["returns"])) if len(outcomes) else float("nan"),
        }
        for name in OUTCOMES:
            row[name] = float(np.mean(outcomes == OUTCOME_NAMES.index(name))) if len(outcomes) else float("nan")
        row.update(summary)
        return row

    @staticmethod
    def _append_csv(path: Path, row: dict) -> None:
        new = not path.is_file()
        with path.open("a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(row))
            if new:
                writer.writeheader()
            writer.writerow(row)


def make_network_for(env, variant: str, network_overrides: dict | None = None) -> CoNavNetwork:
    """A network whose input sizes match the env's observation space."""
    spaces = env.single_observation_space
    sizes = {
        "variant": variant,
        "robot_node_size": int(spaces["robot_node"].shape[0]),
        "robot_temporal_edge_size": int(spaces["robot_temporal_edge"].shape[0]),
    }
    if NetworkConfig(variant=variant).uses_patient:  # DS-RNN has no patient edge, and so no use for the offset
        sizes["patient_offset"] = "patient_offset" in spaces.spaces
    if variant == "v2":
        if "lidar" not in spaces.spaces:
            raise ValueError("variant v2 needs the lidar observation: set observation.lidar: true in the scenario")
        sizes["lidar_beams"] = int(spaces["lidar"].shape[0])
    return CoNavNetwork(NetworkConfig(**{**sizes, **(network_overrides or {})}))


__all__ = ["PPOConfig", "PPOTrainer", "make_network_for"]

"""Imitation warm start (DAgger) for the co-navigation networks, before PPO fine-tuning.

PPO from scratch learns slowly here (docs/policy.md: 28 % success without any humans after 150k
steps). A privileged teacher (`guide`: ORCA around a patient-following command) succeeds in
about 90 % of the circle-crossing episodes, so the network first learns to imitate it:

- rollouts as PPO's, but the executed action is the teacher's with probability beta and the
  network's mean otherwise; beta decays linearly from `beta_start` to `beta_end` over the first
  `beta_decay_fraction` of the steps, so the network increasingly sees the states its own
  actions lead to and learns the teacher's answer there (DAgger, Ross et al. 2011, online form);
- loss per minibatch: mean squared error between the network's mean and the teacher's action,
  plus `value_coef` times the critic's squared error to the GAE returns of the executed actions,
  so PPO fine-tuning starts with a critic that already knows the task;
- optionally (`contact_weight` > 0) a weighted mean: a step whose hands-handle distance exceeds
  `contact_weight_distance_m` counts 1 + contact_weight times. Those steps follow a patient's
  pause (docs/policy.md, session 11): about 0.5 % of the data, where the teacher brakes and a
  plainly averaged student only half-brakes and loses the patient a step later;
- optionally (`teacher_filter`) the teacher's actions pass through the OSQP safety filter as it
  is deployed (the scenario's `SafetyFilterConfig.for_scenario`: collision, static-obstacle,
  contact and speed rows, the Joosse speed table included): labels within the limits the layer
  would impose. The filter reads the true humans, as the ablation's does. Two V1 students of it
  were not kept: the filter still changed what they did (docs/control.md, session 17). With
  `conav train --filter` as well, the world then also filters what is executed;
- likewise (`obstacle_weight` > 0, scenes with furniture) a step with the robot closer than
  `obstacle_weight_distance_m` to a static obstacle (the reward's d_o) counts 1 + obstacle_weight
  times: V2 students given the contact weight began to hit the furniture (docs/policy.md,
  session 11). The two weights add. The logged `imitation_loss` is then the weighted mean, not
  comparable with runs without the weights.

Everything else (whole-sequence minibatches, logging, checkpoints, bit-exact `--resume`) is
PPOTrainer's. The checkpoint it writes is an ordinary policy checkpoint: `conav train --init`.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
import torch

from conav_drake.config import ConfigError, check_range
from conav_drake.policy.ppo import PPOTrainer


@dataclasses.dataclass
class ImitationConfig:
    teacher: str = "guide"
    beta_start: float = 1.0
    beta_end: float = 0.0
    beta_decay_fraction: float = 0.5
    contact_weight: float = 0.0  # extra weight of steps with the patient far from the handle
    contact_weight_distance_m: float = 0.12
    obstacle_weight: float = 0.0  # extra weight of steps with the robot near furniture
    obstacle_weight_distance_m: float = 0.6
    teacher_filter: bool = False  # the teacher's actions through the deployed OSQP safety filter

    def __post_init__(self) -> None:
        from conav_drake.world.policies import SCRIPTED_POLICIES

        if self.teacher not in SCRIPTED_POLICIES:
            raise ValueError(f"teacher: must be one of {sorted(SCRIPTED_POLICIES)}, got {self.teacher!r}")
        check_range("beta_start", self.beta_start, 0.0, 1.0)
        check_range("beta_end", self.beta_end, 0.0, 1.0)
        check_range("beta_decay_fraction", self.beta_decay_fraction, 1e-9, 1.0)
        check_range("contact_weight", self.contact_weight, 0.0, 1e4)
        check_range("contact_weight_distance_m", self.contact_weight_distance_m, 0.0, 1.0)
        check_range("obstacle_weight", self.obstacle_weight, 0.0, 1e4)
        check_range("obstacle_weight_distance_m", self.obstacle_weight_distance_m, 0.0, 5.0)


class ImitationTrainer(PPOTrainer):
    """DAgger on PPOTrainer's machinery; `imitation` picks the teacher and the mixing schedule."""

    SETTINGS_CONFIGS: ClassVar[dict[str, type]] = {**PPOTrainer.SETTINGS_CONFIGS, "imitation": ImitationConfig}

    def __init__(self, env, network, config, total_steps, out_dir, imitation: ImitationConfig | None = None, meta=None):
        from conav_drake.world.policies import make_policy

        self.imitation = imitation or ImitationConfig()
        super().__init__(env, network, config, total_steps, out_dir, meta={**(meta or {}), "imitation": dataclasses.asdict(self.imitation)})
        self.world = env.world
        self.teacher = make_policy(self.imitation.teacher, env.world)
        self.teacher_filter = None
        if self.imitation.teacher_filter:
            if "patient_velocity" not in self.keys:  # the rollout keeps the network's observation only
                raise ValueError(f"teacher_filter: the filter reads the gait velocity (observation "
                                 f"patient_velocity), which a {network.config.variant} network does not take")
            from conav_drake.control.safety_filter import SafetyFilterConfig
            from conav_drake.control.world_adapter import SafetyStack, stateless_filter_layer

            self.teacher_filter = stateless_filter_layer(env.world, SafetyFilterConfig.for_scenario(env.world.config))
            self.teacher = SafetyStack(self.teacher, self.teacher_filter)
        limit = env.world.config.reward.contact_distance_m
        if self.imitation.contact_weight > 0 and self.imitation.contact_weight_distance_m >= limit:
            # A larger distance ends the episode (contact lost), so no step would ever be weighted.
            raise ValueError(f"contact_weight_distance_m: must be below the scenario's contact distance "
                             f"{limit} m, got {self.imitation.contact_weight_distance_m}")
        if self.imitation.obstacle_weight > 0:
            world = env.world
            if not world.layout.has_obstacles:
                raise ValueError("obstacle_weight: the scenario has no static obstacles to weight the steps near")
            if self.imitation.obstacle_weight_distance_m <= world.config.reward.static_distance_m:
                # A smaller distance is a static collision, which ends the episode.
                raise ValueError(f"obstacle_weight_distance_m: must exceed the scenario's static-collision distance "
                                 f"{world.config.reward.static_distance_m} m, got {self.imitation.obstacle_weight_distance_m}")
        self._labels: list[torch.Tensor] = []
        self._weights: list[torch.Tensor] = []

    @property
    def beta(self) -> float:
        """Probability of executing the teacher's action in the current update."""
        m = self.imitation
        progress = min(1.0, self.update / (m.beta_decay_fraction * self.num_updates))
        return m.beta_start + (m.beta_end - m.beta_start) * progress

    def select_action(self, out, obs):
        observation = {key: value.numpy() for key, value in obs.items()}
        label = torch.as_tensor(self.teacher(observation), dtype=out.mean.dtype)
        self._labels.append(label)
        self._weights.append(self.sample_weight(out.mean.dtype))
        use_teacher = torch.rand(label.shape[0], generator=self.generator) < self.beta
        return torch.where(use_teacher[:, None], label, out.mean)

    def sample_weight(self, dtype) -> torch.Tensor:
        """(B,) each step's weight in the imitation loss, from the world's true hands-handle and
        robot-obstacle distances."""
        world, m = self.world, self.imitation
        distance = torch.as_tensor(np.linalg.norm(world.hands_offset(), axis=-1), dtype=dtype)
        weight = 1.0 + m.contact_weight * (distance > m.contact_weight_distance_m).to(dtype)
        if m.obstacle_weight > 0:
            near = torch.as_tensor(world.distances()["d_o"] < m.obstacle_weight_distance_m)
            weight = weight + m.obstacle_weight * near.to(dtype)
        return weight

    def state_dict(self) -> dict:
        state = super().state_dict()
        if self.teacher_filter is not None:  # the filter's gait-velocity estimate, for an exact resume
            state["teacher_filter"] = self.teacher_filter.memory_tensors()
        return state

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if self.teacher_filter is not None:
            if "teacher_filter" not in state:  # a run from before the option, which had it off
                raise ConfigError(f"--resume: the run in {self.out_dir} was started without --teacher-filter; "
                                  "resume it with the same settings")
            self.teacher_filter.load_memory_tensors(state["teacher_filter"])

    def collect_rollout(self) -> dict:
        self._labels, self._weights = [], []
        batch = super().collect_rollout()
        batch["labels"] = torch.stack(self._labels)
        batch["label_weights"] = torch.stack(self._weights)
        return batch

    def minibatch_loss(self, batch, envs, mean, log_std, new_values):
        weights = batch["label_weights"][:, envs]
        action_loss = (weights * (mean - batch["labels"][:, envs]).pow(2).sum(-1)).sum() / weights.sum()
        value_loss = 0.5 * (new_values - batch["returns"][:, envs]).pow(2).mean()
        loss = action_loss + self.config.value_coef * value_loss
        return loss, {"imitation_loss": action_loss.item(), "value_loss": value_loss.item()}

    def _log_row(self, finished, summary, elapsed):
        row = super()._log_row(finished, summary, elapsed)
        row["beta"] = self.beta
        return row


__all__ = ["ImitationConfig", "ImitationTrainer"]

"""The paper's reward (Eq. 5 and Eq. 6) and the episode outcome, batched.

Distances (all edge to edge, in metres):
- d_min: robot disc to the nearest present human disc (centre distance minus both radii);
  negative means overlap. The patient is not a "human" here (the paper excludes them).
- d_pr: the handle point to the patient's hands (platform.HANDLE_IN_BASE, CONTACT_DISTANCE_M).
- d_o: robot disc to the nearest static obstacle surface (inf without obstacles, so Eq. 6
  reduces to Eq. 5 and one function serves both).
- d_goal: robot centre to goal.

Branches are evaluated in the printed order, first match wins:
  d_min < 0 -> -20;  d_pr > 0.25 -> -20;  d_o < 0.3 -> -20;  0 < d_min < 0.25 -> 2.5 (d_min - 0.25);
  d_goal < tolerance -> +10;  otherwise 2 (d_goal^{t-1} - d_goal^t).
So a step that reaches the goal while a human is inside the discomfort zone earns the discomfort
term, not +10, exactly as Eq. 5 is written (the episode still ends as a success).

Outcomes follow the same order: collision_dynamic, contact_loss, collision_static, success; an
episode still running after max_steps steps is a timeout (truncated, not terminated).
"""

from __future__ import annotations

import numpy as np

from conav_drake.world.config import RewardConfig

RUNNING, SUCCESS, COLLISION_DYNAMIC, COLLISION_STATIC, CONTACT_LOSS, TIMEOUT = range(6)
OUTCOME_NAMES = ("running", "success", "collision_dynamic", "collision_static", "contact_loss", "timeout")


def _collided(d_min):
    return d_min < 0.0


def _beyond_contact(config: RewardConfig, d_pr):
    return d_pr > config.contact_distance_m


def _terminal(config: RewardConfig, d_min, d_pr, d_o, d_goal, goal_tolerance_m: float) -> tuple:
    """Eq. 5/6's conditions that end an episode, in the printed order: collision, contact loss,
    static collision, goal (the reward's branches and the outcome share them)."""
    return _collided(d_min), _beyond_contact(config, d_pr), d_o < config.static_distance_m, d_goal < goal_tolerance_m


def paper_reward(
    config: RewardConfig,
    d_min: np.ndarray,
    d_pr: np.ndarray,
    d_o: np.ndarray,
    d_goal: np.ndarray,
    d_goal_previous: np.ndarray,
    goal_tolerance_m: float,
) -> np.ndarray:
    """Eq. 6 (Eq. 5 when d_o is inf) for each episode (B,), plus the contact strain and time cost
    terms when their factors are > 0 (not the paper's; RewardConfig)."""
    collision, contact_loss, static, goal = _terminal(config, d_min, d_pr, d_o, d_goal, goal_tolerance_m)
    reward = np.select(
        [collision, contact_loss, static, (d_min > 0.0) & (d_min < config.discomfort_distance_m), goal],
        [
            np.full_like(d_min, config.collision_reward),
            np.full_like(d_min, config.contact_loss_reward),
            np.full_like(d_min, config.static_collision_reward),
            config.discomfort_factor * (d_min - config.discomfort_distance_m),
            np.full_like(d_min, config.success_reward),
        ],
        default=config.progress_factor * (d_goal_previous - d_goal),
    )
    # Every step but those four pays these, a timeout's last one too (the reward sees no step count).
    ends = collision | contact_loss | static | goal
    if config.contact_strain_factor > 0.0:
        strain = np.maximum(d_pr - config.contact_strain_distance_m, 0.0)
        reward = reward - np.where(ends, 0.0, config.contact_strain_factor * strain)
    if config.time_cost_per_step > 0.0:
        reward = reward - np.where(ends, 0.0, config.time_cost_per_step)
    return reward


def loses_contact(config: RewardConfig, d_min: np.ndarray, d_pr: np.ndarray) -> np.ndarray:
    """(B,) whether this step is a contact loss as the outcome counts it: the patient beyond the
    contact distance and no collision with a human in the same step, which comes first in Eq. 6's
    order (also where the episode goes on after the loss, RewardConfig.contact_loss_ends_episode)."""
    return _beyond_contact(config, d_pr) & ~_collided(d_min)


def episode_outcome(
    config: RewardConfig,
    d_min: np.ndarray,
    d_pr: np.ndarray,
    d_o: np.ndarray,
    d_goal: np.ndarray,
    goal_tolerance_m: float,
    steps: np.ndarray,
    max_steps: int,
) -> np.ndarray:
    """Outcome code (B,) after a step: RUNNING or one of the terminal outcomes (CONTACT_LOSS only
    when config.contact_loss_ends_episode)."""
    collision, contact_loss, static, goal = _terminal(config, d_min, d_pr, d_o, d_goal, goal_tolerance_m)
    return np.select(
        [collision, contact_loss & config.contact_loss_ends_episode, static, goal, steps >= max_steps],
        [COLLISION_DYNAMIC, CONTACT_LOSS, COLLISION_STATIC, SUCCESS, TIMEOUT],
        default=RUNNING,
    )

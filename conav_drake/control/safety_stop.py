"""Safety stop (the paper's Fig. 8): stop the base when the robot-patient distance exceeds 0.25 m.

A two-state machine per episode, batched over B episodes with numpy:

    MOVING  --(d_pr + lookahead_s * max(0, growth rate of d_pr) > stop_distance_m, or no estimate)-->  STOPPED
    STOPPED --(d_pr <= resume_distance_m for resume_ticks ticks in a row)-->  MOVING

While STOPPED the base command is zero. resume_distance_m < stop_distance_m is the hysteresis:
an estimate that jitters around 0.25 m does not make the base start and stop every tick. The
paper gives the stop threshold only (Sec. 5.3: stop "when the distance between the robot and
the patient exceeds a certain threshold, such as 0.25 m"); the resume rule and its numbers are
ours, and configurable.

`lookahead_s` (default 0: the paper's rule) stops the base before the distance gets there: a base
checked every T seconds that needs a time constant tau to stand still travels about v (T + tau)
past a plain threshold (measured in the Drake diagram, docs/diagram.md). The caller gives the rate
at which d_pr grows (the handle's velocity along d_pr, with the patient assumed standing: a pause
is exactly when the patient's estimate is late), and only a growing distance counts. A look-ahead
wider than the hysteresis band (lookahead_s x speed > stop - resume distance) can stop the base
again at the first check after it resumes; at walking speed the diagram's 0.1 s and 0.05 m band
do: the patient then catches up in short stop-and-go steps, which the measured runs include.
`resume_ticks` counts the stop's checks: control ticks in the fast world, `stop_period_s` in
the diagram.
"""

import dataclasses

import numpy as np

from conav_drake.config import ConfigError, check_positive, check_range
from conav_drake.platform import CONTACT_DISTANCE_M


@dataclasses.dataclass
class SafetyStopConfig:
    stop_distance_m: float = CONTACT_DISTANCE_M
    resume_distance_m: float = 0.20
    resume_ticks: int = 2  # checks in contact (ticks, or the diagram's stop_period_s) before moving again
    stop_when_patient_unknown: bool = True  # a NaN / inf distance (no estimate) stops the base
    lookahead_s: float = 0.0  # stop when d_pr + lookahead_s * its growth rate exceeds stop_distance_m

    def __post_init__(self) -> None:
        check_positive("stop_distance_m", self.stop_distance_m)
        check_positive("resume_distance_m", self.resume_distance_m)
        if self.resume_distance_m > self.stop_distance_m:
            raise ConfigError(
                f"resume_distance_m: must be <= stop_distance_m ({self.stop_distance_m}), got {self.resume_distance_m}"
            )
        check_range("resume_ticks", self.resume_ticks, 1)
        if isinstance(self.lookahead_s, bool):
            raise ConfigError(f"lookahead_s: must be a number of seconds in [0, 1], got {self.lookahead_s!r}")
        check_range("lookahead_s", self.lookahead_s, 0.0, 1.0)


def growth_rates(offsets, velocities) -> np.ndarray:
    """(B,) how fast |offset| grows (m/s) when its handle end moves at `velocities` (B, 2) and the
    patient end stands: the velocity's component along offset = handle - hands (0 where offset is 0)."""
    offsets, velocities = np.asarray(offsets, dtype=np.float64), np.asarray(velocities, dtype=np.float64)
    return np.einsum("bi,bi->b", offsets, velocities) / np.maximum(np.linalg.norm(offsets, axis=-1), 1e-9)


def stop_before_contact_loss() -> SafetyStopConfig:
    """The stop where an episode ends as a contact loss the moment d_pr exceeds 0.25 m (the fast
    world, and the diagram's EpisodeMonitor): at 0.20 m, the paper's 0.25 m rule with a 5 cm margin,
    since a stop at exactly 0.25 m could never act first; resume at 0.15 m after one tick."""
    return SafetyStopConfig(stop_distance_m=0.20, resume_distance_m=0.15, resume_ticks=1)


@dataclasses.dataclass(frozen=True)
class StopDecision:
    commands: np.ndarray  # (B, 2): the input commands, zero where stopped
    stopped: np.ndarray  # (B,) bool, after this tick
    just_stopped: np.ndarray  # (B,) bool: MOVING -> STOPPED on this tick
    just_resumed: np.ndarray  # (B,) bool: STOPPED -> MOVING on this tick


class SafetyStop:
    """The Fig. 8 stop logic for B episodes at once; starts MOVING."""

    def __init__(self, config: SafetyStopConfig | None = None, batch_size: int = 1) -> None:
        self.config = config or SafetyStopConfig()
        check_range("batch_size", batch_size, 1)
        self.stopped = np.zeros(batch_size, dtype=bool)
        self._in_contact_ticks = np.zeros(batch_size, dtype=np.int64)

    def memory(self) -> np.ndarray:
        """(B, 2) what the machine remembers: [stopped, ticks in contact], e.g. for a Drake context."""
        return np.stack([self.stopped.astype(float), self._in_contact_ticks.astype(float)], axis=1)

    def set_memory(self, memory) -> None:
        """Restores what `memory()` returned."""
        memory = np.asarray(memory, dtype=float).reshape(len(self.stopped), 2)
        self.stopped = memory[:, 0] > 0.5
        self._in_contact_ticks = memory[:, 1].astype(np.int64)

    def reset(self, episodes: np.ndarray | None = None) -> None:
        """Back to MOVING for the episodes in the bool mask (all when None), e.g. on env reset."""
        which = slice(None) if episodes is None else np.asarray(episodes, dtype=bool)
        self.stopped[which] = False
        self._in_contact_ticks[which] = 0

    def step(self, contact_distances, commands, growth_rates=None) -> StopDecision:
        """Advances one tick with d_pr (B,) (NaN/inf = no estimate) and the commands (B, 2) to gate.

        growth_rates (B,): how fast d_pr grows now (m/s), needed when lookahead_s > 0.
        """
        c = self.config
        distances = np.asarray(contact_distances, dtype=np.float64).reshape(-1)
        commands = np.asarray(commands, dtype=np.float64)
        batch = len(self.stopped)
        if distances.shape != (batch,):
            raise ValueError(f"contact_distances: must have shape ({batch},), got {distances.shape}")
        if commands.shape != (batch, 2):
            raise ValueError(f"commands: must have shape ({batch}, 2), got {commands.shape}")
        if not np.all(np.isfinite(commands)):
            raise ValueError(f"commands: must be finite, got {commands.tolist()}")
        reach = distances
        if c.lookahead_s > 0.0:
            if growth_rates is None:
                raise ValueError(f"growth_rates: needed with lookahead_s = {c.lookahead_s} (> 0)")
            rates = np.asarray(growth_rates, dtype=np.float64).reshape(-1)
            if rates.shape != (batch,):
                raise ValueError(f"growth_rates: must have shape ({batch},), got {rates.shape}")
            known = np.isfinite(distances)  # without an estimate the rate means nothing
            if np.any(np.isnan(rates[known])):
                raise ValueError("growth_rates: must not be NaN where the distance is known")
            reach = distances + c.lookahead_s * np.maximum(np.where(known, rates, 0.0), 0.0)
        unknown = ~np.isfinite(distances)
        lost = np.where(unknown, c.stop_when_patient_unknown, reach > c.stop_distance_m)
        close = np.isfinite(distances) & (distances <= c.resume_distance_m)
        self._in_contact_ticks = np.where(close, self._in_contact_ticks + 1, 0)
        was_stopped = self.stopped.copy()
        resume = was_stopped & (self._in_contact_ticks >= c.resume_ticks)
        self.stopped = np.where(was_stopped, ~resume, lost)
        gated = np.where(self.stopped[:, None], 0.0, commands)
        return StopDecision(gated, self.stopped.copy(), self.stopped & ~was_stopped, was_stopped & ~self.stopped)

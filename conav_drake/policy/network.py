"""DS-RNN-style co-navigation networks: the paper's V1 and V2, and the DS-RNN baseline.

One module, three variants (`NetworkConfig.variant`):
- "dsrnn": DS-RNN (Liu et al., ICRA 2021) as the paper's baseline: spatial edge RNN shared over
  humans, robot temporal edge RNN, attention over the humans keyed by the robot edge, node RNN.
- "v1": the paper's Model V1 (Sec. 4.2.1, Fig. 4): adds the patient temporal edge RNN_p (input:
  the patient's gait velocity); attention (Eq. 3) over [s_c1..s_cn, s_p] keyed by s_r.
- "v2": the paper's Model V2 (Sec. 4.2.2, Fig. 5): adds RNN_s over the front-lidar vector; its
  output joins the attention inputs.

Eq. 3 as implemented: Q = V W_Q, K = s_r W_K, alpha = softmax(Q K^T / sqrt(n + 1)), att = V^T alpha,
where V stacks the attended edge outputs and n + 1 counts the attended entries (visible humans plus
the patient [plus the lidar]). Humans outside the field of view or absent are masked out of the
softmax, and their spatial-edge input is zeroed, so an unseen human cannot change the output now or
later. The node RNN (Eq. 4) takes [att, x] with x the robot node features; its output feeds a
Gaussian actor over (vx, vy) and a critic.

The paper gives parameter totals (V1 613,294; V2 766,617) but no layer sizes; the defaults here
were chosen to land near them and the breakdown is printed by `parameter_breakdown`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import torch
from torch import nn

from conav_drake.config import ConfigError, check_positive

Variant = Literal["dsrnn", "v1", "v2"]

OBSERVATION_KEYS = {
    "dsrnn": ("spatial_edges", "visible_mask", "robot_node", "robot_temporal_edge"),
    "v1": ("spatial_edges", "visible_mask", "robot_node", "robot_temporal_edge", "patient_velocity"),
    "v2": ("spatial_edges", "visible_mask", "robot_node", "robot_temporal_edge", "patient_velocity", "lidar"),
}


# Where an edge's output goes: the attention only, or also straight into RNN_n's input.
EDGE_PATHS = ("attention", "attention_and_node")


@dataclasses.dataclass
class NetworkConfig:
    """Layer sizes. Inputs: spatial edge 2, robot temporal edge 4, patient edge 2, node 9."""

    variant: Variant = "v1"
    edge_embedding_size: int = 64
    edge_rnn_size: int = 192
    attention_size: int = 64
    node_embedding_size: int = 64
    node_rnn_size: int = 128
    head_size: int = 64
    lidar_beams: int = 91  # V2's RNN_s input size: the world's lidar observation (91 ranges, or 182 for points)
    # Where V2's lidar edge s_s goes: "attention" (the paper's Fig. 5: one more attended entry beside
    # the humans and the patient) or "attention_and_node" (also straight into RNN_n's input, so
    # the map is not diluted by the softmax over ten humans; docs/policy.md, session 3).
    lidar_path: str = "attention_and_node"
    robot_node_size: int = 9
    robot_temporal_edge_size: int = 4
    # RNN_p also reads the "patient_offset" observation (hands - handle) beside v_p
    # (ObservationConfig.patient_offset): its input has 4 entries instead of 2.
    patient_offset: bool = False
    # Where V1/V2's patient edge s_p goes, as lidar_path: "attention" (the paper's Fig. 4) or
    # "attention_and_node" (also into RNN_n's input, so the hands-handle offset after a pause is
    # not diluted by the softmax over the humans; docs/policy.md, session 11).
    patient_path: str = "attention"
    # Exploration std exp(-1.5) = 0.22 m/s: larger noise breaks contact within a step or two
    # (measured: std 0.4 loses contact in 99 % of episodes even when the mean heads to the goal).
    initial_log_std: float = -1.5

    def __post_init__(self) -> None:
        for name in (
            "edge_embedding_size",
            "edge_rnn_size",
            "attention_size",
            "node_embedding_size",
            "node_rnn_size",
            "head_size",
            "lidar_beams",
            "robot_node_size",
            "robot_temporal_edge_size",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value <= 0:
                raise ConfigError(f"{name}: must be a positive integer, got {value!r}")
        for name in ("lidar_path", "patient_path"):
            if getattr(self, name) not in EDGE_PATHS:
                raise ConfigError(f"{name}: must be one of {list(EDGE_PATHS)}, got {getattr(self, name)!r}")
        if self.variant not in OBSERVATION_KEYS:
            raise ConfigError(f"variant: must be one of {list(OBSERVATION_KEYS)}, got {self.variant!r}")
        check_positive("exp(initial_log_std)", math.exp(self.initial_log_std))
        if not isinstance(self.patient_offset, bool):
            raise ConfigError(f"patient_offset: must be true or false, got {self.patient_offset!r}")
        if self.patient_offset and not self.uses_patient:
            raise ConfigError(f"patient_offset: variant {self.variant!r} has no patient edge")
        if self.patient_path != "attention" and not self.uses_patient:
            raise ConfigError(f"patient_path: variant {self.variant!r} has no patient edge")

    @property
    def uses_patient(self) -> bool:
        return self.variant in ("v1", "v2")

    @property
    def uses_lidar(self) -> bool:
        return self.variant == "v2"

    @property
    def node_inputs(self) -> tuple[str, ...]:
        """RNN_n's input blocks in the order they are concatenated, each node_embedding_size wide."""
        blocks = ("attention", "robot_node")
        if self.uses_lidar and self.lidar_path == "attention_and_node":
            blocks += ("lidar",)
        if self.uses_patient and self.patient_path == "attention_and_node":
            blocks += ("patient",)
        return blocks

    @property
    def patient_inputs(self) -> tuple[str, ...]:
        """RNN_p's input entries in order (empty for DS-RNN)."""
        if not self.uses_patient:
            return ()
        return ("patient_velocity",) + (("patient_offset",) if self.patient_offset else ())

    @property
    def observation_keys(self) -> tuple[str, ...]:
        """The observation entries the network reads."""
        return OBSERVATION_KEYS[self.variant] + (("patient_offset",) if self.patient_offset else ())


class _EdgeRnn(nn.Module):
    """Linear embedding + ReLU + GRU cell: one factor of the st-graph."""

    def __init__(self, input_size: int, embedding_size: int, hidden_size: int):
        super().__init__()
        self.embed = nn.Sequential(nn.Linear(input_size, embedding_size), nn.ReLU())
        self.rnn = nn.GRUCell(embedding_size, hidden_size)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        shape = x.shape[:-1]
        out = self.rnn(self.embed(x.reshape(-1, x.shape[-1])), h.reshape(-1, h.shape[-1]))
        return out.reshape(*shape, self.rnn.hidden_size)


@dataclasses.dataclass
class PolicyOutput:
    mean: torch.Tensor  # (B, 2) action mean, m/s
    log_std: torch.Tensor  # (2,)
    value: torch.Tensor  # (B,)
    hidden: dict[str, torch.Tensor]
    attention: torch.Tensor  # (B, n_humans + extra) weights; zero where masked


class CoNavNetwork(nn.Module):
    """The recurrent actor-critic. `forward` does one time step for a batch of episodes."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        c = config
        self.spatial_edge = _EdgeRnn(2, c.edge_embedding_size, c.edge_rnn_size)  # RNN_c
        self.robot_edge = _EdgeRnn(c.robot_temporal_edge_size, c.edge_embedding_size, c.edge_rnn_size)  # RNN_r
        if c.uses_patient:
            self.patient_edge = _EdgeRnn(2 * len(c.patient_inputs), c.edge_embedding_size, c.edge_rnn_size)  # RNN_p
        if c.uses_lidar:
            self.lidar_edge = _EdgeRnn(c.lidar_beams, c.edge_embedding_size, c.edge_rnn_size)  # RNN_s
        self.query = nn.Linear(c.edge_rnn_size, c.attention_size, bias=False)  # W_Q
        self.key = nn.Linear(c.edge_rnn_size, c.attention_size, bias=False)  # W_K
        self.node_embed = nn.Sequential(nn.Linear(c.robot_node_size, c.node_embedding_size), nn.ReLU())
        self.attention_embed = nn.Sequential(
            nn.Linear(2 * c.edge_rnn_size, c.node_embedding_size), nn.ReLU()
        )
        if "lidar" in c.node_inputs:
            self.lidar_embed = nn.Sequential(nn.Linear(c.edge_rnn_size, c.node_embedding_size), nn.ReLU())
        if "patient" in c.node_inputs:
            self.patient_embed = nn.Sequential(nn.Linear(c.edge_rnn_size, c.node_embedding_size), nn.ReLU())
        self.node = nn.GRUCell(len(c.node_inputs) * c.node_embedding_size, c.node_rnn_size)  # RNN_n
        self.actor = nn.Sequential(
            nn.Linear(c.node_rnn_size, c.head_size), nn.Tanh(), nn.Linear(c.head_size, c.head_size), nn.Tanh()
        )
        self.action_mean = nn.Linear(c.head_size, 2)
        self.action_log_std = nn.Parameter(torch.full((2,), c.initial_log_std))
        self.critic = nn.Sequential(
            nn.Linear(c.node_rnn_size, c.head_size),
            nn.Tanh(),
            nn.Linear(c.head_size, c.head_size),
            nn.Tanh(),
            nn.Linear(c.head_size, 1),
        )
        self._init_weights()

    def _init_weights(self) -> None:
        # Orthogonal init as in CleanRL / DS-RNN; a small action head starts near zero velocity.
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.orthogonal_(module.weight, math.sqrt(2))
                if module.bias is not None:
                    nn.init.zeros_(module.bias)
        nn.init.orthogonal_(self.action_mean.weight, 0.01)
        nn.init.orthogonal_(self.critic[-1].weight, 1.0)

    @property
    def edge_names(self) -> tuple[str, ...]:
        names = ["robot"]
        if self.config.uses_patient:
            names.append("patient")
        if self.config.uses_lidar:
            names.append("lidar")
        return tuple(names)

    def initial_hidden(self, batch: int, max_humans: int) -> dict[str, torch.Tensor]:
        c = self.config
        hidden = {name: torch.zeros(batch, c.edge_rnn_size) for name in self.edge_names}
        hidden["spatial"] = torch.zeros(batch, max_humans, c.edge_rnn_size)
        hidden["node"] = torch.zeros(batch, c.node_rnn_size)
        return hidden

    def forward(self, obs: dict[str, torch.Tensor], hidden: dict[str, torch.Tensor]) -> PolicyOutput:
        c = self.config
        visible = obs["visible_mask"].bool()  # (B, N)
        batch, humans = visible.shape
        # Unseen humans feed a constant input, so their positions cannot leak into the state.
        spatial_input = torch.where(visible[..., None], obs["spatial_edges"], torch.zeros(()))
        s_c = self.spatial_edge(spatial_input, hidden["spatial"])  # (B, N, H)
        s_r = self.robot_edge(obs["robot_temporal_edge"], hidden["robot"])  # (B, H)
        new_hidden = {"spatial": s_c, "robot": s_r}
        values = [s_c]
        masks = [visible]
        if c.uses_patient:
            x_p = obs["patient_velocity"]
            if c.patient_offset:
                x_p = torch.cat([x_p, obs["patient_offset"]], dim=-1)
            s_p = self.patient_edge(x_p, hidden["patient"])
            new_hidden["patient"] = s_p
            values.append(s_p[:, None])
            masks.append(torch.ones(batch, 1, dtype=torch.bool))
        if c.uses_lidar:
            s_s = self.lidar_edge(obs["lidar"], hidden["lidar"])
            new_hidden["lidar"] = s_s
            values.append(s_s[:, None])
            masks.append(torch.ones(batch, 1, dtype=torch.bool))
        v = torch.cat(values, dim=1)  # V^t: (B, M, H)
        mask = torch.cat(masks, dim=1)  # (B, M)
        # Eq. 3, scaled by 1/sqrt(number of attended entries).
        count = mask.sum(dim=1, keepdim=True).clamp(min=1).float()
        scores = (self.query(v) @ self.key(s_r)[..., None]).squeeze(-1) / torch.sqrt(count)
        scores = scores.masked_fill(~mask, float("-inf"))
        any_visible = mask.any(dim=1, keepdim=True)
        alpha = torch.softmax(torch.where(any_visible, scores, torch.zeros(())), dim=1)
        alpha = torch.where(mask, alpha, torch.zeros(()))  # DS-RNN with nobody in view: att = 0
        att = (alpha[..., None] * v).sum(dim=1)  # (B, H)
        # Eq. 4: o^t = RNN_n(o^{t-1}, [att^t, x^t]); the robot edge joins att as in DS-RNN.
        node_inputs = [self.attention_embed(torch.cat([att, s_r], dim=1)), self.node_embed(obs["robot_node"])]
        if "lidar" in c.node_inputs:
            node_inputs.append(self.lidar_embed(s_s))
        if "patient" in c.node_inputs:
            node_inputs.append(self.patient_embed(s_p))
        o = self.node(torch.cat(node_inputs, dim=1), hidden["node"])
        new_hidden["node"] = o
        return PolicyOutput(
            mean=self.action_mean(self.actor(o)),
            log_std=self.action_log_std,
            value=self.critic(o).squeeze(-1),
            hidden=new_hidden,
            attention=alpha,
        )


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def parameter_breakdown(network: CoNavNetwork) -> dict[str, int]:
    """Trainable parameters per top-level block, plus the total."""
    breakdown = {name: count_parameters(child) for name, child in network.named_children()}
    breakdown["action_log_std"] = network.action_log_std.numel()
    breakdown["total"] = count_parameters(network)
    return breakdown


def reset_hidden(hidden: dict[str, torch.Tensor], done: torch.Tensor) -> dict[str, torch.Tensor]:
    """Zeroes the recurrent state of episodes that just ended (`done`: (B,) bool)."""
    keep = (~done.bool()).float()
    return {name: h * keep.reshape(-1, *([1] * (h.dim() - 1))) for name, h in hidden.items()}

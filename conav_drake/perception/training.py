"""Training the U-Net leg segmenter on synthetic rear scans (`conav perception-train`).

The training set is a fixed, seeded set of frames simulated once at start (so a resumed run sees
the same data); each minibatch is drawn with a generator seeded by (seed, step), and images are
mirrored left-right at random (the scene has no preferred side). The loss is per-cell binary cross
entropy with the rare leg cells up-weighted. A checkpoint (model, optimizer, step) is written every
`checkpoint_every` steps and loaded with `torch.load(weights_only=True)`; a CSV log gets one row per
logged step; the final weights are exported as safetensors with a JSON description.
"""

from __future__ import annotations

import csv
import os
import pickle
import platform as host_platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional

from conav_drake.config import ConfigError, check_positive, check_range, error_summary, first_difference, to_dict
from conav_drake.perception.grid import scans_to_grid
from conav_drake.perception.synthetic import SceneConfig, flatten_frames, leg_label_images, simulate_episodes
from conav_drake.perception.unet import UNet, UNetConfig, save_unet

# Seeds of the data splits: the test set (`conav perception-eval`) never overlaps training data.
TRAIN_SEED, VALIDATION_SEED, TEST_SEED = 1_000, 2_000, 3_000


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters and data sizes of one training run."""

    unet: UNetConfig = field(default_factory=lambda: UNetConfig(base_channels=6, depth=3))
    scene: SceneConfig = field(default_factory=SceneConfig)
    train_episodes: int = 800
    validation_episodes: int = 60
    episode_steps: int = 20  # short episodes: many independent scenes, clutter close to the path
    steps: int = 3000
    batch_size: int = 32
    learning_rate: float = 2e-3
    leg_cell_weight: float = 5.0
    seed: int = 0
    log_every: int = 50
    checkpoint_every: int = 250

    def __post_init__(self):
        check_range("train_episodes", self.train_episodes, 1, None)
        check_range("validation_episodes", self.validation_episodes, 1, None)
        check_range("episode_steps", self.episode_steps, 1, None)
        check_range("steps", self.steps, 0, None)
        check_range("batch_size", self.batch_size, 1, 4096)
        check_positive("learning_rate", self.learning_rate)
        check_positive("leg_cell_weight", self.leg_cell_weight)
        check_range("log_every", self.log_every, 1, None)
        check_range("checkpoint_every", self.checkpoint_every, 1, None)


def machine_description() -> str:
    """CPU model and core count of this machine, for the metadata next to trained weights."""
    model = host_platform.processor() or host_platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines() if line.startswith("model name")]
        model = names[0] if names else model
    return f"{model}, {os.cpu_count()} logical CPUs, {host_platform.system()} {host_platform.machine()}"


def make_frames(scene: SceneConfig, episodes: int, steps: int, seed: int, chunk: int = 50, progress=None):
    """Occupancy images and leg labels (N, rows, cols) as uint8, simulated in seeded chunks."""
    images, labels = [], []
    for index, start in enumerate(range(0, episodes, chunk)):
        count = min(chunk, episodes - start)
        data = simulate_episodes(scene, count, steps, seed=seed * 10_007 + index)
        ranges, legs, visible, radius = flatten_frames(data)
        images.append(scans_to_grid(ranges, scene.lidar.angles, scene.grid, scene.lidar.range_max_m).astype(np.uint8))
        labels.append(leg_label_images(legs, visible, radius, scene.grid).astype(np.uint8))
        if progress is not None:
            progress.update(count)
    return np.concatenate(images), np.concatenate(labels)


def segmentation_loss(logits: torch.Tensor, labels: torch.Tensor, leg_cell_weight: float) -> torch.Tensor:
    """Binary cross entropy per cell, leg cells weighted by leg_cell_weight."""
    weight = 1.0 + (leg_cell_weight - 1.0) * labels
    return functional.binary_cross_entropy_with_logits(logits, labels, weight=weight)


def _batch(images, labels, rng: np.random.Generator, size: int):
    pick = rng.integers(0, images.shape[0], size)
    x, y = images[pick].astype(np.float32), labels[pick].astype(np.float32)
    flip = rng.random(size) < 0.5
    x[flip], y[flip] = x[flip][:, :, ::-1], y[flip][:, :, ::-1]  # mirror y (columns)
    return torch.from_numpy(np.ascontiguousarray(x[:, None])), torch.from_numpy(np.ascontiguousarray(y))


def _resumable_settings(config: TrainConfig) -> dict:
    """What a resumed run must share with the saved one: everything but the step budget and how
    often it logs and checkpoints, which do not change the weights."""
    return {key: value for key, value in to_dict(config).items() if key not in ("steps", "log_every", "checkpoint_every")}


def _load_checkpoint(path: Path, model: UNet, optimizer, config: TrainConfig) -> tuple[int, float]:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        step, seconds = int(state["step"]), float(state["train_seconds"])
    except (pickle.UnpicklingError, RuntimeError, KeyError, TypeError, ValueError, EOFError, OSError) as error:
        raise ConfigError(f"{path}: not a checkpoint of this model ({error_summary(error)}); "
                          "move or delete it to start the run afresh") from None
    # A checkpoint written before settings were saved has none to compare.
    difference = first_difference(state.get("settings", {}), _resumable_settings(config))
    if difference:
        field, saved, given = difference
        raise ConfigError(f"--resume: the run in {path} was started with {field} = {saved!r}, not {given!r}; "
                          "resume it with the same settings (only steps may change)")
    return step, seconds


def train_unet(
    config: TrainConfig,
    *,
    weights_path: Path,
    checkpoint_path: Path,
    log_path: Path,
    resume: bool,
    command: str = "",
    show_progress: bool = True,
    stop_after: int | None = None,
) -> dict:
    """Trains (or resumes) and exports the U-Net; returns the metadata written next to the weights.

    stop_after: run at most this many steps now (checkpointed; `resume` continues the same
    schedule later), e.g. to split a long run over sessions. A run that stops before
    `config.steps` writes no weights (`weights_path` may be the shipped detector): its metadata
    says how far it got. Without `resume`, an existing checkpoint is refused, not overwritten.
    """
    from tqdm import tqdm

    torch.manual_seed(config.seed)
    model = UNet(config.unet)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    scheduler_steps = max(1, config.steps)
    start_step, previous_seconds = 0, 0.0
    if resume and checkpoint_path.is_file():
        start_step, previous_seconds = _load_checkpoint(checkpoint_path, model, optimizer, config)
    elif checkpoint_path.is_file():
        raise ConfigError(f"--checkpoint: {checkpoint_path} already holds a run; pass --resume to continue it, "
                          f"or move it away to start afresh")
    elif resume:
        print(f"no checkpoint at {checkpoint_path}; starting from step 0")

    started = time.time()
    with tqdm(total=config.train_episodes + config.validation_episodes, desc="simulating scans", unit="episode",
              disable=not show_progress) as bar:
        images, labels = make_frames(config.scene, config.train_episodes, config.episode_steps,
                                     TRAIN_SEED + config.seed, progress=bar)
        val_images, val_labels = make_frames(config.scene, config.validation_episodes, config.episode_steps,
                                             VALIDATION_SEED + config.seed, progress=bar)
    val_x = torch.from_numpy(val_images[:, None].astype(np.float32))
    val_y = torch.from_numpy(val_labels.astype(np.float32))

    log_path.parent.mkdir(parents=True, exist_ok=True)
    checkpoint_path.parent.mkdir(parents=True, exist_ok=True)
    new_log = not (resume and log_path.is_file() and start_step > 0)
    log_file = log_path.open("w" if new_log else "a", newline="")
    writer = csv.writer(log_file)
    if new_log:
        writer.writerow(["step", "train_loss", "validation_loss", "learning_rate", "elapsed_s"])

    def validation_loss() -> float:
        model.eval()
        with torch.inference_mode():
            losses = [segmentation_loss(model(val_x[i:i + 256]), val_y[i:i + 256], config.leg_cell_weight).item()
                      for i in range(0, val_x.shape[0], 256)]
        model.train()
        return float(np.mean(losses))

    def save_checkpoint(step: int) -> None:
        temporary = checkpoint_path.with_suffix(".tmp")
        seconds = previous_seconds + time.time() - started
        torch.save({"model": model.state_dict(), "optimizer": optimizer.state_dict(), "step": step,
                    "train_seconds": seconds, "settings": _resumable_settings(config)}, temporary)
        temporary.replace(checkpoint_path)  # atomic: a crash never leaves half a checkpoint

    model.train()
    running = []
    step = start_step
    with tqdm(total=config.steps, initial=min(start_step, config.steps), desc="training U-Net", unit="step",
              disable=not show_progress) as bar:
        end_step = config.steps if stop_after is None else min(config.steps, start_step + stop_after)
        for step in range(start_step, end_step):
            # Cosine decay of the learning rate over the whole run, a pure function of the step.
            # (a Python float: numpy scalars would make the checkpoint unloadable with weights_only=True)
            lr = float(0.5 * config.learning_rate * (1 + np.cos(np.pi * step / scheduler_steps)))
            for group in optimizer.param_groups:
                group["lr"] = lr
            x, y = _batch(images, labels, np.random.default_rng([config.seed, step]), config.batch_size)
            loss = segmentation_loss(model(x), y, config.leg_cell_weight)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            running.append(loss.item())
            bar.update(1)
            done = step + 1
            if done % config.log_every == 0 or done == end_step:
                val = validation_loss()
                writer.writerow([done, f"{np.mean(running):.5f}", f"{val:.5f}", f"{lr:.6g}", f"{time.time() - started:.1f}"])
                log_file.flush()
                bar.set_postfix(train=f"{np.mean(running):.4f}", val=f"{val:.4f}")
                running = []
            if done % config.checkpoint_every == 0 or done == end_step:
                save_checkpoint(done)
    log_file.close()

    model.eval()
    final_validation = validation_loss()
    metadata = {
        "training": {
            "command": command,
            "config": to_dict(config),
            "steps": int(max(start_step, end_step)),
            "planned_steps": int(config.steps),
            "resumed_from_step": int(start_step),
            "wall_time_s": round(previous_seconds + time.time() - started, 1),
            "final_validation_loss": round(final_validation, 5),
            "machine": machine_description(),
            "torch": torch.__version__,
            "threads": torch.get_num_threads(),
        },
        "parameters": int(sum(p.numel() for p in model.parameters())),
        "grid": to_dict(config.scene.grid),
    }
    if end_step >= config.steps:
        save_unet(model, weights_path, metadata)
    return metadata


def fit_classical(config: TrainConfig, *, path: Path, episodes: int = 300, command: str = "") -> dict:
    """Fits the classical baseline's classifier on the training split and writes it as JSON."""
    from conav_drake.perception.detectors import fit_classical_detector

    started = time.time()
    data = simulate_episodes(config.scene, episodes, config.episode_steps, seed=(TRAIN_SEED + config.seed) * 10_007)
    ranges, legs, visible, _ = flatten_frames(data)
    detector = fit_classical_detector(ranges, legs, visible, config.scene.grid, config.scene.lidar)
    metadata = {"training": {"command": command, "scans": int(ranges.shape[0]), "seed": TRAIN_SEED + config.seed,
                             "wall_time_s": round(time.time() - started, 1),
                             "machine": machine_description()}}
    path.parent.mkdir(parents=True, exist_ok=True)
    detector.save(path, metadata)
    return metadata

"""A few training steps: the loss falls, checkpoints resume exactly, bad checkpoints are named."""

import csv

import pytest
import torch

from conav_drake.config import ConfigError
from conav_drake.perception.synthetic import SceneConfig
from conav_drake.perception.training import TrainConfig, train_unet
from conav_drake.perception.unet import UNetConfig, load_unet


def tiny_config(steps):
    return TrainConfig(unet=UNetConfig(base_channels=4, depth=2), scene=SceneConfig(max_other_people=1),
                       train_episodes=4, validation_episodes=1, episode_steps=4, steps=steps, batch_size=8,
                       learning_rate=1e-2, log_every=5, checkpoint_every=5)


def train(tmp_path, steps, resume=False, name="run", stop_after=None):
    torch.set_num_threads(1)
    return train_unet(tiny_config(steps), weights_path=tmp_path / f"{name}.safetensors",
                      checkpoint_path=tmp_path / f"{name}.pt", log_path=tmp_path / f"{name}.csv", resume=resume,
                      show_progress=False, stop_after=stop_after)


def test_loss_decreases_and_the_log_records_it(tmp_path):
    metadata = train(tmp_path, 15)
    rows = list(csv.DictReader((tmp_path / "run.csv").open()))
    assert [int(r["step"]) for r in rows] == [5, 10, 15]
    assert float(rows[-1]["train_loss"]) < float(rows[0]["train_loss"])
    assert float(rows[-1]["validation_loss"]) < float(rows[0]["validation_loss"])
    assert metadata["training"]["steps"] == 15
    model, info = load_unet(tmp_path / "run.safetensors")
    assert info["architecture"] == {"base_channels": 4, "depth": 2, "in_channels": 1}


def test_resuming_reproduces_an_uninterrupted_run(tmp_path):
    train(tmp_path, 10, name="straight")
    interrupted = train(tmp_path, 10, name="split", stop_after=5)
    assert interrupted["training"]["steps"] == 5
    assert not (tmp_path / "split.safetensors").exists()  # an unfinished run exports nothing
    with pytest.raises(ConfigError, match=r"--checkpoint: .*split.pt already holds a run; pass --resume"):
        train(tmp_path, 10, name="split")  # not started afresh over it
    metadata = train(tmp_path, 10, resume=True, name="split")
    assert metadata["training"]["resumed_from_step"] == 5
    straight, _ = load_unet(tmp_path / "straight.safetensors")
    split, _ = load_unet(tmp_path / "split.safetensors")
    for name, tensor in straight.state_dict().items():
        assert torch.allclose(tensor.float(), split.state_dict()[name].float(), atol=1e-6), name
    rows = list(csv.DictReader((tmp_path / "split.csv").open()))
    assert [int(r["step"]) for r in rows] == [5, 10]


def test_a_corrupt_checkpoint_is_reported(tmp_path):
    (tmp_path / "run.pt").write_bytes(b"garbage")
    with pytest.raises(ConfigError, match="not a checkpoint of this model .*; move or delete it") as raised:
        train(tmp_path, 5, resume=True)
    assert "\n" not in str(raised.value) and "weights_only" not in str(raised.value)  # one line, not torch's advice


def test_resuming_with_other_settings_is_refused(tmp_path):
    import dataclasses

    train(tmp_path, 10, stop_after=5)
    changed = dataclasses.replace(tiny_config(10), batch_size=4)
    with pytest.raises(ConfigError, match=r"--resume: the run in .*run.pt was started with batch_size = 8, not 4"):
        train_unet(changed, weights_path=tmp_path / "run.safetensors", checkpoint_path=tmp_path / "run.pt",
                   log_path=tmp_path / "run.csv", resume=True, show_progress=False)
    assert train(tmp_path, 15, resume=True)["training"]["resumed_from_step"] == 5  # a longer budget continues

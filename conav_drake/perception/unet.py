"""A small U-Net (Ronneberger et al. 2015, the paper's [48]) segmenting legs in occupancy images.

The network maps a (N, 1, rows, cols) occupancy image to per-cell leg logits of the same size.
It is kept small (a few thousand to tens of thousands of weights) so that one scan infers in a few
milliseconds on one CPU core; `UNetConfig` names the width and depth.

Weights are stored as safetensors (no pickle, so loading a file cannot run code) next to a JSON
file holding the architecture config and how the weights were trained. `load_unet` checks that the
file's tensors match the architecture and raises a ConfigError naming the file otherwise.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from conav_drake.config import ConfigError, check_range, from_dict, to_dict
from conav_drake.perception.files import read_json


@dataclass(frozen=True)
class UNetConfig:
    """Architecture: `depth` down-samplings, channels doubling from `base_channels`."""

    base_channels: int = 8
    depth: int = 3
    in_channels: int = 1

    def __post_init__(self):
        check_range("base_channels", self.base_channels, 1, 256)
        check_range("depth", self.depth, 1, 6)
        check_range("in_channels", self.in_channels, 1, 16)


def _double_conv(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    """Encoder-decoder with skip connections; output: one leg logit per cell."""

    def __init__(self, config: UNetConfig):
        super().__init__()
        self.config = config
        widths = [config.base_channels * 2**level for level in range(config.depth + 1)]
        self.encoders = nn.ModuleList(
            [_double_conv(config.in_channels, widths[0])]
            + [_double_conv(widths[i], widths[i + 1]) for i in range(config.depth)]
        )
        self.pool = nn.MaxPool2d(2)
        self.upsamplers = nn.ModuleList(
            [nn.ConvTranspose2d(widths[i + 1], widths[i], 2, stride=2) for i in reversed(range(config.depth))]
        )
        self.decoders = nn.ModuleList([_double_conv(2 * widths[i], widths[i]) for i in reversed(range(config.depth))])
        self.head = nn.Conv2d(widths[0], 1, 1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """(N, C, H, W) -> (N, H, W) logits; H and W must be divisible by 2**depth."""
        factor = 2**self.config.depth
        if image.shape[-1] % factor or image.shape[-2] % factor:
            raise ConfigError(f"UNet input: height and width must be multiples of {factor}, got {tuple(image.shape[-2:])}")
        skips = []
        x = image
        for level, encoder in enumerate(self.encoders):
            x = encoder(x if level == 0 else self.pool(x))
            skips.append(x)
        for upsample, decoder, skip in zip(self.upsamplers, self.decoders, reversed(skips[:-1])):
            x = decoder(torch.cat([upsample(x), skip], dim=1))
        return self.head(x)[:, 0]


def inference_forward(model: UNet):
    """`model.forward` in eval mode as a flat sequence of the same torch functional calls.

    For one small scan the nn.Module dispatch (about 50 module calls) costs as much as the
    convolutions; this skips it. Same ops, same arguments, so the output is bit-identical to
    `model(image)` (tests/perception/test_fast_paths.py checks it). Reads the weights live, so it
    follows the model's parameters; valid in eval mode only (batch norm uses running statistics).
    """
    F = nn.functional

    def conv(layer: nn.Conv2d, x):
        return F.conv2d(x, layer.weight, layer.bias, layer.stride, layer.padding, layer.dilation, layer.groups)

    def block(sequence: nn.Sequential, x):
        conv1, bn1, _, conv2, bn2, _ = sequence
        for c, bn in ((conv1, bn1), (conv2, bn2)):
            x = F.batch_norm(conv(c, x), bn.running_mean, bn.running_var, bn.weight, bn.bias, False, 0.0, bn.eps)
            x = F.relu(x, inplace=True)
        return x

    factor = 2**model.config.depth

    def pool(x):
        # MaxPool2d(2) as the maximum of the four strided quarters: exact, and ~4x faster than
        # max_pool2d's kernel (which also computes indices) for these small maps.
        return torch.maximum(torch.maximum(x[..., 0::2, 0::2], x[..., 0::2, 1::2]),
                             torch.maximum(x[..., 1::2, 0::2], x[..., 1::2, 1::2]))

    def forward(image: torch.Tensor) -> torch.Tensor:
        if model.training:
            raise ConfigError("inference_forward: the model must be in eval mode")
        if image.shape[-1] % factor or image.shape[-2] % factor:
            raise ConfigError(f"UNet input: height and width must be multiples of {factor}, got {tuple(image.shape[-2:])}")
        skips = []
        x = image
        for level, encoder in enumerate(model.encoders):
            x = block(encoder, x if level == 0 else pool(x))
            skips.append(x)
        for up, decoder, skip in zip(model.upsamplers, model.decoders, reversed(skips[:-1])):
            upsampled = F.conv_transpose2d(x, up.weight, up.bias, up.stride, up.padding, up.output_padding, up.groups, up.dilation)
            x = block(decoder, torch.cat([upsampled, skip], dim=1))
        return conv(model.head, x)[:, 0]

    return forward


def save_unet(model: UNet, path: str | Path, metadata: dict) -> None:
    """Writes the weights as safetensors and `path` with .json: architecture + training metadata."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {name: tensor.detach().contiguous() for name, tensor in model.state_dict().items()}
    save_file(state, str(path))
    info = {"architecture": to_dict(model.config), **metadata}
    path.with_suffix(".json").write_text(json.dumps(info, indent=2) + "\n")


def load_unet(path: str | Path) -> tuple[UNet, dict]:
    """The U-Net stored at `path` (safetensors + .json next to it), in eval mode, and its metadata."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    path = Path(path)
    info_path = path.with_suffix(".json")
    if not path.is_file():
        raise ConfigError(f"U-Net weights not found: {path}")
    info = read_json(info_path, "U-Net architecture file (written next to the weights)")
    config = from_dict(UNetConfig, info.get("architecture"), _path=f"{info_path}: architecture")
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as error:
        raise ConfigError(f"{path}: not a readable safetensors file: {error}") from None
    model = UNet(config)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    wrong = sorted(k for k in set(state) & set(expected) if state[k].shape != expected[k].shape)
    if missing or unexpected or wrong:
        raise ConfigError(
            f"{path}: weights do not match the architecture {to_dict(config)} in {info_path.name}: "
            f"missing {missing[:3]}, unexpected {unexpected[:3]}, wrong shape {wrong[:3]}"
        )
    model.load_state_dict(state)
    model.eval()
    return model, info

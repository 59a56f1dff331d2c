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
from conav_drake.weights import state_dict_problems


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


def inference_forward(model: UNet, fold_batch_norm: bool = False):
    """`model.forward` in eval mode as a flat sequence of torch functional calls.

    For one small scan the nn.Module dispatch (about 50 module calls) costs as much as the
    convolutions; this skips it. Unfolded, it makes the same calls with the same arguments, so the
    output is bit-identical to `model(image)` (tests/perception/test_fast_paths.py) and it reads
    the weights live. `fold_batch_norm` folds each eval-mode batch norm (an affine map per channel)
    into the convolution before it: 15 fewer kernels per scan (about 15 % of the U-Net's time),
    logits within ~5e-6 of `model(image)` (float32 rounding; docs/perception.md has the detector's
    metrics both ways); its folded weights are a snapshot, so build it again after training.
    Valid in eval mode only (batch norm uses running statistics).
    """
    if model.training:
        raise ConfigError("inference_forward: the model must be in eval mode")
    F = nn.functional

    def layers(sequence: nn.Sequential):
        """(weight, bias, padding, batch norm or None) of the block's two conv -> BN -> ReLU."""
        conv1, bn1, _, conv2, bn2, _ = sequence
        out = []
        for conv, bn in ((conv1, bn1), (conv2, bn2)):
            if not fold_batch_norm:
                out.append((conv.weight, conv.bias, conv.padding, bn))
                continue
            with torch.no_grad():
                scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
                bias = bn.bias - bn.running_mean * scale
                if conv.bias is not None:
                    bias = bias + conv.bias * scale
                out.append(((conv.weight * scale[:, None, None, None]).contiguous(), bias.contiguous(), conv.padding, None))
        return out

    def block(block_layers, x):
        for weight, bias, padding, bn in block_layers:
            x = F.conv2d(x, weight, bias, 1, padding)
            if bn is not None:
                x = F.batch_norm(x, bn.running_mean, bn.running_var, bn.weight, bn.bias, False, 0.0, bn.eps)
            x = F.relu(x, inplace=True)
        return x

    def pool(x):
        # MaxPool2d(2) as the maximum of the four strided quarters: exact, and ~4x faster than
        # max_pool2d's kernel (which also computes indices) for these small maps.
        return torch.maximum(torch.maximum(x[..., 0::2, 0::2], x[..., 0::2, 1::2]),
                             torch.maximum(x[..., 1::2, 0::2], x[..., 1::2, 1::2]))

    encoders = [layers(e) for e in model.encoders]
    decoders = [layers(d) for d in model.decoders]
    factor = 2**model.config.depth

    def forward(image: torch.Tensor) -> torch.Tensor:
        if model.training:
            raise ConfigError("inference_forward: the model must be in eval mode")
        if image.shape[-1] % factor or image.shape[-2] % factor:
            raise ConfigError(f"UNet input: height and width must be multiples of {factor}, got {tuple(image.shape[-2:])}")
        skips = []
        x = image
        for level, encoder in enumerate(encoders):
            x = block(encoder, x if level == 0 else pool(x))
            skips.append(x)
        for up, decoder, skip in zip(model.upsamplers, decoders, reversed(skips[:-1])):
            x = block(decoder, torch.cat([F.conv_transpose2d(x, up.weight, up.bias, up.stride), skip], dim=1))
        return F.conv2d(x, model.head.weight, model.head.bias)[:, 0]

    return forward


def save_unet(model: UNet, path: str | Path, metadata: dict) -> None:
    """Writes the weights as safetensors and `path` with .json: architecture + training metadata."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {name: tensor.detach().contiguous() for name, tensor in model.state_dict().items()}
    save_file(state, str(path))
    path.chmod(0o644)  # safetensors creates its files owner-only; shipped weights are shared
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
    if "architecture" not in info:
        raise ConfigError(f"{info_path}: no 'architecture' (written by save_unet beside the weights); "
                          f"its fields are {sorted(info)}")
    config = from_dict(UNetConfig, info["architecture"], _path=f"{info_path}: architecture")
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as error:
        raise ConfigError(f"{path}: not a readable safetensors file: {error}") from None
    model = UNet(config)
    problems = state_dict_problems(model, state)
    if problems:
        raise ConfigError(f"{path}: weights do not match the architecture {to_dict(config)} in {info_path.name}: "
                          + "; ".join(problems))
    model.load_state_dict(state)
    model.eval()
    return model, info

"""Slimmable layers (Yu et al. 2018): convolutions that run on the first ceil(rho * C) channels of
their weights (optionally never fewer than a floor), and switchable batch norm with one BatchNorm
per width.

``set_width(model, rho)`` sets the width of every slimmable layer in a model at once.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def active(channels: int, rho: float, floor: int = 1) -> int:
    """Channels kept at width rho: ceil(rho * C), at least ``floor`` (and at most C)."""
    return min(max(channels, 1), max(1, floor, math.ceil(rho * channels - 1e-9)))


class _Slim(nn.Module):
    """Mixin: a layer whose active input/output channel counts follow the model's width."""

    def __init__(self, slim_in: bool, slim_out: bool, min_channels: int = 1, min_in_channels: int | None = None):
        super().__init__()
        self.slim_in = slim_in
        self.slim_out = slim_out
        self.min_channels = int(min_channels)
        # the input's floor is the producing layer's output floor (another where the resolution changes)
        self.min_in_channels = self.min_channels if min_in_channels is None else int(min_in_channels)
        self.rho = 1.0

    def _counts(self, in_ch: int, out_ch: int) -> tuple[int, int]:
        return (active(in_ch, self.rho, self.min_in_channels) if self.slim_in else in_ch,
                active(out_ch, self.rho, self.min_channels) if self.slim_out else out_ch)

    def _sliced(self, weight: torch.Tensor, bias: torch.Tensor, w_index: tuple, o: int):
        """The active part of the weights; at inference a contiguous copy is kept per width, so
        a slimmed network runs as fast as a static one of that width (a strided slice does not)."""
        if self.training or torch.is_grad_enabled():
            return weight[w_index], bias[:o]
        key = (tuple((s.start, s.stop) for s in w_index), weight._version, bias._version, weight.device)
        cache = self.__dict__.setdefault("_inference_cache", {})
        if key not in cache:
            if len(cache) > 16:
                cache.clear()
            cache[key] = (weight[w_index].contiguous(), bias[:o].contiguous())
        return cache[key]


class SlimConv2d(_Slim):
    """Conv2d over the first ceil(rho * C) channels (at least ``min_channels`` out and
    ``min_in_channels`` in, by default the same); ``slim_in=False`` for the input layer (RGB),
    ``slim_out=False`` for the output layer."""

    def __init__(self, in_ch: int, out_ch: int, kernel_size: int, stride: int = 1, padding: int = 0,
                 dilation: int = 1, slim_in: bool = True, slim_out: bool = True, min_channels: int = 1,
                 min_in_channels: int | None = None):
        super().__init__(slim_in, slim_out, min_channels, min_in_channels)
        self.conv = nn.Conv2d(in_ch, out_ch, kernel_size, stride, padding, dilation)

    def active_weights(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The weights (out, in, k, k) and bias (out,) of the active channels at the current width."""
        c = self.conv
        i, o = self._counts(c.in_channels, c.out_channels)
        return self._sliced(c.weight, c.bias, (slice(0, o), slice(0, i)), o)

    def active_out(self) -> int:
        """Output channels at the current width."""
        return self._counts(self.conv.in_channels, self.conv.out_channels)[1]

    def is_readout(self) -> bool:
        """A 1x1 convolution to one channel of at most READOUT_MAX_INPUTS active inputs: run as
        :func:`weighted_channel_sum` (the depth head's output)."""
        c = self.conv
        i, o = self._counts(c.in_channels, c.out_channels)
        return (o == 1 and i <= READOUT_MAX_INPUTS and c.kernel_size == (1, 1) and c.stride == (1, 1)
                and c.padding == (0, 0))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c = self.conv
        w, b = self.active_weights()
        if self.is_readout():
            return weighted_channel_sum(x.unbind(1), w.view(-1), b)
        return F.conv2d(x, w, b, c.stride, c.padding, c.dilation)


READOUT_MAX_INPUTS = 8
"""A 1x1 convolution to one output channel from at most this many inputs runs as an elementwise
weighted sum: forward and backward at quick's training batch (16 x C x 72 x 128), oneDNN's convolution
to one channel took 16.8 ms at C = 4 and 3.4 ms at C = 8 against 1.3 and 2.1 ms summed (``python -m
cadence_bullet.bench network``, ``head_speedup``); more inputs (the paper shape's wider heads) were not
measured and keep the convolution."""


def weighted_channel_sum(channels: tuple[torch.Tensor, ...], weights: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """bias + sum_k channels[k] * weights[k], summed in that order: (N, 1, H, W) from C (N, H, W) maps.

    Elementwise, so the same floats at any batch size and memory layout (a reduction kernel's order
    follows the strides): cached predictions match live ones. The channels come from ``unbind``,
    whose backward writes each gradient into one tensor (a slice's backward zero-fills the whole
    input for each channel: 1.9x slower at 4 channels, 2.4x at 8).

    Args:
        channels: C maps, each (N, H, W); weights: (C,); bias: (1,).
    """
    out = channels[0] * weights[0] + bias
    for k in range(1, len(channels)):
        out = out + channels[k] * weights[k]
    return out.unsqueeze(1)


class SlimConvTranspose2d(_Slim):
    def __init__(self, in_ch: int, out_ch: int, kernel_size: int, stride: int = 1, padding: int = 0,
                 slim_in: bool = True, slim_out: bool = True, min_channels: int = 1,
                 min_in_channels: int | None = None):
        super().__init__(slim_in, slim_out, min_channels, min_in_channels)
        self.conv = nn.ConvTranspose2d(in_ch, out_ch, kernel_size, stride, padding)

    def forward(self, x: torch.Tensor, output_size: list[int] | None = None) -> torch.Tensor:
        c = self.conv
        i, o = self._counts(c.in_channels, c.out_channels)
        # ConvTranspose2d weights are (in, out, k, k)
        w, b = self._sliced(c.weight, c.bias, (slice(0, i), slice(0, o)), o)
        return F.conv_transpose2d(x, w, b, c.stride, c.padding)


class SwitchableBatchNorm2d(nn.Module):
    """One BatchNorm2d per width of ``rhos`` (over that width's channels, at least
    ``min_channels``); each keeps its own statistics."""

    def __init__(self, channels: int, rhos: tuple[float, ...], min_channels: int = 1):
        super().__init__()
        self.rhos = tuple(float(r) for r in rhos)
        self.bns = nn.ModuleList([nn.BatchNorm2d(active(channels, r, min_channels)) for r in self.rhos])
        self.rho = max(self.rhos)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.bns[self.index(self.rho)](x)

    def index(self, rho: float) -> int:
        for k, r in enumerate(self.rhos):
            if abs(r - rho) < 1e-9:
                return k
        raise ValueError(f"rho {rho} is not one of the network's widths {list(self.rhos)}")


def set_width(model: nn.Module, rho: float) -> None:
    """Set the width of every slimmable layer and switchable norm of ``model``.

    Raises:
        ValueError: rho is not one of the widths the model's switchable norms were built for.
    """
    for m in model.modules():
        if isinstance(m, SwitchableBatchNorm2d):
            m.index(rho)  # validate before changing anything
    for m in model.modules():
        if isinstance(m, (_Slim, SwitchableBatchNorm2d)):
            m.rho = float(rho)


@torch.no_grad()
def calibrate_batch_norm(model: nn.Module, batches: list[torch.Tensor], rhos: tuple[float, ...]) -> None:
    """Re-estimate every width's batch-norm statistics as plain averages over ``batches``.

    Training keeps running statistics with momentum while the weights move; a narrow width's lag
    behind its weights most (the US-Nets authors, Yu & Huang 2019, recompute them after training).
    Here each width's statistics are reset and averaged over the same images, with the model in
    train mode and no gradients; the weights are not touched. Leaves the model in eval mode at the
    widest width.

    Args:
        batches: model inputs, each (N, 3, H, W).
        rhos: the widths to calibrate.
    """
    norms = [m for m in model.modules() if isinstance(m, SwitchableBatchNorm2d)]
    model.train()
    for rho in rhos:
        set_width(model, rho)
        chosen = [m.bns[m.index(rho)] for m in norms]
        saved = [bn.momentum for bn in chosen]
        for bn in chosen:
            bn.reset_running_stats()
            bn.momentum = None  # None: a cumulative average over the batches, not an exponential one
        for x in batches:
            model(x)
        for bn, momentum in zip(chosen, saved, strict=True):
            bn.momentum = momentum
    set_width(model, max(rhos))
    model.eval()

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

    def __init__(self, slim_in: bool, slim_out: bool, min_channels: int = 1):
        super().__init__()
        self.slim_in = slim_in
        self.slim_out = slim_out
        self.min_channels = int(min_channels)
        self.rho = 1.0

    def _counts(self, in_ch: int, out_ch: int) -> tuple[int, int]:
        return (active(in_ch, self.rho, self.min_channels) if self.slim_in else in_ch,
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
    """Conv2d over the first ceil(rho * C) channels (at least ``min_channels``); ``slim_in=False``
    for the input layer (RGB), ``slim_out=False`` for the output layer."""

    def __init__(self, in_ch: int, out_ch: int, kernel_size: int, stride: int = 1, padding: int = 0,
                 dilation: int = 1, slim_in: bool = True, slim_out: bool = True, min_channels: int = 1):
        super().__init__(slim_in, slim_out, min_channels)
        self.conv = nn.Conv2d(in_ch, out_ch, kernel_size, stride, padding, dilation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c = self.conv
        i, o = self._counts(c.in_channels, c.out_channels)
        w, b = self._sliced(c.weight, c.bias, (slice(0, o), slice(0, i)), o)
        if o == 1 and i <= 4 and c.kernel_size == (1, 1) and c.stride == (1, 1) and c.padding == (0, 0):
            # a weighted sum of few channels (the depth head at narrow widths): oneDNN's 1x1 convolution
            # to one channel costs 2.6x (4 inputs) to 4.8x (1 input) as much, forward and backward, on
            # a CPU (at 8 inputs it is faster: python -m cadence_bullet.bench mde). Summed channel by
            # channel in a fixed order, elementwise: the same floats at any batch size and layout (a
            # reduction kernel's order follows the strides), so cached predictions match live ones
            out = x[:, :1] * w[0, 0] + b.view(1, 1, 1, 1)
            for k in range(1, i):
                out = out + x[:, k:k + 1] * w[0, k]
            return out
        return F.conv2d(x, w, b, c.stride, c.padding, c.dilation)


class SlimConvTranspose2d(_Slim):
    def __init__(self, in_ch: int, out_ch: int, kernel_size: int, stride: int = 1, padding: int = 0,
                 slim_in: bool = True, slim_out: bool = True, min_channels: int = 1):
        super().__init__(slim_in, slim_out, min_channels)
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

"""SlimmableDepthNet: the DGNLNet depth-branch shape with a runtime width rho.

Hidden widths, for the static width constant alpha: encoder 4 x Conv(k4, s2, p1)
3 -> a/8 -> a/4 -> a/2 -> a; middle 3 x Conv(k3) at a with dilation 2, 4, 2; decoder
4 x ConvTranspose(k4, s2, p1) a -> a/2 -> a/4 -> a/8 -> a/8 with additive skips to the encoder
features of equal width; head Conv3x3 (a/8) + Conv1x1 -> 1, sigmoid, times max_depth. Switchable
batch norm + an activation (DGNLNet's SELU, or ReLU) after every hidden layer. ``image_skip`` (not
DGNLNet's) adds a Conv3x3 3 -> a/8 of the normalised image to the head's convolution, before its norm:
the first encoder layer halves the resolution, so without it the head sees the image's full-resolution
detail only through the decoder. ``encoder_residuals`` (not DGNLNet's) adds that many residual blocks
x + act(bn(Conv3x3(x))) after each encoder stage at 1/4 resolution and below (RESIDUAL_STAGES): DGNLNet
goes from pixels to 1/16 resolution in four single convolutions. ``signed_head`` (not DGNLNet's) reads
the head's normalised features with both signs, a 1x1 convolution of relu(x) plus one of relu(-x), in
place of the activation and one 1x1 convolution: with one sign a narrow width whose few output weights
share a sign can only move its depth one way from the bias, and is trapped where its features die
(docs/ablations.md). At width rho every hidden layer keeps its first ceil(rho * C) channels; the RGB input
and the depth output keep theirs.
A static network is the same class with rhos = (1,). Width 0 never runs the network: see :func:`predict_depth`.

``min_channels`` > 1 (not the paper's) keeps at least that many channels in every hidden layer: at
alpha 64 and rho 1/8 the paper's rule leaves one channel at full resolution. Such a width does
more work than a static network of size alpha * rho, and so does the image skip at any width;
:func:`priced_size` gives the size of DGNLNet's static network of equal multiply-accumulates, the size
an energy profile prices it at. ``deep_min_channels`` (not the paper's) is a second, higher floor for
the hidden layers at 1/4 resolution and below (DEEP_LEVEL), where a channel costs 1/16 to 1/256 of one
at full resolution: capacity for the narrow widths where it is cheap (docs/ablations.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import torch
from torch import nn

from cadence_bullet.config import DEPTH_ACTIVATIONS
from cadence_bullet.perception.slim import (
    SlimConv2d,
    SlimConvTranspose2d,
    SwitchableBatchNorm2d,
    active,
    set_width,
    weighted_channel_sum,
)

RGB_MEAN = (0.485, 0.456, 0.406)
RGB_STD = (0.229, 0.224, 0.225)
ACTIVATIONS = {"relu": nn.ReLU, "selu": nn.SELU}
"""The activation modules by the names config.DEPTH_ACTIVATIONS lists (besides ``auto``)."""
assert set(ACTIVATIONS) | {"auto"} == set(DEPTH_ACTIVATIONS), "config.DEPTH_ACTIVATIONS and ACTIVATIONS disagree"
RESIDUAL_STAGES = (1, 2, 3)
"""The encoder stages (0: the first, at 1/2 resolution) that ``encoder_residuals`` deepens: those at
1/4, 1/8 and 1/16 resolution, where a 3x3 convolution of the stage's width costs 1.5 M
multiply-accumulates at quick's alpha 64 (at 1/2 resolution an 8-channel one is slow per
multiply-accumulate on a CPU; config.MDEConfig.encoder_residuals has the measurements)."""
DEEP_LEVEL = 2
"""The first resolution level (0: full, k: 1/2^k) that ``deep_min_channels`` floors: 1/4, 1/8 and
1/16 resolution, quick's padded 20 x 32, 10 x 16 and 5 x 8 maps."""
RELU_MIN_CHANNELS = 4
"""``auto`` picks ReLU only where every hidden layer keeps at least this many channels at every width:
narrower ReLU layers die (config.MDEConfig.activation has the measurements)."""


def resolve_activation(activation: str, alpha: int, rhos: tuple[float, ...], min_channels: int = 1) -> str:
    """The activation a network of this shape trains with: ``activation`` itself, or for ``auto`` ReLU
    where its narrowest hidden layer (alpha / 8 channels at the narrowest width) keeps at least
    RELU_MIN_CHANNELS channels, else SELU."""
    if activation != "auto":
        return activation
    return "relu" if active(alpha // 8, min(rhos), min_channels) >= RELU_MIN_CHANNELS else "selu"


@dataclass(frozen=True)
class NetworkSpec:
    """The shape of a slimmable depth network: what its weights' layout and its price depend on.

    The network (:class:`SlimmableDepthNet`), a model folder's config.json (``network``), the energy
    pricing (:meth:`priced_size_at`) and the benchmarks read it; a new switch is one field here and its
    use in the network (and in :func:`macs` where it changes the work). The defaults are DGNLNet's,
    the paper's network: a config.json written before a switch existed, which leaves it out, means
    its default. The fields are :class:`SlimmableDepthNet`'s arguments (its docstring says what
    each does); ``max_depth`` in metres, ``rhos`` sorted largest first.
    """

    alpha: int = 64
    rhos: tuple[float, ...] = (1.0,)
    max_depth: float = 255.0
    min_channels: int = 1
    activation: str = "selu"
    image_skip: bool = False
    encoder_residuals: int = 0
    signed_head: bool = False
    deep_min_channels: int = 0

    def __post_init__(self):
        if int(self.alpha) < 8 or int(self.alpha) % 8:
            raise ValueError(f"alpha {self.alpha} must be a multiple of 8")
        rhos = tuple(sorted({float(r) for r in self.rhos}, reverse=True))
        if not rhos or not all(0.0 < r <= 1.0 for r in rhos):
            raise ValueError(f"rhos {list(rhos)} must be non-empty and each in (0, 1]")
        if int(self.min_channels) < 1:
            raise ValueError(f"min_channels {self.min_channels} must be >= 1")
        if int(self.deep_min_channels) < 0:
            raise ValueError(f"deep_min_channels {self.deep_min_channels} must be >= 0")
        if int(self.encoder_residuals) < 0:
            raise ValueError(f"encoder_residuals {self.encoder_residuals} must be >= 0")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation {self.activation!r} is not one of {', '.join(ACTIVATIONS)}")
        for name, value in (("alpha", int(self.alpha)), ("rhos", rhos), ("max_depth", float(self.max_depth)),
                            ("min_channels", int(self.min_channels)), ("image_skip", bool(self.image_skip)),
                            ("encoder_residuals", int(self.encoder_residuals)),
                            ("signed_head", bool(self.signed_head)),
                            ("deep_min_channels", int(self.deep_min_channels))):
            object.__setattr__(self, name, value)

    @classmethod
    def from_config(cls, cfg) -> NetworkSpec:
        """The shape an MDEConfig trains, its ``auto`` activation resolved."""
        activation = resolve_activation(cfg.activation, cfg.alpha, tuple(cfg.rhos), cfg.min_channels)
        return cls(cfg.alpha, tuple(cfg.rhos), cfg.max_depth_m, cfg.min_channels, activation, cfg.image_skip,
                   cfg.encoder_residuals, cfg.signed_head, cfg.deep_min_channels)

    @classmethod
    def from_json(cls, network: dict) -> NetworkSpec:
        """The spec a config.json's ``network`` object holds (a field it leaves out: the default);
        KeyError for a key that is not a field, ValueError for a value out of range."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(network) - names)
        if unknown:
            raise KeyError(f"unknown network keys {unknown}")
        return cls(**network)

    @classmethod
    def switch_defaults(cls) -> dict:
        """Every switch (each field but alpha, rhos and max_depth) at its default: the paper's network."""
        return {f.name: f.default for f in fields(cls) if f.name not in ("alpha", "rhos", "max_depth")}

    def to_json(self) -> dict:
        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v for f in fields(self)}

    def priced_size_at(self, rho: float, height_px: int, width_px: int) -> float:
        """The size an energy profile prices width rho at, for images of ``height_px`` x ``width_px``
        (:func:`priced_size`)."""
        return priced_size(self.alpha, rho, self.min_channels, height_px, width_px, self.image_skip,
                           self.encoder_residuals, self.signed_head, self.deep_min_channels)


class SlimmableDepthNet(nn.Module):
    """Args:
        alpha: static width constant (the widest hidden layers have alpha channels); >= 8.
        rhos: widths the network is trained for, each in (0, 1].
        max_depth: depth of the sigmoid's upper end, metres.
        min_channels: every hidden layer keeps at least this many channels at any width (1: the
            paper's ceil(rho * C)).
        deep_min_channels: the hidden layers at 1/4 resolution and below (DEEP_LEVEL) keep at least
            this many (0: ``min_channels`` there too).
        activation: after every hidden layer's norm, one of ACTIVATIONS (``selu``: DGNLNet's).
        image_skip: the head also convolves the normalised image (at full resolution).
        encoder_residuals: residual 3x3 blocks after each encoder stage of RESIDUAL_STAGES (0: DGNLNet's).
        signed_head: the depth output reads relu(x) and relu(-x) of the head's normalised features
            (False: the activation and one 1x1 convolution, DGNLNet's).

    Input: (N, 3, H, W) uint8 RGB (normalised inside). Output: (N, 1, H, W) float32 metres.
    """

    def __init__(self, alpha: int = 64, rhos: tuple[float, ...] = (1.0,), **switches):
        super().__init__()
        self.spec = spec = NetworkSpec(alpha, tuple(rhos), **switches)
        rhos = spec.rhos
        self.alpha, self.rhos, self.max_depth = spec.alpha, spec.rhos, spec.max_depth
        self.min_channels = m = spec.min_channels
        self.deep_min_channels = spec.deep_min_channels
        f = lambda level: level_floor(level, m, self.deep_min_channels)  # noqa: E731 (level k: 1/2^k resolution)
        a = self.alpha
        bn = lambda c, level: SwitchableBatchNorm2d(c, rhos, f(level))  # noqa: E731
        enc = [3, a // 8, a // 4, a // 2, a]  # enc[i] at level i
        self.enc = nn.ModuleList([SlimConv2d(enc[i], enc[i + 1], 4, 2, 1, slim_in=i > 0, min_channels=f(i + 1),
                                             min_in_channels=f(i)) for i in range(4)])
        self.enc_bn = nn.ModuleList([bn(c, i + 1) for i, c in enumerate(enc[1:])])
        self.encoder_residuals = k = spec.encoder_residuals
        # res[i]: the blocks after encoder stage i (empty outside RESIDUAL_STAGES)
        self.res = nn.ModuleList([nn.ModuleList([SlimConv2d(c, c, 3, 1, 1, min_channels=f(i + 1))
                                                 for _ in range(k if i in RESIDUAL_STAGES else 0)])
                                  for i, c in enumerate(enc[1:])])
        self.res_bn = nn.ModuleList([nn.ModuleList([bn(c, i + 1) for _ in range(k if i in RESIDUAL_STAGES else 0)])
                                     for i, c in enumerate(enc[1:])])
        self.mid = nn.ModuleList([SlimConv2d(a, a, 3, 1, d, dilation=d, min_channels=f(4)) for d in (2, 4, 2)])
        self.mid_bn = nn.ModuleList([bn(a, 4) for _ in range(3)])
        dec = [a, a // 2, a // 4, a // 8, a // 8]  # dec[i] from level 4 - i to 3 - i
        self.dec = nn.ModuleList([SlimConvTranspose2d(dec[i], dec[i + 1], 4, 2, 1, min_channels=f(3 - i),
                                                      min_in_channels=f(4 - i)) for i in range(4)])
        self.dec_bn = nn.ModuleList([bn(c, 3 - i) for i, c in enumerate(dec[1:])])
        self.head = SlimConv2d(a // 8, a // 8, 3, 1, 1, min_channels=m)
        self.head_bn = bn(a // 8, 0)
        self.out = SlimConv2d(a // 8, 1, 1, slim_out=False, min_channels=m)
        self.signed_head = spec.signed_head
        # the readout of relu(-x); its bias adds to out's (both start at PyTorch's default init)
        self.out_negative = SlimConv2d(a // 8, 1, 1, slim_out=False, min_channels=m) if spec.signed_head else None
        self.image_skip = spec.image_skip
        self.image_conv = SlimConv2d(3, a // 8, 3, 1, 1, slim_in=False, min_channels=m) if spec.image_skip else None
        self.activation = spec.activation
        self.act = ACTIVATIONS[spec.activation]()
        self.register_buffer("mean", torch.tensor(RGB_MEAN).view(1, 3, 1, 1) * 255.0)
        self.register_buffer("std", torch.tensor(RGB_STD).view(1, 3, 1, 1) * 255.0)

    @classmethod
    def from_spec(cls, spec: NetworkSpec) -> SlimmableDepthNet:
        """A freshly initialised network of ``spec``'s shape."""
        return cls(**spec.to_json())

    @classmethod
    def from_config(cls, cfg) -> SlimmableDepthNet:
        """The network an MDEConfig trains (NetworkSpec.from_config)."""
        return cls.from_spec(NetworkSpec.from_config(cfg))

    @property
    def rho(self) -> float:
        """The width the network runs at (every slimmable layer holds the same one)."""
        return self.head_bn.rho

    def set_width(self, rho: float) -> None:
        set_width(self, rho)

    def _image(self, rgb: torch.Tensor) -> torch.Tensor:
        """The normalised image (N, 3, H', W'), replicate-padded to H', W' multiples of 16."""
        h, w = rgb.shape[-2:]
        x = (rgb.float() - self.mean) / self.std
        ph, pw = (-h) % 16, (-w) % 16  # four stride-2 stages: pad to a multiple of 16, crop after
        if ph or pw:
            x = nn.functional.pad(x, (0, pw, 0, ph), mode="replicate")
        return x

    def shared_stem(self, rgb: torch.Tensor) -> SharedStem:
        """The work on the image itself that every width of one training step repeats, done once at
        the widest width: a narrower width's first encoder convolution and image-skip convolution
        are the first channels of the widest one's (their input, the image, is not slimmed). The
        network's width is left as it was."""
        was = self.rho
        set_width(self, self.rhos[0])
        try:
            image = self._image(rgb)
            return SharedStem(image, self.enc[0](image),
                              self.image_conv(image) if self.image_conv is not None else None)
        finally:
            set_width(self, was)

    def forward(self, rgb: torch.Tensor, stem: SharedStem | None = None) -> torch.Tensor:
        """Depth (N, 1, H, W) metres of (N, 3, H, W) RGB at the current width; ``stem`` (from
        :meth:`shared_stem` on the same images) replaces the image-level work with slices of it."""
        n, _, h, w = rgb.shape
        image = self._image(rgb) if stem is None else stem.image
        x, skips = image, []
        for k, (conv, bn, res, res_bn) in enumerate(zip(self.enc, self.enc_bn, self.res, self.res_bn, strict=True)):
            x = stem.enc0[:, :conv.active_out()] if stem is not None and k == 0 else conv(x)
            x = self.act(bn(x))
            for block, block_bn in zip(res, res_bn, strict=True):
                x = x + self.act(block_bn(block(x)))
            skips.append(x)
        for conv, bn in zip(self.mid, self.mid_bn, strict=True):
            x = self.act(bn(conv(x)))
        for i, (conv, bn) in enumerate(zip(self.dec, self.dec_bn, strict=True)):
            x = self.act(bn(conv(x)))
            if i < 3:  # decoder outputs a/2, a/4, a/8 meet encoder features of the same width
                x = x + skips[2 - i]
        x = self.head(x)
        if self.image_conv is not None:
            x = x + (self.image_conv(image) if stem is None else stem.image_skip[:, :self.image_conv.active_out()])
        x = self.head_bn(x)
        if self.out_negative is not None:
            z = self._signed_readout(x)
        else:
            z = self.out(self.act(x))
        d = torch.sigmoid(z) * self.max_depth
        return d[:, :, :h, :w]

    def _signed_readout(self, x: torch.Tensor) -> torch.Tensor:
        """out(relu(x)) + out_negative(relu(-x)) of the head's normalised (N, C, H, W) features."""
        if not self.out.is_readout():
            return self.out(torch.relu(x)) + self.out_negative(torch.relu(-x))
        # channel by channel: relu of the whole (N, C, H, W) tensor, then the sums, cost 2-3x as much in training
        channels = x.unbind(1)
        (w_pos, b_pos), (w_neg, b_neg) = self.out.active_weights(), self.out_negative.active_weights()
        return (weighted_channel_sum(tuple(torch.relu(c) for c in channels), w_pos.view(-1), b_pos)
                + weighted_channel_sum(tuple(torch.relu(-c) for c in channels), w_neg.view(-1), b_neg))

    def config(self) -> dict:
        """The network's shape as a model folder's config.json stores it (NetworkSpec.to_json)."""
        return self.spec.to_json()


@dataclass(frozen=True)
class SharedStem:
    """What :meth:`SlimmableDepthNet.shared_stem` computes once per training step for every width.

    image: (N, 3, H', W') the normalised, padded image; enc0: (N, C1, H'/2, W'/2) the first encoder
    convolution's output at the widest width, before its norm; image_skip: (N, C0, H', W') the
    image-skip convolution's at the widest width, or None (no image skip).
    """

    image: torch.Tensor
    enc0: torch.Tensor
    image_skip: torch.Tensor | None

    def leaves(self) -> SharedStem:
        """The same tensors detached as leaves that collect each width's gradient (their ``.grad``
        sums over the widths' backward passes): pass these to the widths' forwards."""
        leaf = lambda t: None if t is None else t.detach().requires_grad_()  # noqa: E731
        return SharedStem(self.image, leaf(self.enc0), leaf(self.image_skip))

    def backward(self, leaves: SharedStem) -> None:
        """Carry the widths' summed gradient in ``leaves`` back through the shared convolutions
        once (what each width's backward would have done into the same weights)."""
        pairs = [(t, g.grad) for t, g in ((self.enc0, leaves.enc0), (self.image_skip, leaves.image_skip))
                 if t is not None and g.grad is not None]
        if pairs:
            torch.autograd.backward([t for t, _ in pairs], [g for _, g in pairs])


def level_floor(level: int, min_channels: int, deep_min_channels: int = 0) -> int:
    """The channel floor of a hidden layer at resolution 1/2^level: ``deep_min_channels`` from
    DEEP_LEVEL on (where it is above ``min_channels``), else ``min_channels``."""
    return max(min_channels, deep_min_channels) if level >= DEEP_LEVEL else min_channels


def macs(alpha: int, rho: float, height: int, width: int, min_channels: int = 1, image_skip: bool = False,
         encoder_residuals: int = 0, signed_head: bool = False, deep_min_channels: int = 0) -> int:
    """Multiply-accumulates of one forward pass at width rho on an (height, width) image."""
    h, w = math.ceil(height / 16) * 16, math.ceil(width / 16) * 16
    a = alpha
    c = lambda ch, level: active(ch, rho, level_floor(level, min_channels, deep_min_channels))  # noqa: E731
    total, chans = 0, [3, c(a // 8, 1), c(a // 4, 2), c(a // 2, 3), c(a, 4)]  # chans[i]: level i
    for i in range(4):
        total += (h >> (i + 1)) * (w >> (i + 1)) * chans[i] * chans[i + 1] * 16
        if i in RESIDUAL_STAGES:
            total += encoder_residuals * (h >> (i + 1)) * (w >> (i + 1)) * chans[i + 1] ** 2 * 9
    total += 3 * (h >> 4) * (w >> 4) * c(a, 4) * c(a, 4) * 9
    dec = [c(a, 4), c(a // 2, 3), c(a // 4, 2), c(a // 8, 1), c(a // 8, 0)]  # dec[i]: level 4 - i
    for i in range(4):
        total += (h >> (4 - i)) * (w >> (4 - i)) * dec[i] * dec[i + 1] * 16
    total += h * w * (c(a // 8, 0) ** 2 * 9 + c(a // 8, 0) * (2 if signed_head else 1))
    if image_skip:
        total += h * w * 3 * c(a // 8, 0) * 9
    return int(total)


def priced_size(alpha: int, rho: float, min_channels: int = 1, height: int = 72, width: int = 128,
                image_skip: bool = False, encoder_residuals: int = 0, signed_head: bool = False,
                deep_min_channels: int = 0) -> float:
    """The network size an energy profile prices width rho at: alpha * rho for DGNLNet's shape under
    the paper's rule (``min_channels`` 1, no deep floor, no image skip, no encoder residuals, no signed head); otherwise
    the size of DGNLNet's static network (rho 1, none of those) of equal multiply-accumulates, log-linear
    between the static sizes alpha * 2^k (up to 4 alpha; never below alpha * rho). The image size sets
    how much the full-resolution layers weigh (quick's 72 x 128 by default)."""
    nominal = alpha * rho
    if (max(min_channels, deep_min_channels) <= 1 and not image_skip and not encoder_residuals
            and not signed_head) or rho == 0:
        return nominal
    target = macs(alpha, rho, height, width, min_channels, image_skip, encoder_residuals, signed_head,
                  deep_min_channels)
    sizes = [4 * alpha / 2**k for k in range(14) if 4 * alpha / 2**k >= 1]  # static sizes, largest first
    work = [macs(max(round(s), 1), 1.0, height, width) for s in sizes]
    for big, small, w_big, w_small in zip(sizes, sizes[1:], work, work[1:], strict=False):
        if w_small <= target <= w_big:
            t = math.log(target / w_small) / math.log(w_big / w_small) if w_big > w_small else 0.0
            return max(nominal, small * (big / small) ** t)
    return max(nominal, sizes[-1] if target < work[-1] else sizes[0])


@torch.no_grad()
def predict_depth(model: SlimmableDepthNet, rgb: np.ndarray | None, rho: float,
                  shape: tuple[int, int] | None = None) -> np.ndarray:
    """Depth (H, W) float32 metres from one uint8 (H, W, 3) image at width rho.

    rho = 0 is the paper's skip: no image is needed (pass None), nothing runs, and the result is
    a zero-filled map of ``shape``.
    """
    if rho == 0:
        if shape is None:
            raise ValueError("rho = 0 needs the output shape (no image is acquired)")
        return np.zeros(shape, np.float32)
    if rgb is None:
        raise ValueError(f"rho {rho} needs an image")
    was_training = model.training
    model.eval()
    model.set_width(rho)
    out = model(torch.from_numpy(np.array(rgb, np.uint8)).permute(2, 0, 1)[None])  # a writable copy
    model.train(was_training)
    return out[0, 0].numpy()

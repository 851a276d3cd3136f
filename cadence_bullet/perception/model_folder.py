"""A trained model folder, read: its network's shape (``ModelSpec``), the name its predictions go
by (``model_checksum``) and its best weights (``load_model``). What writes the folder is
:mod:`cadence_bullet.perception.train`; everything that only reads a model imports this module.

A model folder holds ``config.json`` (the network: alpha, widths, depth range, its switches; the
image size; the training config; the data set) and ``best.safetensors`` (the best validation epoch's
weights), besides the training's own files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from cadence_bullet.errors import DatasetError
from cadence_bullet.fsutil import sha256_file
from cadence_bullet.perception.network import SlimmableDepthNet, priced_size

NETWORK_BEFORE_SWITCHES = {"min_channels": 1, "activation": "selu", "image_skip": False, "encoder_residuals": 0,
                           "signed_head": False, "deep_min_channels": 0}
"""What a model folder's config.json from before the channel floor, the activation switch, the
image skip, the encoder residuals, the signed head and the deep floor means by leaving them out: the
paper's network."""

@dataclass(frozen=True)
class ModelSpec:
    """What a model folder holds: the network's alpha, its widths (largest first), the depth range
    (metres), the image size it was trained on (pixels), its channel floor, its activation, its
    image skip, its encoder residual blocks per stage, its signed head and its deep floor."""

    alpha: int
    rhos: tuple[float, ...]
    max_depth_m: float
    height_px: int
    width_px: int
    min_channels: int = 1
    activation: str = "selu"
    image_skip: bool = False
    encoder_residuals: int = 0
    signed_head: bool = False
    deep_min_channels: int = 0

    def network(self) -> SlimmableDepthNet:
        """A freshly initialised network of this shape (load weights into it)."""
        return SlimmableDepthNet(self.alpha, self.rhos, self.max_depth_m, self.min_channels, self.activation,
                                 self.image_skip, self.encoder_residuals, self.signed_head, self.deep_min_channels)

    def priced_size(self, rho: float) -> float:
        """The network size an energy profile prices width rho at (perception.network.priced_size)."""
        return priced_size(self.alpha, rho, self.min_channels, self.height_px, self.width_px, self.image_skip,
                           self.encoder_residuals, self.signed_head, self.deep_min_channels)


def model_spec(folder: str | Path) -> ModelSpec:
    """The spec of a trained model folder, from its config.json; DatasetError where it is missing
    or malformed."""
    path = Path(folder) / "config.json"
    try:
        c = json.loads(path.read_text())
        net, image = {**NETWORK_BEFORE_SWITCHES, **c["network"]}, c["image"]
        return ModelSpec(int(net["alpha"]), tuple(float(r) for r in net["rhos"]), float(net["max_depth"]),
                         int(image["height_px"]), int(image["width_px"]), int(net["min_channels"]),
                         str(net["activation"]), bool(net["image_skip"]), int(net["encoder_residuals"]),
                         bool(net["signed_head"]), int(net["deep_min_channels"]))
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing (train the model first)") from None
    except (ValueError, KeyError, TypeError) as e:
        raise DatasetError(f"{path}: malformed ({type(e).__name__}: {e})") from None


def model_checksum(folder: str | Path) -> str:
    """16 hex digits of the sha256 of the model's best weights: the name its predictions go by."""
    weights = Path(folder) / "best.safetensors"
    if not weights.is_file():
        raise DatasetError(f"{weights}: missing (training has not finished an epoch)")
    return sha256_file(weights)[:16]


def load_model(folder: str | Path) -> SlimmableDepthNet:
    """The best checkpoint of a trained model folder (safetensors + config.json)."""
    from safetensors.torch import load_file

    folder = Path(folder)
    spec = model_spec(folder)
    try:
        net = spec.network()
    except (ValueError, TypeError) as e:
        raise DatasetError(f"{folder / 'config.json'}: malformed ({type(e).__name__}: {e})") from None
    weights = folder / "best.safetensors"
    if not weights.is_file():
        raise DatasetError(f"{weights}: missing (training has not finished an epoch)")
    try:
        net.load_state_dict(load_file(str(weights)))
    except Exception as e:  # noqa: BLE001 (safetensors' error type, torch's size mismatch: any means unusable)
        raise DatasetError(f"{weights}: unreadable or not this network's weights (truncated or corrupt?): "
                           f"{type(e).__name__}: {str(e).splitlines()[0][:160]}") from None
    return net.eval()

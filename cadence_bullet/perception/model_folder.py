"""A trained model folder, read: its network's shape (``ModelSpec``), the name its predictions go
by (``model_checksum``) and its best weights (``load_model``). What writes the folder is
:mod:`cadence_bullet.perception.train`; everything that only reads a model imports this module.

A model folder holds ``config.json`` (the network: alpha, widths, depth range, its switches; the
image size; the training config; the data set) and ``best.safetensors`` (the best validation epoch's
weights), besides the training's own files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

from cadence_bullet.errors import DatasetError
from cadence_bullet.fsutil import sha256_file
from cadence_bullet.perception.network import NetworkSpec, SlimmableDepthNet


@dataclass(frozen=True)
class ModelSpec(NetworkSpec):
    """What a model folder holds: its network's shape (the NetworkSpec fields) and the image size it
    was trained on (pixels), which sets the price of each width."""

    height_px: int = 72
    width_px: int = 128

    def network(self) -> SlimmableDepthNet:
        """A freshly initialised network of this shape (load weights into it)."""
        return SlimmableDepthNet.from_spec(NetworkSpec(**{f.name: getattr(self, f.name) for f in fields(NetworkSpec)}))

    def priced_size(self, rho: float) -> float:
        """The network size an energy profile prices width rho at (perception.network.priced_size)."""
        return self.priced_size_at(rho, self.height_px, self.width_px)


def model_spec(folder: str | Path) -> ModelSpec:
    """The spec of a trained model folder, from its config.json; DatasetError where it is missing
    or malformed."""
    path = Path(folder) / "config.json"
    try:
        c = json.loads(path.read_text())
        net = NetworkSpec.from_json(c["network"])
        return ModelSpec(**net.to_json(), height_px=int(c["image"]["height_px"]),
                         width_px=int(c["image"]["width_px"]))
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

"""Train the slimmable depth network: every optimizer step sums the depth loss (and optionally a
gradient-matching term) over all widths or the sandwich rule's three, largest first (optionally with
in-place distillation from the full width, optionally the widest width alone in the first epochs),
AdamW with weight decay, cosine learning rate, optional flips and colour jitter, every width's
batch-norm statistics recomputed before each validation, early stopping, the best checkpoint as
safetensors plus a JSON config, TensorBoard logs, resumable after a kill.

Output folder::

    config.json          the network (alpha, rhos, max_depth), image size, training config, data set
    best.safetensors     weights of the best validation epoch
    last.pt              weights, optimizer, scheduler, epoch, counters (resume; weights_only load)
    history.json         per-epoch training loss, validation metrics, learning rate, seconds
    tb/                  TensorBoard events
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from cadence_bullet import seeds
from cadence_bullet.config import DEPTH_LOSSES, MDEConfig
from cadence_bullet.errors import DatasetError
from cadence_bullet.folders import OneOrMore, as_list
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json, sha256_file
from cadence_bullet.malloc import retain_freed_memory
from cadence_bullet.outputs import owns_output
from cadence_bullet.perception.metrics import DepthMetrics
from cadence_bullet.perception.model_folder import load_model
from cadence_bullet.perception.network import NetworkSpec, SlimmableDepthNet, resolve_activation
from cadence_bullet.perception.slim import calibrate_batch_norm

LOSS_FLOOR_M = 0.5
"""Depths are floored here (metres) before a log or an inverse: the camera's near plane is 0.1 m,
the metrics start at 1 m."""


def depth_loss(pred: torch.Tensor, target: torch.Tensor, kind: str, max_depth: float) -> torch.Tensor:
    """Mean per-pixel loss between two (N, 1, H, W) depth maps in metres.

    ``l1``: |pred - target| / max_depth, the paper's (every metre weighs the same, so the far street
    and the sky dominate); ``log_l1``: |log pred - log target| (a relative error: 1 m at 4 m weighs
    as much as 8 m at 32 m); ``inv_l1``: |f / pred - f / target| with f the 0.5 m floor (weighs the
    nearest pixels most); ``rel_l1``: |pred - target| / target, the AbsRel metric itself (an
    error of a near pixel weighs more than a far one's, and predicting too far costs more than too
    near: where a pixel is uncertain, the nearer guess is the cheaper one, as it is for a drone).
    """
    if kind == "l1":
        return (pred - target).abs().mean() / max_depth
    p, t = pred.clamp_min(LOSS_FLOOR_M), target.clamp_min(LOSS_FLOOR_M)
    if kind == "log_l1":
        return (p.log() - t.log()).abs().mean()
    if kind == "rel_l1":
        return ((p - t).abs() / t).mean()
    if kind == "inv_l1":
        return (LOSS_FLOOR_M / p - LOSS_FLOOR_M / t).abs().mean()
    raise ValueError(f"unknown depth loss {kind!r}; one of {', '.join(DEPTH_LOSSES)}")


def gradient_loss(pred: torch.Tensor, target: torch.Tensor, scales: int = 4) -> torch.Tensor:
    """Gradient matching on log depth (MiDaS, Ranftl et al. 2020): the mean |finite difference| of
    the log-depth error R = log pred - log target along x and y, summed over ``scales`` scales (R
    average-pooled by 1, 2, 4, 8). Zero where the error is a constant factor, large where an edge
    is blurred or misplaced: it asks for depth discontinuities where the truth has them.

    pred, target: (N, 1, H, W) metres.
    """
    r = pred.clamp_min(LOSS_FLOOR_M).log() - target.clamp_min(LOSS_FLOOR_M).log()
    total = r.new_zeros(())
    for _ in range(scales):
        if min(r.shape[-2:]) < 2:
            break
        total = total + (r[..., :, 1:] - r[..., :, :-1]).abs().mean() + (r[..., 1:, :] - r[..., :-1, :]).abs().mean()
        r = torch.nn.functional.avg_pool2d(r, 2)
    return total


def step_widths(rhos: tuple[float, ...], sampling: str, gen: torch.Generator) -> tuple[float, ...]:
    """The widths one optimizer step trains, largest first: ``all`` of ``rhos``, or ``sandwich``:
    the largest, the smallest and one of the others drawn with ``gen`` (every width of three or
    fewer). On a CPU a narrow width costs nearly as much as a wide one (memory-bound layers at full
    resolution), so the sandwich's three of four widths are 1.3x more steps in the same time."""
    if sampling not in ("all", "sandwich"):
        raise ValueError(f"unknown width sampling {sampling!r}")
    rhos = tuple(sorted(rhos, reverse=True))
    if sampling == "all" or len(rhos) <= 3:
        return rhos
    middle = rhos[1:-1]
    return (rhos[0], middle[int(torch.randint(len(middle), (1,), generator=gen))], rhos[-1])


def train_step(net: SlimmableDepthNet, opt: torch.optim.Optimizer, rgb: torch.Tensor, depth: torch.Tensor,
               distill: bool = False, loss: str = "l1", rhos: tuple[float, ...] | None = None,
               grad_weight: float = 0.0, share_stem: bool = True, full_width_weight: float = 1.0) -> dict[float, float]:
    """One optimizer step: ``loss`` (see :func:`depth_loss`), plus ``grad_weight`` times
    :func:`gradient_loss`, summed over the widths ``rhos`` (default: all of the network's), largest
    first, the network's widest width ``full_width_weight`` times; with ``distill`` every narrower width
    also learns the widest one's prediction (in-place distillation). With ``share_stem`` (and more than
    one width) the convolutions of the image itself run once for all widths
    (SlimmableDepthNet.shared_stem: the same sums to float rounding, 1.04-1.05x a quick step,
    ``python -m cadence_bullet.bench network``).

    Args:
        rgb: (N, 3, H, W) uint8 or float in [0, 255]; depth: (N, 1, H, W) metres.

    Returns:
        the loss of each width trained (unweighted).
    """
    net.train()
    opt.zero_grad(set_to_none=True)
    widths = sorted(rhos or net.rhos, reverse=True)
    stem = net.shared_stem(rgb) if share_stem and len(widths) > 1 else None
    leaves = stem.leaves() if stem is not None else None
    losses, teacher = {}, None
    for rho in widths:
        net.set_width(rho)
        pred = net(rgb, leaves)
        value = depth_loss(pred, depth, loss, net.max_depth)
        if grad_weight:
            value = value + grad_weight * gradient_loss(pred, depth)
        if distill and teacher is not None:
            value = value + depth_loss(pred, teacher, loss, net.max_depth)
        # one backward per width keeps memory at one graph; gradients add up
        (value * full_width_weight if rho == net.rhos[0] and full_width_weight != 1 else value).backward()
        if teacher is None:
            teacher = pred.detach()
        losses[rho] = float(value.detach())
    if stem is not None:
        stem.backward(leaves)
    opt.step()
    return losses


def augment(rgb: torch.Tensor, depth: torch.Tensor, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Random horizontal flips and brightness/contrast/colour jitter (seeded)."""
    n = rgb.shape[0]
    flip = torch.rand(n, generator=gen) < 0.5
    rgb, depth = rgb.float().clone(), depth.clone()
    rgb[flip] = rgb[flip].flip(-1)
    depth[flip] = depth[flip].flip(-1)
    gain = 0.8 + 0.4 * torch.rand(n, 1, 1, 1, generator=gen)
    tint = 0.92 + 0.16 * torch.rand(n, 3, 1, 1, generator=gen)
    offset = 20.0 * (torch.rand(n, 1, 1, 1, generator=gen) - 0.5)
    mean = rgb.mean(dim=(1, 2, 3), keepdim=True)
    rgb = ((rgb - mean) * gain + mean) * tint + offset
    return rgb.clamp(0, 255), depth


def memory_format(choice: str) -> torch.memory_format:
    """The training layout of ``mde.memory_format``; ``auto`` asks the CPU torch runs on."""
    if choice == "auto":
        choice = "channels_last" if torch.backends.cpu.get_cpu_capability().startswith("AVX512") else "contiguous"
    return torch.channels_last if choice == "channels_last" else torch.contiguous_format


def _batches(ds, batch_size: int, shuffle: bool, seed: int, limit: int = 0) -> DataLoader:
    gen = torch.Generator().manual_seed(seed)
    if limit and limit < len(ds):
        idx = torch.randperm(len(ds), generator=gen)[:limit].tolist()
        ds = torch.utils.data.Subset(ds, idx)
    return DataLoader(ds, batch_size=batch_size, shuffle=shuffle, generator=gen, num_workers=0)


@torch.no_grad()
def evaluate(net: SlimmableDepthNet, ds, rhos=None, batch_size: int = 32, where=None) -> dict[str, dict[str, float]]:
    """Metrics per width over a data set (optionally only the samples where ``where(pose)`` holds;
    pose: (N, 5) float32 numpy array of x, y, z metres, yaw, pitch degrees; returns (N,) bool)."""
    net.eval()
    out = {}
    for rho in rhos or net.rhos:
        net.set_width(rho)
        m = DepthMetrics(max_depth=net.max_depth)
        for batch in _batches(ds, batch_size, False, 0):
            rgb, depth = batch["rgb"], batch["depth"]
            if where is not None:
                keep = torch.as_tensor(np.asarray(where(batch["pose"].numpy())))
                if not keep.any():
                    continue
                rgb, depth = rgb[keep], depth[keep]
            m.update(net(rgb), depth)
        out[f"{rho:g}"] = m.compute()
    return out


def _calibration_batches(ds, cfg: MDEConfig, seed: int) -> list[torch.Tensor]:
    """The first ``cfg.bn_calibration_images`` training images of a fixed shuffle, not augmented."""
    loader = _batches(ds, cfg.batch_size, True, seeds.derive(seed, "bn calibration"),
                      cfg.bn_calibration_images)
    return [b["rgb"].contiguous(memory_format=memory_format(cfg.memory_format)) for b in loader]


def _selection_metric(loss: str) -> str:
    """The validation metric (mean over widths) that picks the best epoch: RMSE for the paper's L1,
    AbsRel for the losses that weigh near range."""
    return "rmse" if loss == "l1" else "abs_rel"


def make_optimizer(net: SlimmableDepthNet, cfg: MDEConfig) -> torch.optim.Optimizer:
    """AdamW over the network's parameters with ``cfg``'s learning rate and weight decay.

    ``foreach``: one op per step for all ~200 parameter tensors (3 against 6-8 ms of a quick step as a
    loop of small ops). Not ``fused``: its kernel leaves the parameters' version counters alone, and the
    slimmed layers' inference caches (perception.slim) key on them, so narrow widths would be validated
    with stale weights."""
    return torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, foreach=True)


def _save_checkpoint(path: Path, net, opt, sched, state: dict) -> None:
    buf = io.BytesIO()
    torch.save({"model": net.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                **state}, buf)
    atomic_write_bytes(path, buf.getvalue())


def world_splits(datasets: OneOrMore, split: str):
    """One split of one data set, or of several (images of several worlds) joined in the order given.

    Every data set must hold samples of the split and share the first one's image size, depth
    encoding and field of view; otherwise DatasetError names the one that does not.

    Returns:
        (a torch Dataset of all their samples, the RGBDDataset of each data set in order).
    """
    from cadence_bullet.data.dataset import RGBDDataset

    folders = as_list(datasets)
    if not folders:
        raise DatasetError("no data set given")
    parts = [RGBDDataset(d, split) for d in folders]

    def camera(manifest: dict) -> dict:  # what the network sees of a data set's camera
        return {"image": manifest.get("image"), "depth": manifest.get("depth"),
                "hfov_deg": manifest.get("camera", {}).get("hfov_deg")}

    for d, part in zip(folders, parts, strict=True):
        if len(part) == 0:
            raise DatasetError(f"{d}: its {split} split holds no samples")
        if camera(part.manifest) != camera(parts[0].manifest):
            raise DatasetError(f"{d}: its camera {camera(part.manifest)} differs from {folders[0]}'s "
                               f"{camera(parts[0].manifest)}; train on data sets of one camera")
    return (parts[0] if len(parts) == 1 else torch.utils.data.ConcatDataset(parts)), parts


@owns_output("model")
def _refuse_other_settings(out: Path, config: dict) -> None:
    """A model folder resumes only with the settings it was trained with (what an older config.json
    leaves out means what it did then: the paper's network, no val subset, no widest-only epochs,
    the widest width's loss weight 1)."""
    path = out / "config.json"
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    old_network = {**NetworkSpec.switch_defaults(), **old.get("network", {})}
    old_train = {**NetworkSpec.switch_defaults(), "val_images": 0, "full_width_share": 0.0,
                 "full_width_loss_weight": 1.0, **old.get("train", {})}
    if old_network != config["network"] or old_train != json.loads(json.dumps(config["train"])):
        raise DatasetError(f"{out}: holds a model trained with other settings; choose another --out")


def _finished_copy(out: Path, cfg: MDEConfig) -> dict | None:
    """train_mde's result for a finished model copied without its resume state (a committed model:
    best weights and a whole history, no last.pt): nothing to train; else None."""
    history_path = out / "history.json"
    if (out / "last.pt").is_file() or not (out / "best.safetensors").is_file() or not history_path.is_file():
        return None
    history = json.loads(history_path.read_text())
    if len(history) < cfg.epochs:
        return None
    best = min(history, key=lambda h: np.mean([v[_selection_metric(cfg.loss)] for v in h["val"].values()]))
    return {"best_epoch": best["epoch"], "epochs": len(history), "val": best["val"]}


def _train_epoch(net: SlimmableDepthNet, opt: torch.optim.Optimizer, batches, cfg: MDEConfig, gen: torch.Generator,
                 layout: torch.memory_format, widest_only: bool) -> dict[str, float]:
    """One pass over ``batches``; the mean training loss per width (``"1"``, ``"0.5"``, ...)."""
    sums = {r: 0.0 for r in net.rhos}
    counts = {r: 0 for r in net.rhos}
    for batch in batches:
        rgb, depth = augment(batch["rgb"], batch["depth"], gen) if cfg.augment else (batch["rgb"], batch["depth"])
        rgb = rgb.contiguous(memory_format=layout)
        widths = (net.rhos[0],) if widest_only else step_widths(net.rhos, cfg.width_sampling, gen)
        for r, v in train_step(net, opt, rgb, depth, cfg.distill, cfg.loss, widths, cfg.grad_weight,
                               full_width_weight=cfg.full_width_loss_weight).items():
            sums[r] += v
            counts[r] += 1
    return {f"{r:g}": s / max(counts[r], 1) for r, s in sums.items()}


def _log_epoch(writer, epoch: int, train_loss: dict[str, float], val: dict[str, dict[str, float]]) -> None:
    """The epoch's losses and validation R2 and RMSE per width, to TensorBoard."""
    for r, v in train_loss.items():
        writer.add_scalar(f"train/loss_rho{r}", v, epoch)
    for r, v in val.items():
        writer.add_scalar(f"val/r2_rho{r}", v["r2"], epoch)
        writer.add_scalar(f"val/rmse_rho{r}", v["rmse"], epoch)
    writer.flush()


def train_mde(dataset: OneOrMore, out: str | Path, cfg: MDEConfig, seed: int = 0,
              progress: bool = True, log=print) -> dict:
    """Train (or resume training) into ``out`` on one data set or on several (their train splits
    joined, validation on their val splits joined; the first is the model's own, whose test split
    ``cadence mde eval`` scores by default); returns the best validation metrics and epochs run."""
    from safetensors.torch import save
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    retain_freed_memory()  # 1.2-1.4x faster steps (cadence_bullet.malloc)
    out = Path(out)
    train_ds, parts = world_splits(dataset, "train")
    folders = [p.folder for p in parts]
    val_ds, _ = world_splits(folders, "val")
    val_set = val_ds  # every epoch the same images: a fixed draw of cfg.val_images of them
    if cfg.val_images and cfg.val_images < len(val_ds):
        draw = torch.Generator().manual_seed(seeds.derive(seed, "validation images"))
        pick = torch.randperm(len(val_ds), generator=draw)[:cfg.val_images]
        val_set = torch.utils.data.Subset(val_ds, sorted(pick.tolist()))
    h, w = parts[0].manifest["image"]["height_px"], parts[0].manifest["image"]["width_px"]
    # the folder records the activation ``auto`` chose
    cfg = dataclasses.replace(cfg, activation=resolve_activation(cfg.activation, cfg.alpha, tuple(cfg.rhos),
                                                                 cfg.min_channels))
    config = {"network": SlimmableDepthNet.from_config(cfg).config(),
              "image": {"height_px": h, "width_px": w}, "train": dataclasses.asdict(cfg), "seed": seed,
              "dataset": {"dir": str(folders[0].resolve()), "n_train": len(train_ds), "n_val": len(val_ds),
                          **({"dirs": [str(d.resolve()) for d in folders]} if len(folders) > 1 else {})}}
    out.mkdir(parents=True, exist_ok=True)
    _refuse_other_settings(out, config)
    atomic_write_json(out / "config.json", config)

    last = out / "last.pt"
    finished = _finished_copy(out, cfg)
    if finished is not None:
        return finished
    torch.manual_seed(seed)
    net = SlimmableDepthNet.from_config(cfg)
    opt = make_optimizer(net, cfg)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    state = {"epoch": 0, "best_loss": math.inf, "best_epoch": -1, "bad_epochs": 0, "history": []}
    if last.is_file():
        ck = torch.load(last, weights_only=True)
        net.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        state = {k: ck[k] for k in state}
        log(f"resuming {out} after epoch {state['epoch']}")
    layout = memory_format(cfg.memory_format)
    net = net.to(memory_format=layout)
    writer = SummaryWriter(str(out / "tb"))
    gen = torch.Generator()
    calibration = _calibration_batches(train_ds, cfg, seed) if cfg.bn_calibration_images else []
    widest_only_epochs = cfg.full_width_epochs()
    while state["epoch"] < cfg.epochs and state["bad_epochs"] < cfg.patience:
        epoch = state["epoch"]
        started = time.perf_counter()
        epoch_seed = seeds.derive(seed, "epoch shuffle", epoch)
        gen.manual_seed(epoch_seed)
        loader = _batches(train_ds, cfg.batch_size, True, epoch_seed, cfg.max_train_images)
        batches = tqdm(loader, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch", disable=not progress, leave=False)
        train_loss = _train_epoch(net, opt, batches, cfg, gen, layout, widest_only=epoch < widest_only_epochs)
        sched.step()
        if calibration:
            calibrate_batch_norm(net, calibration, net.rhos)
        val = evaluate(net, val_set)
        val_loss = float(np.mean([v[_selection_metric(cfg.loss)] for v in val.values()]))
        _log_epoch(writer, epoch, train_loss, val)
        state["history"].append({"epoch": epoch + 1, "train_loss": train_loss, "val": val, "lr": sched.get_last_lr()[0],
                                 "seconds": time.perf_counter() - started})
        improved = val_loss < state["best_loss"]
        if improved:
            state.update(best_loss=val_loss, best_epoch=epoch + 1, bad_epochs=0)
            # written whole or not at all, under the temp name the output folder knows to clear
            atomic_write_bytes(out / "best.safetensors", save({k: v.contiguous() for k, v in net.state_dict().items()}))
        else:
            state["bad_epochs"] += 1
        state["epoch"] = epoch + 1
        _save_checkpoint(last, net, opt, sched, state)
        atomic_write_json(out / "history.json", state["history"])
        log(f"epoch {epoch + 1}: val R2 " + ", ".join(f"rho {r} {v['r2']:.4f}" for r, v in val.items())
            + (" (best)" if improved else ""))
    writer.close()
    best = next(h for h in state["history"] if h["epoch"] == state["best_epoch"])
    return {"best_epoch": state["best_epoch"], "epochs": state["epoch"], "val": best["val"]}


@owns_output("model", arg="model_dir")
def evaluate_model(model_dir: str | Path, dataset: str | Path | None = None) -> dict:
    """Metrics per width on the test split of ``dataset`` and on its hold-out-quadrant part.

    The model's own data set (the default) is written to the model folder's ``metrics.json``;
    another one (an unseen world's) to ``metrics-DATASET.json`` beside it, DATASET the data set
    folder's name; either names what it scored under ``inputs`` (the sha256 of the weights and of
    the data set's manifest). The returned dict says where under ``written_to``.
    """
    from cadence_bullet.data.dataset import RGBDDataset
    from cadence_bullet.world.grid import in_holdout

    net = load_model(model_dir)
    try:
        own = Path(json.loads((Path(model_dir) / "config.json").read_text())["dataset"]["dir"])
    except (KeyError, ValueError) as e:
        if dataset is None:
            raise DatasetError(f"{Path(model_dir) / 'config.json'}: names no dataset ({e}); give --dataset") from None
        own = None
    ds = RGBDDataset(own if dataset is None else dataset, "test")
    holdout = lambda pose: in_holdout(pose[:, 0], pose[:, 1])  # noqa: E731 (pose: (N, 5) x, y, z, yaw, pitch)
    # the inputs it scored, by checksum: the weights, and the data set's manifest (which holds
    # every shard's checksum)
    inputs = {"weights_sha256": sha256_file(Path(model_dir) / "best.safetensors"),
              "dataset_manifest_sha256": sha256_file(ds.folder / "manifest.json")}
    metrics = {"test": evaluate(net, ds), "holdout_quadrant": evaluate(net, ds, where=holdout),
               "dataset": str(ds.folder), "n_test": len(ds), "inputs": inputs}
    is_own = own is not None and ds.folder.resolve() == own.resolve()
    path = Path(model_dir) / ("metrics.json" if is_own else f"metrics-{ds.folder.name}.json")
    atomic_write_json(path, metrics)
    return {**metrics, "written_to": str(path)}

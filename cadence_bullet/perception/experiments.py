"""The paper's depth-network experiments, scaled to a preset: static networks over a range of alpha
against the slimmable configurations I (rho = 1, 1/2, 1/4, 1/8) and II (rho = 1, 1/32, 1/64).

Every network gets the same budget (epochs, images per epoch). Writes into the output folder:
``r2_curves.png`` (test R^2 over all pixels and without the sky, and the near-range AbsRel, against
network size alpha * rho), ``r2_table.md`` and ``results.json`` (the same numbers and AbsRel, RMSE,
delta), ``depth_examples.png`` (RGB, ground truth and the predictions of the static networks and of
both slimmable configurations at every size for the same test images, with a colour bar in
metres), and ``finding.md`` (whether the paper's findings hold here). Each trained model stays in its own
sub-folder, so a rerun skips what is done.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from cadence_bullet.config import ExperimentConfig, MDEConfig
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json
from cadence_bullet.outputs import owns_output
from cadence_bullet.perception.metrics import NEAR_RANGE_M
from cadence_bullet.perception.model_folder import load_model, model_spec
from cadence_bullet.perception.train import evaluate, train_mde

REPORTED = ("r2", "r2_no_sky", "abs_rel", "rmse", "delta1", "near_abs_rel", "near_delta1", "near_m")
"""The metrics (perception.metrics.DepthMetrics) kept per width in results.json and the table."""


def static_sizes(alpha: int) -> tuple[int, ...]:
    """The paper's static networks beside a slimmable one of ``alpha``: alpha/8, /4, /2, alpha (>= 8)."""
    return tuple(a for a in (alpha // 8, alpha // 4, alpha // 2, alpha) if a >= 8)


def configuration_ii(base: MDEConfig, rhos_ii: tuple[float, ...]) -> MDEConfig:
    """Configuration II of ``base``: the widths ``rhos_ii`` with the paper's channel rule and DGNLNet's
    head and encoder, no image skip, no residual blocks, no deep floor (its point is the sizes 2 and 1,
    priced as such: a channel floor would make them one network, the skip's full-resolution convolution
    would double their work; ``mde.activation: auto`` gives their one- and two-channel layers SELU)."""
    return dataclasses.replace(base, rhos=tuple(rhos_ii), min_channels=1, deep_min_channels=0, image_skip=False,
                               encoder_residuals=0, signed_head=False)


@owns_output("mde_experiments")
def run_experiments(dataset: str | Path, out: str | Path, base: MDEConfig, statics: tuple[int, ...] | None,
                    epochs: int, max_train_images: int, n_test: int, seed: int = 0, log=print,
                    rhos_ii: tuple[float, ...] = ExperimentConfig.rhos_ii) -> dict:
    """``statics``: the static networks' alphas (None: :func:`static_sizes` of ``base.alpha``);
    configuration I is ``base.rhos``, configuration II ``rhos_ii`` (``experiment.rhos_ii``)."""
    from cadence_bullet.data.dataset import RGBDDataset

    out = Path(out)
    statics = static_sizes(base.alpha) if statics is None else statics
    runs = {f"static-{a}": dataclasses.replace(base, alpha=a, rhos=(1.0,)) for a in statics}
    runs["slim-I"] = base
    runs["slim-II"] = configuration_ii(base, rhos_ii)
    test = RGBDDataset(dataset, "test")
    subset = torch.utils.data.Subset(test, np.linspace(0, len(test) - 1, min(n_test, len(test))).astype(int).tolist())
    results = {}
    for name, cfg in runs.items():
        cfg = dataclasses.replace(cfg, epochs=epochs, max_train_images=max_train_images)
        folder = out / name
        r = train_mde(dataset, folder, cfg, seed, progress=False, log=lambda m, n=name: log(f"{n}: {m}"))
        metrics_path = folder / "test_subset_metrics.json"
        if metrics_path.is_file():
            metrics = json.loads(metrics_path.read_text())
        else:
            metrics = evaluate(load_model(folder), subset)
            atomic_write_json(metrics_path, metrics)
        spec = model_spec(folder)
        results[name] = {"alpha": cfg.alpha, "rhos": list(cfg.rhos), "best_epoch": r["best_epoch"],
                         "priced_size": {rho: spec.priced_size(float(rho)) for rho in metrics},
                         "test": {rho: {k: m[k] for k in REPORTED}
                                  for rho, m in metrics.items()}}
        log(f"{name}: " + ", ".join(f"size {network_size(results[name], rho):.3g} R2 {m['r2']:.4f}"
                                    for rho, m in metrics.items()))
    atomic_write_json(out / "results.json", {"n_test": len(subset), "epochs": epochs,
                                             "max_train_images": max_train_images, "runs": results})
    atomic_write_bytes(out / "r2_curves.png", r2_curves_png(results))
    atomic_write_bytes(out / "r2_table.md", _table(results).encode())
    atomic_write_bytes(out / "finding.md", _finding(results, base.alpha, epochs, max_train_images).encode())
    atomic_write_bytes(out / "depth_examples.png", depth_examples_png(out, results, test))
    return results


def network_size(res: dict, rho: str | float) -> float:
    """The size one width of a trained network is priced at: alpha x rho, or with a channel floor
    the static size of equal work (perception.network.priced_size); results.json files from before
    the floor hold alpha x rho only."""
    return float(res.get("priced_size", {}).get(f"{float(rho):g}", res["alpha"] * float(rho)))


def _points(res: dict, key: str) -> tuple[list[float], list[float]]:
    """(priced sizes, values of ``key``) of one trained network, by size."""
    pts = sorted((network_size(res, rho), m[key]) for rho, m in res["test"].items())
    return [p[0] for p in pts], [p[1] for p in pts]


CURVE_PANELS = (("r2", "test R$^2$", "R$^2$, all pixels (the paper's score)"),
                ("r2_no_sky", "test R$^2$", "R$^2$, pixels nearer than the sky"),
                ("near_abs_rel", "AbsRel", "AbsRel, pixels nearer than {near:g} m"))


def r2_curves_png(results: dict) -> bytes:
    """R2 (all pixels, without the sky) and near-range AbsRel against network size, static networks
    hollow, each slimmable configuration a line; ``results``: per network ``alpha``, ``rhos``, ``test``
    (metrics by width)."""
    import matplotlib.pyplot as plt

    from cadence_bullet.plotting import png_bytes

    fig, axes = plt.subplots(1, len(CURVE_PANELS), figsize=(13, 4.0), dpi=110)
    statics = sorted((r["alpha"], name) for name, r in results.items() if name.startswith("static"))
    near = next(iter(next(iter(results.values()))["test"].values())).get("near_m", NEAR_RANGE_M)
    for ax, (key, ylabel, title) in zip(axes, CURVE_PANELS, strict=True):
        values = []
        xs = [network_size(results[name], "1") for _, name in statics]  # an image skip prices rho 1 above alpha
        ys = [results[name]["test"]["1"][key] for _, name in statics]
        ax.plot(xs, ys, "o--", mfc="none", label="static networks")
        values += ys
        for name, style in (("slim-I", "s-"), ("slim-II", "^-")):
            if name not in results:
                continue
            xs, ys = _points(results[name], key)
            rhos = ", ".join(f"{float(r):g}" for r in results[name]["rhos"])
            ax.plot(xs, ys, style, label=f"slimmable {name[5:]} (rho {rhos})")
            values += ys
        finite = [v for v in values if np.isfinite(v)]
        if finite:  # every point inside the axes, with a margin
            lo, hi = min(finite), max(finite)
            pad = 0.06 * (hi - lo) if hi > lo else 0.05 * max(abs(hi), 1e-3)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_xscale("log", base=2)
        ax.set_xlabel("priced network size (DGNLNet's static size of equal work)", fontsize=8)
        ax.set_ylabel(ylabel)
        ax.set_title(title.format(near=near), fontsize=9)
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return png_bytes(fig)


def _table(results: dict) -> str:
    lines = ["| network | priced size | test R2 | R2 without sky | AbsRel | RMSE [m] | delta1 | "
             f"AbsRel < {NEAR_RANGE_M:g} m | delta1 < {NEAR_RANGE_M:g} m |", "|---|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        for rho, m in sorted(r["test"].items(), key=lambda kv: -float(kv[0])):
            lines.append(f"| {name} (rho {float(rho):g}) | {network_size(r, rho):.3g} | {m['r2']:.4f} | "
                         f"{m['r2_no_sky']:.4f} | {m['abs_rel']:.3f} | {m['rmse']:.2f} | {m['delta1']:.3f} | "
                         f"{m['near_abs_rel']:.3f} | {m['near_delta1']:.3f} |")
    return "\n".join(lines) + "\n"


def _finding(results: dict, alpha: int, epochs: int, max_train_images: int) -> str:
    static_top = results[f"static-{alpha}"]["test"]["1"]
    slim_i, slim_ii = results["slim-I"]["test"], results["slim-II"]["test"]
    verdict = lambda ok: "holds" if ok else "does not hold"  # noqa: E731
    budget = f"{epochs} epochs of {max_train_images or 'all the'} training images each"
    lines = [f"Every network trained with the same budget: {budget}.",
             f"At the largest size (alpha = {alpha}), slimmable configuration I reaches test R2 "
             f"{slim_i['1']['r2']:.4f} "
             f"(near-range AbsRel {slim_i['1']['near_abs_rel']:.3f}) against the static network's "
             f"{static_top['r2']:.4f} ({static_top['near_abs_rel']:.3f}): the paper's finding that slimmable networks "
             f"match or beat static ones at their largest size {verdict(slim_i['1']['r2'] >= static_top['r2'])} "
             f"here on R2, and {verdict(slim_i['1']['near_abs_rel'] <= static_top['near_abs_rel'])} on near-range "
             f"AbsRel.",
             f"Configuration II (rho = 1, 1/32, 1/64) reaches {slim_ii['1']['r2']:.4f} at full width against "
             f"configuration I's {slim_i['1']['r2']:.4f}: the paper's finding that a wider rho range costs accuracy "
             f"{verdict(slim_ii['1']['r2'] < slim_i['1']['r2'])} here."]
    for name, res in (("I", slim_i), ("II", slim_ii)):
        lines.append(f"Configuration {name} per size: " + "; ".join(
            f"rho {float(rho):g} (size {network_size(results['slim-' + name], rho):.3g}): R2 {m['r2']:.4f}, "
            f"AbsRel {m['abs_rel']:.3f}, near AbsRel {m['near_abs_rel']:.3f}"
            for rho, m in sorted(res.items(), key=lambda kv: -float(kv[0]))) + ".")
    return "\n".join(lines) + "\n"


def depth_examples_png(out: Path, results: dict, test, n: int = 2) -> bytes:
    """For ``n`` test images, one row per family (static networks, slimmable I, slimmable II; the
    models in ``out/NAME``): the
    RGB image, the ground truth, then the predictions from the largest size down, on one log colour
    scale in metres (the colour bar)."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from cadence_bullet.plotting import png_bytes

    picks = np.linspace(0, len(test) - 1, n + 2).astype(int)[1:-1]
    families = [("static", [(name, 1.0, r["alpha"]) for name, r in sorted(
        ((name, r) for name, r in results.items() if name.startswith("static")), key=lambda kv: -kv[1]["alpha"])])]
    for name in ("slim-I", "slim-II"):
        if name in results:
            r = results[name]
            families.append((f"slimmable {name[5:]}", [(name, float(rho), network_size(r, rho))
                                                       for rho in sorted(r["rhos"], reverse=True)]))
    families = [(family, cols) for family, cols in families if cols]  # a study without static networks
    models = {name: load_model(out / name) for _, cols in families for name, _, _ in cols}
    max_depth = next(iter(models.values())).max_depth
    norm = LogNorm(1.0, max_depth)
    width = 2 + max(len(cols) for _, cols in families)
    rows = n * len(families)
    fig, axes = plt.subplots(rows, width, figsize=(1.7 * width + 0.8, 1.05 * rows + 0.4), dpi=100, squeeze=False)
    image = None
    with torch.no_grad():
        for k, i in enumerate(picks):
            item = test[int(i)]
            rgb, gt = item["rgb"], item["depth"][0].numpy()
            for f, (family, cols) in enumerate(families):
                row = axes[k * len(families) + f]
                row[0].imshow(rgb.permute(1, 2, 0).numpy())
                row[0].set_ylabel(family, fontsize=7)
                row[1].imshow(np.clip(gt, 1.0, max_depth), cmap="turbo_r", norm=norm)
                for c, (name, rho, size) in enumerate(cols, start=2):
                    net = models[name]
                    net.set_width(rho)
                    pred = net(rgb[None])[0, 0].numpy()
                    image = row[c].imshow(np.clip(pred, 1.0, max_depth), cmap="turbo_r", norm=norm)
                    row[c].set_title(f"{family.split()[0]} {size:.3g}", fontsize=7)
    axes[0, 0].set_title("RGB", fontsize=7)
    axes[0, 1].set_title("ground truth", fontsize=7)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
        if not ax.images:
            ax.axis("off")
    fig.tight_layout(rect=(0, 0, 0.93, 1))
    bar = fig.colorbar(image, ax=axes.ravel().tolist(), fraction=0.02, pad=0.01)
    bar.set_label("depth [m] (log scale)", fontsize=8)
    return png_bytes(fig)

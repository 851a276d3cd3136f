"""The paper's depth-network experiments, scaled to a preset: static networks over a range of alpha
against the slimmable configurations I (rho = 1, 1/2, 1/4, 1/8) and II (rho = 1, 1/32, 1/64).

Writes into the output folder: ``r2_curves.png`` (test R^2 against network size alpha * rho),
``r2_table.md`` and ``results.json`` (the same numbers), ``depth_examples.png`` (RGB, ground truth
and predictions of static and slimmable networks at several sizes for the same test images), and
``finding.md`` (whether the paper's finding holds here). Each trained model stays in its own
sub-folder, so a rerun skips what is done.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from cadence_bullet.config import MDEConfig
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json
from cadence_bullet.perception.train import evaluate, load_model, train_mde

CONFIG_I = (1.0, 0.5, 0.25, 0.125)
CONFIG_II = (1.0, 1 / 32, 1 / 64)


def static_sizes(alpha: int) -> tuple[int, ...]:
    """The paper's static networks beside a slimmable one of ``alpha``: alpha/8, /4, /2, alpha (>= 8)."""
    return tuple(a for a in (alpha // 8, alpha // 4, alpha // 2, alpha) if a >= 8)


def run_experiments(dataset: str | Path, out: str | Path, base: MDEConfig, statics: tuple[int, ...] | None,
                    epochs: int, max_train_images: int, n_test: int, seed: int = 0, log=print) -> dict:
    """``statics``: the static networks' alphas (None: :func:`static_sizes` of ``base.alpha``)."""
    from cadence_bullet.data.dataset import RGBDDataset

    out = Path(out)
    statics = static_sizes(base.alpha) if statics is None else statics
    runs = {f"static-{a}": dataclasses.replace(base, alpha=a, rhos=(1.0,)) for a in statics}
    runs["slim-I"] = dataclasses.replace(base, rhos=CONFIG_I)
    runs["slim-II"] = dataclasses.replace(base, rhos=CONFIG_II)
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
        results[name] = {"alpha": cfg.alpha, "rhos": list(cfg.rhos), "best_epoch": r["best_epoch"],
                         "test": {rho: {k: m[k] for k in ("r2", "r2_no_sky", "abs_rel", "rmse", "delta1")}
                                  for rho, m in metrics.items()}}
        log(f"{name}: " + ", ".join(f"size {cfg.alpha * float(rho):g} R2 {m['r2']:.4f}"
                                    for rho, m in metrics.items()))
    atomic_write_json(out / "results.json", {"n_test": len(subset), "epochs": epochs,
                                             "max_train_images": max_train_images, "runs": results})
    atomic_write_bytes(out / "r2_curves.png", _curves_png(results))
    atomic_write_bytes(out / "r2_table.md", _table(results).encode())
    atomic_write_bytes(out / "finding.md", _finding(results, base.alpha).encode())
    atomic_write_bytes(out / "depth_examples.png", _examples_png(out, results, test))
    return results


def _points(res: dict) -> list[tuple[float, float, float]]:
    return sorted((res["alpha"] * float(rho), m["r2"], m["r2_no_sky"]) for rho, m in res["test"].items())


def _curves_png(results: dict) -> bytes:
    import matplotlib.pyplot as plt

    from cadence_bullet.plotting import png_bytes

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), dpi=110)
    statics = sorted((r["alpha"], r["test"]["1"]) for n, r in results.items() if n.startswith("static"))
    for ax, key, title in ((axes[0], "r2", "R$^2$, all pixels (the paper's score)"),
                           (axes[1], "r2_no_sky", "R$^2$, pixels nearer than the sky")):
        ax.plot([a for a, _ in statics], [m[key] for _, m in statics], "o--", mfc="none", label="static")
        for name, style in (("slim-I", "s-"), ("slim-II", "^-")):
            pts = _points(results[name])
            ax.plot([p[0] for p in pts], [p[1 if key == "r2" else 2] for p in pts], style,
                    label=f"slimmable {name[5:]} (rho {', '.join(f'{float(r):g}' for r in results[name]['rhos'])})")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("network size alpha x rho")
        ax.set_ylabel("test R$^2$")
        ax.set_title(title, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return png_bytes(fig)


def _table(results: dict) -> str:
    lines = ["| network | size (alpha x rho) | test R2 | R2 without sky | AbsRel | RMSE [m] | delta1 |",
             "|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        for rho, m in sorted(r["test"].items(), key=lambda kv: -float(kv[0])):
            lines.append(f"| {name} (rho {float(rho):g}) | {r['alpha'] * float(rho):g} | {m['r2']:.4f} | "
                         f"{m['r2_no_sky']:.4f} | {m['abs_rel']:.3f} | {m['rmse']:.2f} | {m['delta1']:.3f} |")
    return "\n".join(lines) + "\n"


def _finding(results: dict, alpha: int) -> str:
    static_top = results[f"static-{alpha}"]["test"]["1"]["r2"]
    slim_i = results["slim-I"]["test"]["1"]["r2"]
    slim_ii = results["slim-II"]["test"]["1"]["r2"]
    verdict = lambda ok: "holds" if ok else "does not hold"  # noqa: E731
    return (f"At the largest size (alpha = {alpha}), slimmable configuration I reaches test R2 {slim_i:.4f} "
            f"against the static network's {static_top:.4f}: the paper's finding that slimmable networks match "
            f"or beat static ones at their largest size {verdict(slim_i >= static_top)} here. Configuration II "
            f"(rho = 1, 1/32, 1/64) reaches {slim_ii:.4f} at full width against configuration I's {slim_i:.4f}: "
            f"the paper's finding that a wider rho range costs accuracy {verdict(slim_ii < slim_i)} here.\n")


def _examples_png(out: Path, results: dict, test, n: int = 3) -> bytes:
    import matplotlib.pyplot as plt

    from cadence_bullet.data.preview import colourise_depth
    from cadence_bullet.plotting import png_bytes

    picks = np.linspace(0, len(test) - 1, n + 2).astype(int)[1:-1]
    static_names = sorted((r["alpha"], name) for name, r in results.items() if name.startswith("static"))
    cols = [("static", name, 1.0, r_alpha) for r_alpha, name in static_names[::-1]]
    slim = load_model(out / "slim-I")
    cols += [("slim-I", "slim-I", rho, slim.alpha * rho) for rho in slim.rhos]
    models = {name: load_model(out / name) for _, name, _, _ in cols if name != "slim-I"}
    models["slim-I"] = slim
    fig, axes = plt.subplots(n, 2 + len(cols), figsize=(2.0 * (2 + len(cols)), 1.35 * n + 0.5), dpi=100)
    with torch.no_grad():
        for row, i in enumerate(picks):
            item = test[int(i)]
            rgb, gt = item["rgb"], item["depth"][0].numpy()
            axes[row, 0].imshow(rgb.permute(1, 2, 0).numpy())
            axes[row, 1].imshow(colourise_depth(gt))
            for c, (kind, name, rho, size) in enumerate(cols, start=2):
                net = models[name]
                net.set_width(rho)
                pred = net(rgb[None])[0, 0].numpy()
                axes[row, c].imshow(colourise_depth(pred))
                if row == 0:
                    axes[row, c].set_title(f"{kind} {size:g}", fontsize=8)
    axes[0, 0].set_title("RGB", fontsize=8)
    axes[0, 1].set_title("ground truth", fontsize=8)
    for ax in axes.ravel():
        ax.axis("off")
    fig.tight_layout()
    return png_bytes(fig)

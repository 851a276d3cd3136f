"""The paper's navigation figures and table from finished training runs.

Reads each run folder's ``config.json``, ``validation.json`` and ``test.json`` (``train_policy``),
runs the baselines on the same test paths (random and greedy; the study adds A*, the seen-map
expert and the perceived-map planners at each width), and writes into ``out``:

- ``learning_curves.png``: validation success against environment steps, per policy the mean
  over its seeds' runs with their min-max band;
- ``success_energy.png``: test success against the depth network's energy per path, per policy
  the mean over seeds with one-sd error bars (static policies hollow, adaptive solid, the
  ground-truth-depth policy a dashed line, random and greedy their own markers; the paper's
  final-evaluation figure);
- ``success_per_level.png``: test success per difficulty level, per policy the mean over seeds, and
  the baselines;
- ``rho_map.png``: the adaptive policy's mean width perceived in each cell of the hold-out
  quadrant (:func:`perceived_width_grid`), over every heading and moving left;
- ``rho_factors.png``: the mean width against the FIFO's mean depth (obstacle density) and
  against the distance to the target, with the spread and the steps per bin;
- ``rho_behaviour.png``: the width against whether the avoidance stopped its move and against
  the move's magnitude, and how long each width is kept (:func:`width_behaviour`);
- ``path_union.png`` (two or more static policies): the test paths the union of the static
  policies solves as they are added by descending width and greedily
  (:func:`path_union_saturation`);
- ``report.json`` and ``report.md``: the numbers behind them, and the paper's headline table
  (:func:`headline`): per policy the mean and spread over its seeds, each adaptive configuration
  against the largest static pipeline in percent beside the paper's five numbers;
- ``results/``: the runs' summaries as small JSON (:mod:`cadence_bullet.analysis.results`), what
  the tables can be rebuilt from without the run folders.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cadence_bullet.analysis.results import write_results
from cadence_bullet.analysis.stats import random_union, welch_interval
from cadence_bullet.config import Preset, preset_from_dict
from cadence_bullet.data.shards import read_manifest
from cadence_bullet.errors import ConfigError, DatasetError
from cadence_bullet.folders import as_list
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json, json_bytes
from cadence_bullet.outputs import owns_output


def _network(config: dict) -> dict | None:
    """The depth network whose predictions a run saw, as its first cache records it (``alpha``,
    ``rhos``); None for a ground-truth run.

    Raises:
        DatasetError: the run saw predictions but its cache's manifest is gone, unreadable or no
            longer records that network (grouping it under a default size would move it into
            another policy's row and change every headline percentage).
    """
    sha = (config.get("inputs") or {}).get("predictions")
    if sha is None:
        return None
    cache = as_list(config["cache"])[0]
    manifest = read_manifest(Path(cache), "the cache this run's predictions came from: cadence cache and "
                                          "cadence mde predict")
    try:
        return manifest["predictions"][sha]
    except KeyError:
        raise DatasetError(f"{Path(cache) / 'manifest.json'}: records no predictions {sha[:12]} (the network this "
                           "run saw; re-predict it with cadence mde predict)") from None


def _load_run(run: Path) -> dict:
    from cadence_bullet.nav.run import read_run

    r = read_run(run)
    out = {"name": run.name, "mode": r.config["mode"], "static_rho": r.config["static_rho"], "config": r.config,
           "network": _network(r.config), "validation": r.validation, "summary": r.summary, "paths": r.paths,
           "timing": r.timing}
    return {**out, "label": _policy_name(_policy_key(out))}


def _baselines(run: dict, cfg: Preset, names: tuple[str, ...] = ("random", "greedy"), n_paths: int | None = None,
               store: Path | None = None) -> dict:
    """Each baseline of ``names`` (``nav.baselines.BASELINES``) on the run's test paths (``n_paths``:
    an even spread of that many; the same ones for every baseline), named as it flew: random and
    greedy priced as the static pipeline at rho 1 (on ground truth where no network was ever
    predicted), A* and the seen-map expert on the true occupancy, the perceived-map planners
    (map_plan, map_route) on the rendered depth and, as ``NAME at rho R``, on the network's
    estimate at each of its widths (``mde.rhos``) where one was predicted. With ``store`` (a JSON
    file), each baseline's summary is kept there as it finishes, under the inputs it flew on (the
    cache, the paths, the predictions, the preset, ``n_paths``), and read back instead of flown again
    while those inputs are the same: a report killed half-way resumes."""
    from cadence_bullet.nav.baselines import MAP_BASELINES, evaluate_baselines
    from cadence_bullet.nav.env import CadenceNavEnv

    c = run["config"]
    model = (c.get("inputs") or {}).get("predictions")
    cache = as_list(c["cache"])[0]
    predicted = model is not None or read_manifest(Path(cache), "cadence cache").get("latest_predictions")

    def env(mode: str, rho: float = 1.0) -> CadenceNavEnv:
        return CadenceNavEnv(c["cache"], c["paths"], cfg, mode=mode, static_rho=rho, model=model)

    # normalised as JSON, as they are stored (tuples become lists)
    inputs = json.loads(json_bytes({"cache": c["cache"], "paths": c["paths"], "model": model,
                                    "predicted": str(predicted), "preset": cfg.to_dict(), "n_paths": n_paths}))
    kept = _stored_baselines(store, inputs)
    out = {}

    def fly(mode: str, rho: float, flown_names: list[str], suffix: str = "") -> None:
        flown_env = None
        for name in flown_names:
            label = name + suffix
            if label not in kept:
                flown_env = flown_env or env(mode, rho)
                kept[label] = evaluate_baselines(flown_env, "test", [name], n_paths)[name]
                if store is not None:
                    atomic_write_json(store, {"inputs": inputs, "baselines": kept})
            out[label] = kept[label]

    priced = [n for n in names if n in ("random", "greedy")]
    fly("static" if predicted else "ground_truth", 1.0, priced)
    fly("ground_truth", 1.0, [n for n in names if n not in priced])
    on_estimate = [n for n in names if n in MAP_BASELINES]
    for rho in cfg.mde.rhos if predicted and on_estimate else ():
        fly("static", rho, on_estimate, f" at rho {rho:g}")
    return out


def _stored_baselines(store: Path | None, inputs: dict) -> dict:
    """The summaries ``store`` holds for exactly ``inputs`` (see :func:`_baselines`), else none.

    The stored preset is read through :func:`preset_from_dict`, so a setting added after the
    baselines flew counts at its default (a new setting's default keeps the behaviour before it)."""
    if store is None or not store.exists():
        return {}
    try:
        data = json.loads(store.read_text())
        stored = dict(data.get("inputs") or {})
        if "preset" in stored:
            stored["preset"] = json.loads(json_bytes(preset_from_dict(stored["preset"]).to_dict()))
    except (OSError, ValueError, ConfigError):
        return {}
    return dict(data.get("baselines", {})) if stored == inputs else {}


def _rho_stats(paths: list[dict]) -> dict:
    """Per choice of a width: the width, the FIFO's mean depth and the distance to the target."""
    rho, depth, dist = [], [], []
    for r in paths:
        tx, ty = r["target"]
        # rhos[t] is the width of observation t; fifo_depth_m[t] is what the policy saw when choosing rhos[t + 1]
        for t in range(len(r["actions"])):
            px, py = r["trajectory"][t]
            rho.append(r["rhos"][t + 1])
            depth.append(np.nan if r["fifo_depth_m"][t] is None else r["fifo_depth_m"][t])
            dist.append(float(np.hypot(tx - px, ty - py)))
    return {k: np.asarray(v, float) for k, v in (("rho", rho), ("depth", depth), ("dist", dist))}


def perceived_width_grid(paths: list[dict], n: int, size_m: float, moving_left: bool = False) -> np.ndarray:
    """(n, n) float, indexed [ix, iy]: the mean width of the depth maps perceived in each cell of an
    n x n grid over [-size_m / 2, size_m / 2)^2, NaN where nothing was perceived. Observation t + 1
    is perceived where action t ended (``trajectory[t + 1]``), with width ``rhos[t + 1]``; with
    ``moving_left`` only those whose move went towards -x count."""
    res = size_m / n
    total, count = np.zeros(n * n), np.zeros(n * n)
    for r in paths:
        xy = np.asarray(r["trajectory"], float)
        rho = np.asarray(r["rhos"], float)[1:len(xy)]
        ends, starts = xy[1:len(rho) + 1], xy[:len(rho)]
        keep = ends[:, 0] < starts[:, 0] - 1e-9 if moving_left else np.ones(len(rho), bool)
        ij = np.clip(np.floor((ends[keep] + size_m / 2) / res).astype(int), 0, n - 1)
        np.add.at(total, ij[:, 0] * n + ij[:, 1], rho[keep])
        np.add.at(count, ij[:, 0] * n + ij[:, 1], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan).reshape(n, n)


def _binned(x: np.ndarray, y: np.ndarray, bins: int = 10) -> tuple[np.ndarray, ...]:
    """y binned by quantiles of x (NaN x left out): per bin the mean x, mean y, sd of y, count."""
    ok = np.isfinite(x)
    x, y = x[ok], y[ok]
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    filled = [i for i in range(len(edges) - 1) if (k == i).any()]
    return (np.array([x[k == i].mean() for i in filled]), np.array([y[k == i].mean() for i in filled]),
            np.array([y[k == i].std() for i in filled]), np.array([int((k == i).sum()) for i in filled]))


def width_behaviour(paths: list[dict], magnitudes_m: list[float]) -> dict:
    """How the widths an adaptive policy chose relate to its moves: the width chosen with each
    action (``rhos[t + 1]`` with ``actions[t]``) by whether the avoidance stopped that move and by
    the move's magnitude (m; 0 for a rotation), as ``{"mean", "sd", "steps"}``; and
    ``persistence``: per width the lengths of its runs (the same width chosen that many steps in a
    row within a path)."""
    n_motion = 2 + 3 * len(magnitudes_m)
    rho, avoided, magnitude, persistence = [], [], [], {}
    for r in paths:
        widths = r["rhos"][1:len(r["actions"]) + 1]
        rho += widths
        avoided += r.get("avoided", [None] * len(widths))[:len(widths)]
        for a in r["actions"][:len(widths)]:
            m = int(a) % n_motion
            magnitude.append(0.0 if m < 2 else float(magnitudes_m[(m - 2) % len(magnitudes_m)]))
        start = 0
        for t in range(1, len(widths) + 1):
            if t == len(widths) or widths[t] != widths[start]:
                persistence.setdefault(float(widths[start]), []).append(t - start)
                start = t
    rho = np.asarray(rho, float)

    def by(values) -> dict:
        values = np.asarray(values, dtype=object)
        return {k: {"mean": float(rho[values == k].mean()), "sd": float(rho[values == k].std()),
                    "steps": int((values == k).sum())} for k in sorted({v for v in values if v is not None})}

    return {"avoided": by(avoided), "magnitude": by(magnitude),
            "persistence": {k: persistence[k] for k in sorted(persistence, reverse=True)}}


def _finish(fig, ax, xlabel: str, ylabel: str, legend: bool = True) -> bytes:
    """Labels, a [0, 1] success axis, grid and legend; the PNG."""
    from cadence_bullet.plotting import png_bytes

    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return png_bytes(fig)


def summary_figures(runs: list[dict], base: dict) -> dict[str, bytes]:
    """``success_energy.png`` and ``success_per_level.png``: what the test summaries alone draw
    (a results folder holds no more), each policy pooled over its seeds, beside the baselines."""
    from cadence_bullet.plotting import plt, png_bytes

    figs, groups = {}, _by_policy(runs)
    fig, ax = plt.subplots(figsize=(8.5, 3.8))
    adaptive_colours, adaptive_seen = ("tab:orange", "tab:red", "tab:brown"), []
    for name, members in groups.items():  # mean over seeds, error bars one standard deviation
        energy = np.array([r["summary"]["mean_energy_mJ"] for r in members])
        success = np.array([r["summary"]["success_rate"] for r in members])
        label = f"{name} ({len(members)} seeds)"
        if members[0]["mode"] == "ground_truth":
            ax.axhline(success.mean(), ls="--", color="tab:green", label=label)
            if len(members) > 1:
                ax.axhspan(success.mean() - success.std(), success.mean() + success.std(), color="tab:green",
                           alpha=0.1)
        else:  # static networks hollow circles, the slimmable held at a width hollow squares, adaptive solid
            mode, rho, _, static_net = _policy_key(members[0])
            if mode == "adaptive":
                style = {"fmt": "D", "color": adaptive_colours[len(adaptive_seen) % len(adaptive_colours)]}
                adaptive_seen.append(name)
                style["mfc"] = style["color"]
            else:
                style = {"fmt": "o" if static_net else "s", "color": "tab:blue" if static_net else "tab:purple",
                         "mfc": "none"}
                ax.annotate(f"{static_net}" if static_net else f"{rho:g}", (energy.mean(), success.mean()),
                            textcoords="offset points", xytext=(6, 4), fontsize=7, color=style["color"])
            ax.errorbar(energy.mean(), success.mean(), xerr=energy.std(), yerr=success.std(), ms=7, label=label,
                        capsize=3, **style)
    for (name, s), marker in zip(base.items(), ("x", "^"), strict=False):  # random, greedy
        ax.plot(s["mean_energy_mJ"], s["success_rate"], marker, color="dimgrey", mfc="none", ms=7,
                label=f"{name} (rho 1)")
    for planner, marker in (("map_plan", "d"), ("map_route", "v")):  # the classical pipeline, width by width
        points = sorted((s["mean_energy_mJ"], s["success_rate"]) for name, s in base.items()
                        if name.startswith(f"{planner} at rho "))
        if points:
            ax.plot(*zip(*points, strict=True), marker=marker, ls=":", color="grey", mfc="none", ms=6,
                    label=f"{planner} on the estimate, each width")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the points, not over them
    figs["success_energy.png"] = _finish(fig, ax, "depth-network energy per test path (mJ)", "test success",
                                         legend=False)

    fig, ax = plt.subplots(figsize=(7, 3.6))
    entries = [(f"{name} ({len(m)} seeds)", [r["summary"]["success_per_level"] for r in m])
               for name, m in groups.items()] + [(name, [s["success_per_level"]]) for name, s in base.items()
                                                 if " at rho " not in name]  # the truth's baselines only
    levels = sorted({int(k) for _, per_seed in entries for per in per_seed for k in per})
    w = 0.8 / len(entries)
    for j, (label, per_seed) in enumerate(entries):  # the mean over seeds per level
        mean = [np.mean([{int(k): v for k, v in per.items()}.get(lv, 0.0) for per in per_seed]) for lv in levels]
        ax.bar(np.arange(len(levels)) + (j - (len(entries) - 1) / 2) * w, mean, w, label=label)
    ax.set_xticks(np.arange(len(levels)), [str(lv) for lv in levels])
    ax.set_xlabel("difficulty level (A* actions: 0 is <= 4, +1 per action)")
    ax.set_ylabel("test success")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    figs["success_per_level.png"] = png_bytes(fig)

    return figs


def _learning_curves_figure(runs: list[dict]) -> bytes:
    """Validation success against environment steps, per policy: the mean over seeds, min-max band."""
    from cadence_bullet.plotting import plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name, members in _by_policy(runs).items():  # the mean over seeds on the union of their steps
        curves = [([v["timesteps"] for v in r["validation"]], [v["success_rate"] for v in r["validation"]])
                  for r in members if r["validation"]]
        if curves:  # up to where the shortest run stopped (early stopping): no seed is extrapolated
            steps = np.unique(np.concatenate([c[0] for c in curves]))
            steps = steps[steps <= min(c[0][-1] for c in curves)]
            ys = np.array([np.interp(steps, *c) for c in curves])
            (line,) = ax.plot(steps, ys.mean(0), marker=".", label=f"{name} ({len(curves)} seeds)")
            if len(curves) > 1:
                ax.fill_between(steps, ys.min(0), ys.max(0), color=line.get_color(), alpha=0.2)
    return _finish(fig, ax, "environment steps", "validation success")


def _rho_map_figure(run: dict, world_dir: Path) -> bytes | None:
    """The mean width an adaptive run perceived each hold-out cell at, all headings and moving left,
    on the world's occupancy; None where the world folder has no occupancy."""
    from cadence_bullet.plotting import plt, png_bytes

    if not (world_dir / "occupancy.npz").is_file():
        return None
    from cadence_bullet.world.spec import load_grids

    on_map = [p for p in run["paths"] if p.get("world", world_dir.name) == world_dir.name]
    _, wcfg, grids = load_grids(world_dir)
    occ, size, holdout = grids["occupied"], wcfg.size_m, grids["holdout"]
    n, half = occ.shape[0], wcfg.size_m / 2
    ix, iy = np.nonzero(holdout)  # the test paths fly in the hold-out quadrant: draw that only
    box = (ix.min(), ix.max() + 1, iy.min(), iy.max() + 1) if len(ix) else (0, n, 0, n)
    res = size / n
    extent = (-half + box[0] * res, -half + box[1] * res, -half + box[2] * res, -half + box[3] * res)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.2))
    for ax, left, title in ((axes[0], False, "all headings"), (axes[1], True, "moving left (-x)")):
        grid = perceived_width_grid(on_map, n, size, moving_left=left)[box[0]:box[1], box[2]:box[3]]
        ax.imshow(occ[box[0]:box[1], box[2]:box[3]].T, origin="lower", extent=extent, cmap="Greys", alpha=0.35)
        im = ax.imshow(grid.T, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=1)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{title}: {int(np.isfinite(grid).sum())} cells", fontsize=9)
    fig.colorbar(im, ax=axes, label="mean width rho perceived in the cell")
    fig.suptitle("adaptive policy, hold-out test paths: the width of each depth map where it was "
                 "perceived", fontsize=9)
    return png_bytes(fig)


def _rho_factors_figure(run: dict) -> bytes:
    """An adaptive run's mean width against the clutter in view and the distance to the target."""
    from cadence_bullet.plotting import plt, png_bytes

    st = _rho_stats(run["paths"])
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, key, xlabel in ((axes[0], "depth", "mean depth of the FIFO (m): low = cluttered"),
                            (axes[1], "dist", "distance to the target (m)")):
        cx, my, sd, count = _binned(st[key], st["rho"])
        ax.errorbar(cx, my, yerr=sd, fmt="o-", capsize=3)
        for x, y, k in zip(cx, my, count, strict=True):
            ax.annotate(str(k), (x, y), textcoords="offset points", xytext=(0, 6), fontsize=6, ha="center")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("mean rho chosen (+- sd; steps)")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return png_bytes(fig)


def _rho_behaviour_figure(run: dict) -> bytes:
    """An adaptive run's width against whether its move was stopped and the move's magnitude, and
    how many steps in a row it keeps a width."""
    from cadence_bullet.plotting import plt, png_bytes

    b = width_behaviour(run["paths"], run["config"]["preset"]["drone"]["move_magnitudes_m"])
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for ax, (title, groups) in zip(axes[:2], (("the move the width came with was stopped by the avoidance",
                                               b["avoided"]),
                                              ("the move's magnitude (m; 0: a rotation)", b["magnitude"])),
                                   strict=True):
        keys = list(groups)
        means = [groups[k]["mean"] for k in keys]
        ax.bar(range(len(keys)), means, yerr=[groups[k]["sd"] for k in keys], capsize=3, color="tab:purple")
        ax.set_xticks(range(len(keys)), [f"{k}\n({groups[k]['steps']})" for k in keys], fontsize=7)
        ax.set_title(title, fontsize=8)
        ax.set_ylabel("mean rho chosen (+- sd; steps)")
        ax.set_ylim(0, 1.05)
    for rho, lengths in b["persistence"].items():
        counts = np.bincount(lengths)
        axes[2].plot(np.arange(1, len(counts)), counts[1:], marker=".", label=f"rho {rho:g}")
    axes[2].set_xlabel("steps a width is kept in a row")
    axes[2].set_ylabel("runs")
    axes[2].set_yscale("log")
    axes[2].legend(fontsize=7)
    axes[2].grid(alpha=0.3)
    fig.tight_layout()
    return png_bytes(fig)


def _figures(runs: list[dict], base: dict, world_dir: Path | None) -> dict[str, bytes]:
    """Every figure of a report from run folders, by file name; the adaptive ones from the first
    adaptive run (its map drawn on ``world_dir``, one world's, where given)."""
    figs = {"learning_curves.png": _learning_curves_figure(runs), **summary_figures(runs, base)}
    adaptive = [r for r in runs if r["mode"] == "adaptive"]
    if adaptive:
        rho_map = _rho_map_figure(adaptive[0], world_dir) if world_dir is not None else None
        if rho_map is not None:
            figs["rho_map.png"] = rho_map
        figs["rho_factors.png"] = _rho_factors_figure(adaptive[0])
        figs["rho_behaviour.png"] = _rho_behaviour_figure(adaptive[0])
    return figs


PAPER_HEADLINE = {"acquisitions": -9.67, "latency": -74.8, "power": -16.1, "energy": -75.0, "success": 7.43}
"""CADENCE against the largest static pipeline, percent (the paper's abstract; REFERENCE.md)."""

_MEASURES = ("success", "acquisitions", "latency", "power", "energy")


def _policy_key(run: dict) -> tuple:
    """(mode, static width, adaptive widths, the network's alpha where it is a static network of
    one width, else 0): what makes two runs the same policy."""
    c = run["config"]
    rhos = tuple(c.get("preset", {}).get("nav", {}).get("rhos", ())) if run["mode"] == "adaptive" else ()
    net = run.get("network") or {}
    static_net = int(net["alpha"]) if len(net.get("rhos", ())) == 1 else 0
    return (run["mode"], float(c.get("static_rho") or 0.0) if run["mode"] == "static" else 0.0, rhos,
            static_net if run["mode"] == "static" else 0)


def _policy_name(key: tuple) -> str:
    mode, rho, rhos, static_net = key
    if mode == "static" and static_net:
        return f"static network {static_net}"
    return {"ground_truth": "ground-truth depth", "static": f"static rho {rho:g}",
            "adaptive": "adaptive " + "/".join(f"{x:g}" for x in rhos)}[mode]


def _static_size(run: dict) -> tuple[float, bool]:
    """A static policy's network size alpha x rho (its width where the alpha is unknown), and
    whether it is a separately trained static network: the sort key of "the largest static
    pipeline" (at equal size the static network, the paper's static approach)."""
    _, rho, _, static_net = _policy_key(run)
    alpha = (run.get("network") or {}).get("alpha", 1)
    return (float(static_net) if static_net else alpha * rho), bool(static_net)


def _by_policy(runs: list[dict]) -> dict[str, list[dict]]:
    """Runs of one policy (mode, static width, adaptive widths) together, whatever their seeds;
    by policy name, in the paper's order: ground truth, the static networks by size, the slimmable
    network by width (each descending), the adaptive policies by their widths' count."""
    def order(key: tuple) -> tuple:
        mode, rho, rhos, static_net = key
        return ({"ground_truth": 0, "static": 1, "adaptive": 2}.get(mode, 3), -static_net, -rho, -len(rhos), rhos)

    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault(_policy_key(r), []).append(r)
    return {_policy_name(key): groups[key] for key in sorted(groups, key=order)}


def _scaled(interval: tuple[float, float] | None, factor: float | None) -> list[float] | None:
    return None if interval is None or factor is None else [interval[0] * factor, interval[1] * factor]


def headline(runs: list[dict]) -> dict:
    """The paper's headline table from test summaries, runs of one policy (mode, static width,
    adaptive widths) pooled over their seeds.

    Per policy: ``success`` (test success rate), ``acquisitions`` (camera acquisitions per path),
    ``latency`` (ms per depth inference: the paths' latency over their acquisitions), ``power``
    (W while inferring: energy over latency, mJ / ms), ``energy`` (mJ of depth inference per
    path); each as ``{"mean", "sd", "seeds", "values"}`` (population sd over the seeds; one value
    per seed). Each adaptive policy also gets ``vs_largest_static``: the percent change of each
    mean against the static policy of the largest network size (``against``; at equal size a
    separately trained static network before the slimmable one held at rho 1; success also in
    points, ``success_points``), with its 95 % Welch t interval over seeds under ``interval``
    (:func:`cadence_bullet.analysis.stats.welch_interval`; None with one seed), beside
    :data:`PAPER_HEADLINE`.

    Args:
        runs: dicts with ``mode``, ``config`` (a run's config.json) and ``summary`` (its test.json's).
    """
    table = {}
    for name, members in _by_policy(runs).items():
        per_seed = {m: [] for m in _MEASURES}
        for r in members:
            s = r["summary"]
            acquired = s["mean_acquisitions"]
            per_seed["success"].append(s["success_rate"])
            per_seed["acquisitions"].append(acquired)
            per_seed["energy"].append(s["mean_energy_mJ"])
            per_seed["latency"].append(s["mean_latency_ms"] / acquired if acquired else 0.0)
            per_seed["power"].append(s["mean_energy_mJ"] / s["mean_latency_ms"] if s["mean_latency_ms"] else 0.0)
        mode, rho, _, _ = _policy_key(members[0])
        size, static_net = _static_size(members[0]) if mode == "static" else (0.0, False)
        table[name] = {"mode": mode, "static_rho": rho, "size": size, "static_network": static_net,
                       "runs": [r["name"] for r in members if "name" in r],
                       **{m: {"mean": float(np.mean(v)), "sd": float(np.std(v)), "seeds": len(v),
                              "values": [float(x) for x in v]} for m, v in per_seed.items()}}
    static = [n for n, v in table.items() if v["mode"] == "static"]
    if static:
        against = max(static, key=lambda n: (table[n]["size"], table[n]["static_network"]))
        largest = table[against]
        for v in table.values():
            if v["mode"] == "adaptive":
                v["vs_largest_static"] = {m: (100.0 * (v[m]["mean"] - largest[m]["mean"]) / largest[m]["mean"]
                                              if largest[m]["mean"] else None) for m in _MEASURES}
                v["vs_largest_static"]["success_points"] = 100.0 * (v["success"]["mean"] - largest["success"]["mean"])
                v["vs_largest_static"]["against"] = against
                # 95 % Welch t intervals of the same changes (None with a single seed on either side)
                v["vs_largest_static"]["interval"] = {
                    m: _scaled(welch_interval(v[m]["values"], largest[m]["values"]),
                               100.0 / largest[m]["mean"] if largest[m]["mean"] else None) for m in _MEASURES}
                v["vs_largest_static"]["interval"]["success_points"] = _scaled(
                    welch_interval(v["success"]["values"], largest["success"]["values"]), 100.0)
    return table


def path_union_saturation(runs: list[dict]) -> dict:
    """The paper's union-of-successful-paths analysis over the static policies: add them one at a
    time, by descending width and greedily (each time the one that solves the most paths not yet
    solved), and count the hold-out test paths the union solves after each.

    Per seed the policies' runs of that seed are compared (a path is its world and index);
    returns ``{"seeds": {seed: {"descending": [(policy, union size), ...], "greedy": [...]}},
    "paths": test paths, "random": ...}``, or an empty dict with fewer than two static policies.

    ``random`` is the null that the claim "they solve different paths" is judged against: the
    union over seeds (``observed_mean``) beside what it would be if each policy solved as many
    paths as it does, at random (:func:`cadence_bullet.analysis.stats.random_union`, 2,000 draws:
    ``null_mean`` and the central 95 %, ``null_95``). A union beats the best single policy by
    construction; it beats the null only where the policies' solved paths overlap less than chance.
    """
    static = {name: m for name, m in _by_policy(runs).items() if m[0]["mode"] == "static"}
    if len(static) < 2:
        return {}
    solved: dict[int, dict[str, set]] = {}
    for name, members in static.items():
        for r in members:
            seed = int(r["config"].get("seed", 0))
            solved.setdefault(seed, {})[name] = {(p.get("world"), p["path"]) for p in r["paths"] if p["success"]}
    out = {"seeds": {}, "paths": len(next(iter(static.values()))[0]["paths"])}
    observed, null = [], []
    for seed, sets in sorted(solved.items()):
        if len(sets) < 2:
            continue
        order = sorted(sets, key=lambda n: tuple(-x for x in _static_size(static[n][0])))
        union, descending = set(), []
        for name in order:
            union |= sets[name]
            descending.append((name, len(union)))
        union, greedy, left = set(), [], dict(sets)
        while left:
            name = max(left, key=lambda n: (len(left[n] - union), -order.index(n)))  # ties: the wider
            union |= left.pop(name)
            greedy.append((name, len(union)))
        out["seeds"][seed] = {"descending": descending, "greedy": greedy}
        observed.append(len(union))
        null.append(random_union([len(v) for v in sets.values()], out["paths"], seed=seed))
    if observed:
        pooled = np.mean(null, axis=0)  # per draw, the mean over seeds: the null of the seeds' mean union
        out["random"] = {"observed_mean": float(np.mean(observed)), "null_mean": float(pooled.mean()),
                         "null_95": [float(np.percentile(pooled, 2.5)), float(np.percentile(pooled, 97.5))]}
    return out


def _path_union_figure(union: dict) -> bytes:
    from cadence_bullet.plotting import plt, png_bytes

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    for ax, key in zip(axes, ("descending", "greedy"), strict=True):
        for seed, curves in union["seeds"].items():
            names, sizes = zip(*curves[key], strict=True)
            ax.plot(range(1, len(sizes) + 1), sizes, marker="o", label=f"seed {seed}: " + ", ".join(names))
        ax.set_xlabel("static policies in the union")
        ax.set_title(f"added by {'descending width' if key == 'descending' else 'greedy choice'}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    axes[0].set_ylabel(f"test paths solved by any (of {union['paths']})")
    fig.tight_layout()
    return png_bytes(fig)


def headline_md(table: dict) -> str:
    """The headline table (:func:`headline`) as markdown, against the largest static pipeline and the paper."""
    def cell(v: dict, scale: float = 1.0, digits: int = 1) -> str:
        return f"{v['mean'] * scale:.{digits}f} +- {v['sd'] * scale:.{digits}f}"

    lines = ["| policy | seeds | success (%) | acquisitions per path | latency per inference (ms) | power (W) | "
             "depth energy per path (mJ) |", "|---|---|---|---|---|---|---|"]
    for name, v in table.items():
        lines.append(f"| {name} | {v['success']['seeds']} | {cell(v['success'], 100)} | {cell(v['acquisitions'])} | "
                     f"{cell(v['latency'], digits=2)} | {cell(v['power'], digits=2)} | {cell(v['energy'], digits=0)} |")
    changes = [(name, v["vs_largest_static"]) for name, v in table.items() if "vs_largest_static" in v]
    if changes:
        against = changes[0][1]["against"]
        lines += ["", f"| against the largest static pipeline ({against}) | acquisitions | latency | power | energy | "
                  "accuracy |",
                  "|---|---|---|---|---|---|"]
        pct = lambda x: "n/a" if x is None else f"{x:+.1f} %"  # noqa: E731
        for name, c in changes:
            lines.append(f"| {name} | {pct(c['acquisitions'])} | {pct(c['latency'])} | {pct(c['power'])} | "
                         f"{pct(c['energy'])} | {pct(c['success'])} ({c['success_points']:+.1f} points) |")
        p = PAPER_HEADLINE
        lines.append(f"| the paper (CADENCE, alpha 256) | {p['acquisitions']:+.2f} % | {p['latency']:+.1f} % | "
                     f"{p['power']:+.1f} % | {p['energy']:+.1f} % | {p['success']:+.2f} % |")
    return "\n".join(lines) + "\n"


def _table(runs: list[dict], base: dict) -> str:
    lines = ["| policy | test success | energy per path (mJ) | steps | acquisitions | latency per path (ms) |",
             "|---|---|---|---|---|---|"]
    for label, s in [(f"{r['label']} ({r['name']})", r["summary"]) for r in runs] + list(base.items()):
        lines.append(f"| {label} | {s['success_rate']:.3f} | {s['mean_energy_mJ']:.1f} | {s['mean_steps']:.1f} | "
                     f"{s['mean_acquisitions']:.1f} | {s['mean_latency_ms']:.1f} |")
    return "\n".join(lines) + "\n"


@owns_output("report")
def nav_report(run_dirs: list[str | Path], out: str | Path, cfg: Preset | None = None,
               baselines: tuple[str, ...] = ("random", "greedy"), baseline_paths: int | None = None) -> dict:
    """Write the figures, report.json and report.md for ``run_dirs`` into ``out``; returns the
    report (per run: label, test summary, best validation; baselines; the adaptive policy's
    energy as a share of the largest static pipeline's). The baselines (:func:`_baselines`'
    ``names`` and ``n_paths``) run under the first run's own preset; ``cfg`` is only for
    runs that predate stored presets."""
    from cadence_bullet.nav.run import load_run

    runs = [_load_run(Path(d)) for d in run_dirs]
    if not runs:
        raise DatasetError("no run folders given")
    cfg, _ = load_run(run_dirs[0], cfg)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = _baselines(runs[0], cfg, tuple(baselines), baseline_paths, store=out / "baselines.json")
    report = {"runs": {r["name"]: {"label": r["label"], "test": r["summary"],
                                   "best_val_success": max((v["success_rate"] for v in r["validation"]), default=None)}
                       for r in runs},
              "baselines": base, "headline": headline(runs), "path_union": path_union_saturation(runs)}
    static = [r for r in runs if r["mode"] == "static"]
    if static:
        largest = max(static, key=_static_size)
        for r in runs:
            if r["mode"] == "adaptive" and largest["summary"]["mean_energy_mJ"] > 0:
                report["runs"][r["name"]]["energy_vs_largest_static"] = (
                    r["summary"]["mean_energy_mJ"] / largest["summary"]["mean_energy_mJ"])
    for r in runs:
        if r["mode"] == "adaptive":
            b = width_behaviour(r["paths"], r["config"]["preset"]["drone"]["move_magnitudes_m"])
            b["persistence"] = {str(k): {"runs": len(v), "mean_steps": float(np.mean(v))}
                                for k, v in b["persistence"].items()}
            b["avoided"] = {str(k): v for k, v in b["avoided"].items()}
            b["magnitude"] = {f"{k:g}": v for k, v in b["magnitude"].items()}
            report["runs"][r["name"]]["width_behaviour"] = b
    world_dir = None
    try:
        cache = as_list(runs[0]["config"]["cache"])[0]  # a run of several worlds: the first world's map
        world_dir = Path(read_manifest(Path(cache), "cadence cache")["world_dir"])
    except (DatasetError, KeyError):
        pass
    figures = _figures(runs, base, world_dir)
    if report["path_union"]:
        figures["path_union.png"] = _path_union_figure(report["path_union"])
    for name, data in figures.items():
        atomic_write_bytes(out / name, data)
    atomic_write_json(out / "report.json", report)
    atomic_write_bytes(out / "report.md", (_table(runs, base) + "\n" + headline_md(report["headline"])).encode())
    write_results(out / "results", runs, base, profile=cfg.energy.profile)
    return report

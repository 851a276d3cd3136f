"""Where an adaptive map policy spends its depth compute: the width it chose at each step of its
evaluation against what the step's context held (how much of the next view is new territory on
its map, how far the target is, how cluttered the neighbourhood is).

The paper's thesis is that the learned policy spends compute where navigation needs it. With the
perceived map in the observation the question can be asked directly: does the policy choose its
full width where the next frame looks into unknown cells, and none where its map already knows
what the frame would show? The flights are replayed in the run's own env from its evaluation
file (the same actions give the same flight: the cache backend is deterministic), so nothing here
changes what was measured.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cadence_bullet.errors import DatasetError

NEIGHBOURHOOD_CELLS = 8
"""Radius of the neighbourhood whose true occupied share is the step's obstacle density, cells."""

BINS = 4
"""Quantile bins of each context measure."""


def step_context(env) -> dict:
    """The context of the env's current state (its episode's map as observed so far): the share
    of the next view's ray cells (on the map) still unknown, the distance to the target (m), and
    the true occupied share within NEIGHBOURHOOD_CELLS."""
    from cadence_bullet.nav.perceived_map import UNKNOWN

    e = env.episode
    state = e.map.world_state()
    n = state.shape[0]
    cells = env.world.map_geometry.view_cells(e.heading) + (e.ix, e.iy)
    on_map = ((cells >= 0) & (cells < n)).all(axis=1)
    cells = cells[on_map]
    unknown = float(np.mean(state[cells[:, 0], cells[:, 1]] == UNKNOWN)) if len(cells) else 0.0
    occupied = env.world.backend.occupied
    r = NEIGHBOURHOOD_CELLS
    x0, x1, y0, y1 = max(e.ix - r, 0), min(e.ix + r + 1, n), max(e.iy - r, 0), min(e.iy + r + 1, n)
    res = env.world.map_geometry.res_m
    return {"unknown_ahead": unknown, "target_m": float(np.hypot(e.ix - e.tx, e.iy - e.ty) * res),
            "density": float(occupied[x0:x1, y0:y1].mean())}


def _binned(values: np.ndarray, rho: np.ndarray, full: float) -> list[dict]:
    """Quantile bins of ``values``: each bin's range, steps, mean width, and the shares of steps at
    the full width and at width 0."""
    edges = np.unique(np.quantile(values, np.linspace(0, 1, BINS + 1)))
    which = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
    out = []
    for b in range(len(edges) - 1):
        r = rho[which == b]
        if len(r):
            out.append({"from": round(float(edges[b]), 3), "to": round(float(edges[b + 1]), 3), "steps": int(len(r)),
                        "mean_rho": round(float(r.mean()), 3), "full_width": round(float(np.mean(r == full)), 3),
                        "zero_width": round(float(np.mean(r == 0)), 3)})
    return out


def width_context(run_dir: str | Path, split: str = "test", n_paths: int | None = None,
                  flights_file: str | Path | None = None) -> dict:
    """Replay a run's evaluation flights (``flights_file``; default ``eval_SPLIT.json``, else the
    run's own ``test.json`` for the test split) and relate each step's chosen width (``rhos[t +
    1]``, chosen with ``actions[t]`` from observation t) to that observation's context
    (:func:`step_context`).

    Returns:
        ``{"steps", "correlation": {measure: Pearson r with the width}, "bins": {measure: [...]}}``
        for the measures unknown_ahead (share, 0-1), target_m (m) and density (share, 0-1).

    Raises:
        DatasetError: no evaluation file, a run without the map, or a replay that leaves the
            recorded trajectory.
    """
    from cadence_bullet.nav.run import load_run, run_env

    run = Path(run_dir)
    cfg, record = load_run(run)
    if not cfg.nav.map_in_obs:
        raise DatasetError(f"{run}: trained without nav.map_in_obs (the context is read from its map)")
    source = Path(flights_file) if flights_file is not None else run / f"eval_{split}.json"
    if flights_file is None and split == "test" and not source.is_file():
        source = run / "test.json"
    try:
        flights = json.loads(source.read_text())["paths"]
    except FileNotFoundError:
        raise DatasetError(f"{source}: missing (make it with: cadence evaluate --run {run} --split {split})") from None
    if n_paths is not None:
        flights = [flights[int(k)] for k in np.linspace(0, len(flights) - 1, min(n_paths, len(flights))).round()]
    env = run_env(record, cfg)
    names = [w.name for w in env.worlds]
    rho, context = [], {"unknown_ahead": [], "target_m": [], "density": []}
    for f in flights:
        env.reset(options={"split": split, "index": int(f["path"]), "world": names.index(f["world"])})
        for t, action in enumerate(f["actions"]):
            for k, v in step_context(env).items():
                context[k].append(v)
            rho.append(f["rhos"][t + 1])
            _, _, term, trunc, info = env.step(int(action))
            if list(info["position"]) != list(f["trajectory"][t + 1]):
                raise DatasetError(f"{source}: path {f['path']} leaves its recorded trajectory at step {t} "
                                   f"(the cache or the run changed since it was evaluated)")
            if term or trunc:
                break
    rho = np.asarray(rho, float)
    full = max(cfg.nav.rhos) if record["mode"] == "adaptive" else float(record["static_rho"])
    values = {k: np.asarray(v, float) for k, v in context.items()}
    correlation = {k: (round(float(np.corrcoef(v, rho)[0, 1]), 3) if v.std() > 0 and rho.std() > 0 else None)
                   for k, v in values.items()}
    return {"run": str(run), "split": split, "paths": len(flights), "steps": int(len(rho)),
            "mean_rho": round(float(rho.mean()), 3), "correlation": correlation,
            "bins": {k: _binned(v, rho, full) for k, v in values.items()}}

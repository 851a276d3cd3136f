"""A flight to watch: one episode of a trained policy, frame by frame, as a GIF or an MP4.

Each frame sets side by side the camera's RGB view where the drone stands, the depth the policy
perceived at the width it chose for that step (metres, with a colour bar; blank where it chose
rho = 0 and acquired nothing), and the top-down map: the occupied cells, the trajectory so far
coloured by the width of each step, the start and the target; the title gives the step, the
width and the depth energy spent so far. One frame per step of the episode.

The policy flies the path again in the run's own env (the cache backend, or ``live``: PyBullet and
the network in the loop), so the frames are the flight its test record describes.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from cadence_bullet.errors import ConfigError

FORMATS = (".gif", ".mp4")


def fly(run_dir: str | Path, split: str = "test", path: int = 0, backend: str = "cache",
        checkpoint: str = "best") -> tuple[list[dict], dict]:
    """Fly path ``path`` of ``split`` with the run's policy; (one dict per step, the episode).

    Each step: ``ix``, ``iy``, ``heading`` (the cell and heading after it), ``rho`` (the width
    perceived there), ``rgb`` (H, W, 3) uint8, ``depth_m`` (H, W) float32 metres or None (rho 0),
    ``energy_mJ`` (so far). The episode: ``start`` and ``target`` cells, ``success``, ``steps``,
    ``occupied`` (n, n) bool, ``res_m``, ``size_m``.

    Raises:
        ConfigError: ``path`` is not a path of the split.
    """
    from cadence_bullet.nav.algorithms import load_policy
    from cadence_bullet.nav.checkpoints import model_file
    from cadence_bullet.nav.run import load_run, run_env

    run = Path(run_dir)
    cfg, record = load_run(run)
    env = run_env(record, cfg, backend=backend)
    if not 0 <= path < len(env.paths[split]):
        raise ConfigError(f"--path {path}: the {split} split of {run} has paths 0..{len(env.paths[split]) - 1}")
    model = load_policy(model_file(run, checkpoint), record["model_class"])
    obs, info = env.reset(options={"split": split, "index": path})
    e = env.episode
    episode = {"start": (e.ix, e.iy), "target": (e.tx, e.ty), "occupied": np.asarray(env.motion.occupied, bool),
               "res_m": env.res, "size_m": env.size_m, "ground_truth": env.mode == "ground_truth"}
    steps, energy, done = [], 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(int(action))
        done = terminated or truncated
        energy += info["energy_mJ"]
        rho = float(info["rho"])
        depth = None if rho == 0 else env.backend.depth_cm(e.ix, e.iy, e.heading, rho).astype(np.float32) / 100.0
        steps.append({"ix": e.ix, "iy": e.iy, "heading": e.heading, "rho": rho, "energy_mJ": energy,
                      "rgb": env.backend.rgb(e.ix, e.iy, e.heading), "depth_m": depth})
    episode.update(success=bool(info["is_success"]), steps=len(steps))
    if backend == "live":
        env.backend.close()
    return steps, episode


def frames(steps: list[dict], episode: dict, max_depth_m: float = 60.0, dpi: int = 72,
           margin_m: float = 12.0) -> list[np.ndarray]:
    """One (H, W, 3) uint8 image per step (all of one size); the map shows the flight's bounding box
    grown by ``margin_m``."""
    from cadence_bullet.plotting import plt

    res, half = episode["res_m"], episode["size_m"] / 2
    centre = lambda ix, iy: (-half + (ix + 0.5) * res, -half + (iy + 0.5) * res)  # noqa: E731
    every = np.array([centre(*episode["start"]), centre(*episode["target"])]
                     + [centre(q["ix"], q["iy"]) for q in steps])
    lo, hi = np.maximum(every.min(axis=0) - margin_m, -half), np.minimum(every.max(axis=0) + margin_m, half)
    seen = "rendered depth" if episode.get("ground_truth") else "depth perceived"
    widths = sorted({s["rho"] for s in steps}, reverse=True)
    cmap = plt.get_cmap("viridis")
    colour = {r: cmap(i / max(len(widths) - 1, 1)) for i, r in enumerate(widths)}
    out = []
    for t, s in enumerate(steps):
        fig, axes = plt.subplots(1, 3, figsize=(11, 3.6), dpi=dpi, gridspec_kw={"width_ratios": [1.6, 1.6, 1.2]})
        axes[0].imshow(s["rgb"])
        axes[0].set_title("camera", fontsize=9)
        if s["depth_m"] is None:
            axes[1].imshow(np.zeros_like(s["rgb"][..., 0]), cmap="gray", vmin=0, vmax=1)
            axes[1].text(0.5, 0.5, "rho 0: no image", color="w", ha="center", va="center",
                         transform=axes[1].transAxes)
        else:
            im = axes[1].imshow(np.minimum(s["depth_m"], max_depth_m), cmap="magma_r", vmin=0, vmax=max_depth_m)
            fig.colorbar(im, ax=axes[1], fraction=0.046, pad=0.02, label="m")
        axes[1].set_title(f"{seen} at rho {s['rho']:g}", fontsize=9)
        for ax in axes[:2]:
            ax.set_xticks([])
            ax.set_yticks([])
        ax = axes[2]
        ax.imshow(episode["occupied"].T, origin="lower", cmap="Greys", extent=(-half, half, -half, half),
                  vmin=0, vmax=1.5)
        xy = np.array([centre(*episode["start"])] + [centre(q["ix"], q["iy"]) for q in steps[:t + 1]])
        ax.plot(xy[:, 0], xy[:, 1], color="0.5", lw=0.8)
        ax.scatter(xy[1:, 0], xy[1:, 1], c=[colour[q["rho"]] for q in steps[:t + 1]], s=10, zorder=3)
        ax.plot(*centre(*episode["start"]), "bs", ms=5)
        ax.plot(*centre(*episode["target"]), "r*", ms=10)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title("map: " + ", ".join(f"rho {r:g}" for r in widths), fontsize=8)
        fig.suptitle(f"step {t + 1} / {len(steps)}   rho {s['rho']:g}   depth energy {s['energy_mJ']:,.0f} mJ"
                     + (("   reached" if episode["success"] else "   not reached") if t == len(steps) - 1 else ""),
                     fontsize=10)
        fig.tight_layout()
        fig.canvas.draw()
        out.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
        plt.close(fig)
    return out


def encode(images: list[np.ndarray], suffix: str, fps: float = 4.0) -> bytes:
    """The frames as a looping GIF (Pillow) or an MP4 (OpenCV's mp4v)."""
    if suffix == ".gif":
        from PIL import Image

        buf = io.BytesIO()
        pil = [Image.fromarray(f).convert("P", palette=Image.ADAPTIVE, colors=128) for f in images]
        pil[0].save(buf, format="GIF", save_all=True, append_images=pil[1:], duration=int(1000 / fps), loop=0)
        return buf.getvalue()
    import tempfile

    import cv2

    h, w = images[0].shape[:2]
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "flight.mp4"
        writer = cv2.VideoWriter(str(f), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        for img in images:
            writer.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        writer.release()
        return f.read_bytes()


def replay(run_dir: str | Path, out: str | Path, split: str = "test", path: int = 0, backend: str = "cache",
           fps: float = 4.0, dpi: int = 72) -> dict:
    """Write the flight of path ``path`` to ``out`` (.gif or .mp4); returns what it shows.

    Raises:
        ConfigError: ``out`` has another suffix, or exists (a replay never overwrites a file).
    """
    from cadence_bullet.fsutil import atomic_write_bytes

    out = Path(out)
    if out.suffix not in FORMATS:
        raise ConfigError(f"--out {out}: give a .gif or .mp4 file")
    if out.exists():
        raise ConfigError(f"{out} exists: give a new --out (a replay never overwrites a file)")
    steps, episode = fly(run_dir, split, path, backend)
    atomic_write_bytes(out, encode(frames(steps, episode, dpi=dpi), out.suffix, fps))
    return {"out": str(out), "frames": len(steps), "steps": episode["steps"], "success": episode["success"],
            "energy_mJ": steps[-1]["energy_mJ"] if steps else 0.0, "widths": [s["rho"] for s in steps]}


def flights_to_show(test_paths: list[dict]) -> dict[str, int]:
    """From a run's test records (``test.json``'s ``paths``, one world's or the first world's):
    the path of a successful flight and of a failed one to watch, each the one of fewest steps
    among those of more than 3 (a flight, not a hop; a short file); absent where there is none."""
    world = test_paths[0].get("world") if test_paths else None
    chosen = {}
    for outcome, wanted in (("success", True), ("failure", False)):
        pool = [p for p in test_paths if p.get("world") == world and p["success"] == wanted]
        longer = [p for p in pool if p["steps"] > 3] or pool
        if longer:
            chosen[outcome] = int(min(longer, key=lambda p: (p["steps"], p["path"]))["path"])
    return chosen


def report_flights(run_dirs: list[str | Path], out: str | Path, dpi: int = 48) -> list[dict]:
    """A successful and a failed test flight of each run (:func:`flights_to_show`) as GIFs in
    ``out`` (``flight-RUN-success.gif``, ``flight-RUN-failure.gif``; one already there is kept:
    a resumed report renders only what is missing); per flight its run, outcome, path, file."""
    from cadence_bullet.nav.run import read_run

    out, shown = Path(out), []
    for run in map(Path, run_dirs):
        test_paths = read_run(run).paths
        for outcome, path in flights_to_show(test_paths).items():
            file = out / f"flight-{run.name}-{outcome}.gif"
            if not file.is_file():
                replay(run, file, "test", path, dpi=dpi)
            record = next(p for p in test_paths if p["path"] == path)
            shown.append({"run": run.name, "outcome": outcome, "path": path, "steps": record["steps"],
                          "energy_mJ": record["energy_mJ"], "file": file.name})
    return shown

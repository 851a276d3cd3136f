"""World benchmark: time to generate and to load the quick and paper worlds, bodies, triangles."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from cadence_bullet.config import get_preset
from cadence_bullet.sim._bullet import pybullet as p
from cadence_bullet.sim.scene import load_world
from cadence_bullet.world.build import generate_world


def run(seed: int = 7, log=print) -> dict:
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in ("quick", "paper"):
            cfg = get_preset(preset).world
            t = time.perf_counter()
            generate_world(cfg, seed, preset, Path(tmp) / preset)
            out[f"generate_s_{preset}"] = round(time.perf_counter() - t, 3)
            scene = load_world(Path(tmp) / preset)
            out[f"load_s_{preset}"] = round(scene.load_s, 3)
            out[f"bodies_{preset}"] = p.getNumBodies(physicsClientId=scene.client)
            out[f"render_bodies_{preset}"] = len(scene.render_bodies)
            out[f"triangles_{preset}"] = scene.triangles
            out[f"objects_{preset}"] = len(scene.world["objects"])
            p.disconnect(scene.client)
            log(f"{preset:6s} {cfg.size_m:g} m: generate {out[f'generate_s_{preset}']:.2f} s, "
                f"load {out[f'load_s_{preset}']:.2f} s, {out[f'objects_{preset}']} objects, "
                f"{out[f'bodies_{preset}']} bodies ({out[f'render_bodies_{preset}']} render meshes), "
                f"{out[f'triangles_{preset}']} triangles")
    log(f"targets: generate paper < 60 s ({out['generate_s_paper'] / 60:.2f}x of budget), "
        f"load quick < 5 s ({out['load_s_quick'] / 5:.2f}x of budget)")
    return out

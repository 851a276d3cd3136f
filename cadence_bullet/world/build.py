"""Generate a world folder: world.json, render meshes, textures, occupancy.npz and map.png.

The folder is built in a temporary sibling and renamed into place, so a killed run leaves either
the previous complete world or none; a rerun over a valid world with the same seed and config
does nothing.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np

from cadence_bullet import __version__
from cadence_bullet.config import WorldConfig
from cadence_bullet.errors import WorldSpecError
from cadence_bullet.fsutil import atomic_write_bytes, json_bytes, npz_bytes, sha256_bytes
from cadence_bullet.outputs import owns_output
from cadence_bullet.world.geometry import ground_geometry, object_geometry
from cadence_bullet.world.grid import HOLDOUT_QUADRANT, QUADRANTS
from cadence_bullet.world.layout import generate_objects
from cadence_bullet.world.mapplot import render_map
from cadence_bullet.world.meshes import group_by_tile, obj_bytes
from cadence_bullet.world.occupancy import build_grids
from cadence_bullet.world.spec import SCHEMA_VERSION, validate_world_dir
from cadence_bullet.world.textures import GROUND_MATERIALS, draw_texture


def world_solids(objects: list[dict]) -> list:
    """All collision solids of the objects, in object order."""
    return [s for o in objects for s in object_geometry(o)[1]]


def build_world_files(cfg: WorldConfig, seed: int, preset: str, with_map: bool = True) -> dict[str, bytes]:
    """Every file of the world folder as ``{relative path: bytes}`` (nothing is written)."""
    objects = generate_objects(cfg, seed)
    half = cfg.size_m / 2
    visuals, solids = list(ground_geometry(half)), []
    for o in objects:
        v, s = object_geometry(o)
        visuals += v
        solids += s
    files: dict[str, bytes] = {}
    meshes = []
    groups = group_by_tile(visuals, half, cfg.tile_m)
    # load order = draw order: occluders first, so that ground pixels behind them fail the depth
    # test before TinyRenderer shades them (about 7% faster renders)
    draw_order = lambda kv: (kv[0][0] == "underlay", kv[0][0] in GROUND_MATERIALS, kv[0])  # noqa: E731
    for (material, tx, ty), tris in sorted(groups.items(), key=draw_order):
        tri = np.concatenate(tris)
        rel = f"meshes/{material}_{tx}_{ty}.obj"
        files[rel] = obj_bytes(tri, material)
        meshes.append({"file": rel, "material": material, "texture": f"textures/{material}.png",
                       "triangles": int(len(tri)), "sha256": sha256_bytes(files[rel])})
    textures = {}
    for material in sorted({m["material"] for m in meshes}):
        rgb = draw_texture(material, cfg.texture_px, seed)
        ok, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        rel = f"textures/{material}.png"
        files[rel] = png.tobytes()
        textures[material] = {"file": rel, "sha256": sha256_bytes(files[rel])}
    grids = build_grids(solids, cfg)
    files["occupancy.npz"] = npz_bytes(grids)
    world = {
        "schema_version": SCHEMA_VERSION,
        "generator": f"cadence_bullet {__version__}",
        "seed": int(seed),
        "preset": preset,
        "config": dataclasses.asdict(cfg),
        "bounds": {"x_min": -half, "x_max": half, "y_min": -half, "y_max": half},
        "flight_alt_m": cfg.flight_alt_m,
        "grid_res_m": cfg.grid_res_m,
        "quadrants": {q: {"x": [0.0 if "E" in q else -half, half if "E" in q else 0.0],
                          "y": [0.0 if "N" in q else -half, half if "N" in q else 0.0],
                          "split": "holdout" if q == HOLDOUT_QUADRANT else "train"}
                      for q in QUADRANTS},
        "objects": objects,
        "render_meshes": meshes,
        "textures": textures,
        "occupancy": {"file": "occupancy.npz", "sha256": sha256_bytes(files["occupancy.npz"]),
                      "cells": cfg.grid_cells, "free_cells": int((~grids["occupied"]).sum())},
    }
    files["world.json"] = json_bytes(world)
    if with_map:
        files["map.png"] = render_map(world, grids)
    return files


@owns_output("world")
def generate_world(cfg: WorldConfig, seed: int, preset: str, out: Path, force: bool = False) -> str:
    """Write the world folder ``out``; returns 'written' or 'exists' (valid and identical inputs).

    Raises:
        WorldSpecError: ``out`` holds a different valid world and ``force`` is not set.
    """
    out = Path(out)
    for left in [*out.parent.glob(f".{out.name}.*.partial"), *out.parent.glob(f".{out.name}.old-*")]:
        shutil.rmtree(left, ignore_errors=True)  # a killed generation's (this folder's lock is ours)
    if out.exists() and not force:
        try:
            data, old_cfg = validate_world_dir(out, check_hashes=True)
        except WorldSpecError:
            data = None  # an incomplete or corrupt world: rebuild it
        if data is not None:
            if data["seed"] == seed and old_cfg == cfg and (out / "map.png").is_file():
                return "exists"
            raise WorldSpecError(f"{out}: holds a world with seed {data['seed']} and another config; "
                                 "pass --force to replace it or choose another --out")
    files = build_world_files(cfg, seed, preset)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    os.chmod(tmp, 0o755)  # mkdtemp creates 0700
    try:
        for rel, data in files.items():
            atomic_write_bytes(tmp / rel, data)
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old)
        else:
            os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return "written"

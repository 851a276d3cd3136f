"""The world.json schema and its validation.

world.json (schema_version 1) holds::

    schema_version, generator, seed, preset, config (the WorldConfig used),
    bounds {x_min, x_max, y_min, y_max} (metres), flight_alt_m, grid_res_m,
    quadrants {NE|NW|SW|SE: {x: [lo, hi], y: [lo, hi], split: train|holdout}},
    objects [{id, kind, pose {x, y, z, yaw_deg}, dims {...}, material}],
    render_meshes [{file, material, texture, triangles, sha256}],
    textures {material: {file, sha256}}, occupancy {file, sha256}

``validate_world_dir`` checks all of it and raises :class:`WorldSpecError` with one line that
names the file and the field.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from cadence_bullet.config import WorldConfig, apply_overrides
from cadence_bullet.errors import ConfigError, WorldSpecError
from cadence_bullet.fsutil import sha256_file
from cadence_bullet.world.geometry import FLAT_KINDS, KINDS
from cadence_bullet.world.grid import HOLDOUT_QUADRANT, QUADRANTS
from cadence_bullet.world.textures import MATERIALS

SCHEMA_VERSION = 1

_DIMS: dict[str, tuple[str, ...]] = {
    **{k: ("size_x_m", "size_y_m") for k in FLAT_KINDS},
    "house": ("wall_height_m", "roof_height_m"),
    "garage": ("size_x_m", "size_y_m", "height_m"),
    "fence": ("size_x_m", "size_y_m", "height_m"),
    "hedge": ("size_x_m", "size_y_m", "height_m"),
    "tree": ("height_m", "crown_radius_m", "crown_base_m", "trunk_radius_m"),
    "pole": ("height_m", "radius_m"),
    "car": ("length_m", "width_m", "height_m"),
}
_MATERIAL_SLOTS: dict[str, tuple[str, ...]] = {
    "house": ("walls", "roof"), "garage": ("walls", "roof"), "tree": ("bark", "leaves"), "car": ("paint", "glass"),
}


def _fail(path: Path, field: str, msg: str) -> None:
    raise WorldSpecError(f"{path}: {field}: {msg}")


def _num(path: Path, field: str, v: Any, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        _fail(path, field, f"expected a number, got {v!r}")
    if positive and v <= 0:
        _fail(path, field, f"expected a positive number, got {v!r}")
    return float(v)


def _need(path: Path, obj: Any, key: str, field: str, typ: type | tuple) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        _fail(path, field, "missing")
    if not isinstance(obj[key], typ):
        _fail(path, field, f"expected {getattr(typ, '__name__', typ)}, got {type(obj[key]).__name__}")
    return obj[key]


def read_world_json(world_dir: Path) -> dict:
    """Parse world.json, with one clear error line for a missing, truncated or non-JSON file."""
    path = Path(world_dir) / "world.json"
    if not Path(world_dir).is_dir():
        raise WorldSpecError(f"{world_dir}: not a world folder (no such directory)")
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise WorldSpecError(f"{path}: missing (run scripts/generate_world.py first)") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise WorldSpecError(f"{path}: not valid JSON (truncated or corrupt?): {e.msg} at line {e.lineno}") from None
    if not isinstance(data, dict):
        raise WorldSpecError(f"{path}: expected a JSON object at the top level")
    return data


def validate_spec(data: dict, path: Path) -> WorldConfig:
    """Validate the parsed world.json; returns its :class:`WorldConfig`."""
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        _fail(path, "schema_version", f"expected {SCHEMA_VERSION}, got {version!r}")
    _need(path, data, "seed", "seed", int)
    _need(path, data, "preset", "preset", str)
    try:
        cfg = apply_overrides(WorldConfig(), _need(path, data, "config", "config", dict), "config")
    except ConfigError as e:
        raise WorldSpecError(f"{path}: {e}") from None
    bounds = _need(path, data, "bounds", "bounds", dict)
    half = cfg.size_m / 2
    for key, want in (("x_min", -half), ("x_max", half), ("y_min", -half), ("y_max", half)):
        got = _num(path, f"bounds.{key}", bounds.get(key))
        if abs(got - want) > 1e-6:
            _fail(path, f"bounds.{key}", f"expected {want} for size_m {cfg.size_m}, got {got}")
    quads = _need(path, data, "quadrants", "quadrants", dict)
    if sorted(quads) != sorted(QUADRANTS):
        _fail(path, "quadrants", f"expected {', '.join(sorted(QUADRANTS))}, got {sorted(quads)}")
    if quads[HOLDOUT_QUADRANT].get("split") != "holdout":
        _fail(path, f"quadrants.{HOLDOUT_QUADRANT}.split", "the top-left quadrant must be the hold-out region")

    objects = _need(path, data, "objects", "objects", list)
    for i, obj in enumerate(objects):
        f = f"objects[{i}]"
        if not isinstance(obj, dict):
            _fail(path, f, "expected an object")
        if obj.get("id") != i:
            _fail(path, f"{f}.id", f"expected {i}, got {obj.get('id')!r}")
        kind = _need(path, obj, "kind", f"{f}.kind", str)
        if kind not in KINDS:
            _fail(path, f"{f}.kind", f"unknown kind {kind!r} (known: {', '.join(KINDS)})")
        pose = _need(path, obj, "pose", f"{f}.pose", dict)
        x, y = (_num(path, f"{f}.pose.{k}", pose.get(k)) for k in ("x", "y"))
        for k in ("z", "yaw_deg"):
            _num(path, f"{f}.pose.{k}", pose.get(k))
        dims = _need(path, obj, "dims", f"{f}.dims", dict)
        for k in _DIMS[kind]:
            _num(path, f"{f}.dims.{k}", dims.get(k), positive=True)
        ex, ey = _extent(kind, dims, path, f)
        if abs(x) + ex > half + 1e-3 or abs(y) + ey > half + 1e-3:
            _fail(path, f"{f}.pose", f"{kind} at ({x}, {y}) lies outside the bounds +-{half} m")
        mat = obj.get("material")
        slots = _MATERIAL_SLOTS.get(kind)
        names = [mat] if slots is None else [(mat or {}).get(s) if isinstance(mat, dict) else None for s in slots]
        for s, name in zip(slots or ("",), names, strict=True):
            if name not in MATERIALS:
                _fail(path, f"{f}.material{'.' + s if s else ''}", f"unknown material {name!r}")
    return cfg


def _extent(kind: str, dims: dict, path: Path, field: str) -> tuple[float, float]:
    """Largest distances of the object's footprint from its pose along x and along y, metres."""
    if kind == "house":
        parts = _need(path, dims, "parts", f"{field}.dims.parts", list)
        if not parts:
            _fail(path, f"{field}.dims.parts", "expected at least one part")
        ex = ey = 0.0
        for j, part in enumerate(parts):
            if not (isinstance(part, list) and len(part) == 4):
                _fail(path, f"{field}.dims.parts[{j}]", "expected [dx0, dy0, dx1, dy1]")
            dx0, dy0, dx1, dy1 = (_num(path, f"{field}.dims.parts[{j}]", v) for v in part)
            if dx1 <= dx0 or dy1 <= dy0:
                _fail(path, f"{field}.dims.parts[{j}]", "expected dx0 < dx1 and dy0 < dy1")
            ex, ey = max(ex, abs(dx0), abs(dx1)), max(ey, abs(dy0), abs(dy1))
        if dims.get("roof") not in ("gable", "hip"):
            _fail(path, f"{field}.dims.roof", f"expected 'gable' or 'hip', got {dims.get('roof')!r}")
        return ex, ey
    if "size_x_m" in dims:
        return dims["size_x_m"] / 2, dims["size_y_m"] / 2
    if kind == "tree":
        if dims.get("species") not in ("deciduous", "conifer", "columnar", "small"):
            _fail(path, f"{field}.dims.species", f"unknown species {dims.get('species')!r}")
        if dims["crown_base_m"] >= dims["height_m"]:
            _fail(path, f"{field}.dims.crown_base_m", "must be below height_m")
        return dims["crown_radius_m"], dims["crown_radius_m"]
    if kind == "car":
        return dims["length_m"] / 2, dims["length_m"] / 2
    return dims["radius_m"], dims["radius_m"]


def validate_world_dir(world_dir: Path, check_hashes: bool = False) -> tuple[dict, WorldConfig]:
    """Validate a world folder: world.json, and that every mesh, texture and the occupancy exist.

    Args:
        world_dir: the folder written by ``generate_world``.
        check_hashes: also verify the sha256 of every file (slower; for ``cadence world validate``).

    Returns:
        the parsed world.json and its WorldConfig.
    """
    world_dir = Path(world_dir)
    data = read_world_json(world_dir)
    path = world_dir / "world.json"
    cfg = validate_spec(data, path)
    files = []
    for i, m in enumerate(_need(path, data, "render_meshes", "render_meshes", list)):
        files.append((f"render_meshes[{i}]", m))
        tex = (data.get("textures") or {}).get(m.get("material"))
        if tex is None:
            _fail(path, f"render_meshes[{i}].material", f"no texture entry for {m.get('material')!r}")
    for name, t in _need(path, data, "textures", "textures", dict).items():
        files.append((f"textures.{name}", t))
    files.append(("occupancy", _need(path, data, "occupancy", "occupancy", dict)))
    for field, entry in files:
        rel = entry.get("file") if isinstance(entry, dict) else None
        if not isinstance(rel, str):
            _fail(path, f"{field}.file", "missing")
        target = world_dir / rel
        if not target.is_file():
            _fail(path, f"{field}.file", f"{target} is missing")
        if check_hashes and sha256_file(target) != entry.get("sha256"):
            _fail(path, f"{field}.sha256", f"{target} does not match its checksum (corrupt or edited)")
    return data, cfg


# layers of occupancy.npz that every stage reads, with their dtype kind and whether they are (n, n)
_GRID_LAYERS = {"occupied": ("b", True), "solid": ("b", True), "height": ("f", True), "quadrant": ("i", True),
                "holdout": ("b", True), "centres_m": ("f", False)}


def world_checksum(world_dir: Path) -> str:
    """sha256 of world.json: it lists the checksum of every file of the world, so it names the world."""
    return sha256_file(Path(world_dir) / "world.json")


def load_grids(world_dir: Path) -> tuple[dict, WorldConfig, dict]:
    """Validate a world folder and read its occupancy layers, checked against world.json.

    Returns:
        the parsed world.json, its WorldConfig, and the layers of
        :func:`cadence_bullet.world.occupancy.build_grids` ((n, n) arrays indexed [ix, iy]).

    Raises:
        WorldSpecError: occupancy.npz is missing, unreadable, edited since generation (checksum), lacks
        a layer, or holds grids whose shape is not the world's n x n cells.
    """
    world_dir = Path(world_dir)
    data, cfg = validate_world_dir(world_dir)
    path = world_dir / data["occupancy"]["file"]
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as z:
            grids = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as e:
        raise WorldSpecError(f"{path}: unreadable ({type(e).__name__}: {e})") from None
    n = cfg.grid_cells
    for name, (kind, square) in _GRID_LAYERS.items():
        if name not in grids:
            raise WorldSpecError(f"{path}: layer {name!r} is missing")
        a = grids[name]
        want = (n, n) if square else (n,)
        if a.shape != want or a.dtype.kind != kind:
            raise WorldSpecError(f"{path}: layer {name!r} is {a.dtype} {a.shape}, expected {want} "
                                 f"for the world's {n} x {n} cells of {cfg.grid_res_m:g} m")
    if sha256_file(path) != data["occupancy"].get("sha256"):
        _fail(world_dir / "world.json", "occupancy.sha256",
              f"{path} does not match its checksum (corrupt, edited or from another world)")
    return data, cfg, grids

"""Determinism, layout content and the committed tiny world."""

import json
from collections import Counter

import numpy as np
import pytest

from cadence_bullet.world.build import build_world_files, world_solids
from cadence_bullet.world.grid import QUADRANTS, quadrant_of
from cadence_bullet.world.layout import generate_objects

from ..conftest import REPO


def test_same_seed_gives_byte_identical_files(tiny_cfg):
    a = build_world_files(tiny_cfg.world, 7, "tiny")
    b = build_world_files(tiny_cfg.world, 7, "tiny")
    assert a.keys() == b.keys()
    assert any(k.startswith("meshes/") for k in a) and "occupancy.npz" in a and "world.json" in a
    for k in a:
        assert a[k] == b[k], k


def test_two_seeds_differ(tiny_cfg):
    a = build_world_files(tiny_cfg.world, 7, "tiny", with_map=False)
    b = build_world_files(tiny_cfg.world, 8, "tiny", with_map=False)
    assert a["world.json"] != b["world.json"]
    assert a["occupancy.npz"] != b["occupancy.npz"]


def test_committed_tiny_world_is_what_the_generator_makes(tiny_cfg):
    """worlds/tiny-7 in the repo must be regenerated whenever the generator changes."""
    files = build_world_files(tiny_cfg.world, 7, "tiny")
    committed = REPO / "worlds" / "tiny-7"
    for rel, data in files.items():
        assert (committed / rel).read_bytes() == data, f"worlds/tiny-7/{rel} is stale: regenerate it"


@pytest.mark.parametrize("preset", ["tiny", "quick"])
def test_every_quadrant_holds_houses_trees_and_streets(preset):
    from cadence_bullet.config import get_preset

    objs = generate_objects(get_preset(preset).world, 7)
    seen = {q: Counter() for q in QUADRANTS}
    for o in objs:
        d, p = o["dims"], o["pose"]
        if o["kind"] == "road":  # a street touches a quadrant when its rectangle overlaps it
            for q in QUADRANTS:
                sx = 1 if q in ("NE", "SE") else -1
                sy = 1 if q in ("NE", "NW") else -1
                if (sx * (p["x"] + sx * d["size_x_m"] / 2) > 0) and (sy * (p["y"] + sy * d["size_y_m"] / 2) > 0):
                    seen[q]["road"] += 1
        else:
            seen[QUADRANTS[int(quadrant_of(p["x"], p["y"]))]][o["kind"]] += 1
    for q, c in seen.items():
        assert c["house"] >= 1 and c["tree"] >= 1 and c["road"] >= 1, (q, dict(c))


def test_quick_world_has_every_kind_and_varied_houses():
    from cadence_bullet.config import get_preset

    objs = generate_objects(get_preset("quick").world, 7)
    kinds = Counter(o["kind"] for o in objs)
    for k in ("road", "sidewalk", "marking", "house", "garage", "driveway", "fence", "hedge", "tree",
              "car", "pole", "lawn"):
        assert kinds[k] > 0, k
    houses = [o for o in objs if o["kind"] == "house"]
    assert {h["dims"]["roof"] for h in houses} == {"gable", "hip"}
    assert {h["dims"]["storeys"] for h in houses} == {1, 2}
    assert any(len(h["dims"]["parts"]) == 2 for h in houses)  # L-shaped
    assert len({h["material"]["walls"] for h in houses}) >= 4
    assert len({o["dims"]["species"] for o in objs if o["kind"] == "tree"}) == 4
    widths = {round(o["dims"]["size_x_m" if o["dims"]["size_x_m"] < o["dims"]["size_y_m"] else "size_y_m"], 1)
              for o in objs if o["kind"] == "road"}
    assert len(widths) > 1


def test_holdout_is_the_top_left_quadrant(tiny_world):
    world = json.loads((tiny_world / "world.json").read_text())
    assert world["quadrants"]["NW"]["split"] == "holdout"
    assert all(world["quadrants"][q]["split"] == "train" for q in ("NE", "SW", "SE"))
    with np.load(tiny_world / "occupancy.npz") as z:
        c = z["centres_m"]
        holdout = z["holdout"]
    gx, gy = np.meshgrid(c, c, indexing="ij")
    assert np.array_equal(holdout, (gx < 0) & (gy >= 0))


def test_houses_trees_poles_are_obstacles_cars_are_not(tiny_world, tiny_cfg):
    world = json.loads((tiny_world / "world.json").read_text())
    with np.load(tiny_world / "occupancy.npz") as z:
        occupied, c = z["occupied"], z["centres_m"]
    res = tiny_cfg.world.grid_res_m
    cell = lambda x, y: (int((x - c[0] + res / 2) // res), int((y - c[0] + res / 2) // res))  # noqa: E731
    alt, vm = tiny_cfg.world.flight_alt_m, tiny_cfg.world.vertical_margin_m
    for o in world["objects"]:
        p = o["pose"]
        if o["kind"] in ("tree", "pole", "house"):
            assert occupied[cell(p["x"], p["y"])], (o["kind"], o["id"])
        solids = world_solids([o])
        if o["kind"] in ("car", "fence", "hedge", "garage"):
            assert max(v[:, 2].max() for v, _ in solids) < alt - vm, o["kind"]
        if o["kind"] in ("tree", "pole", "house"):
            assert max(v[:, 2].max() for v, _ in solids) > alt + vm, o["kind"]

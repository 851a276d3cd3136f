import json

import numpy as np
import pytest

from cadence_bullet.cli import main
from cadence_bullet.data.paths import PathSet, make_paths
from cadence_bullet.data.planning import Planner
from cadence_bullet.world.motion import GridMotion


@pytest.fixture(scope="module")
def tiny_paths(tiny_world, tiny_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("paths") / "p"
    make_paths(tiny_world, out, tiny_cfg, seed=0)
    return out


def test_counts_levels_and_manifest(tiny_paths, tiny_cfg):
    m = json.loads((tiny_paths / "manifest.json").read_text())
    assert m["n_levels"] == 11 and len(m["actions"]) == 14
    for split, want in (("train", 300), ("val", 40), ("test", 40)):
        info = m["splits"][split]
        ps = PathSet.load(tiny_paths / info["file"])
        assert info["count"] == len(ps) == want
        assert np.bincount(ps.level, minlength=11).tolist() == info["per_level"]
        assert (ps.length == np.diff(ps.offsets)).all() and ps.length.min() >= 1
        # levels below their share are the ones the manifest names
        share = -(-want // 11)
        assert {lv for lv, c in enumerate(info["per_level"]) if c < share} <= set(info["levels_short"])


def test_paths_lie_in_their_regions_and_are_optimal(tiny_paths, tiny_world, tiny_cfg):
    with np.load(tiny_world / "occupancy.npz") as z:
        occ, holdout = z["occupied"], z["holdout"]
    motion = GridMotion(occ, 2.0, tiny_cfg.drone.move_magnitudes_m)
    planner = Planner(motion, 2.0, 4.0)
    for split in ("train", "val", "test"):
        ps = PathSet.load(tiny_paths / f"{split}.npz")
        region = holdout if split != "train" else ~holdout
        for i in range(0, len(ps), 7):
            ix, iy, h = (int(v) for v in ps.start[i])
            tx, ty = (int(v) for v in ps.target[i])
            assert region[ix, iy] and region[tx, ty]
            for a in ps.actions_of(i):
                ix, iy, h = motion.step(ix, iy, h, int(a))[:3]
                assert region[ix, iy]
            assert planner.in_goal(ix, iy, tx, ty)
            assert len(planner.astar(tuple(int(v) for v in ps.start[i]), (tx, ty))) == ps.length[i]


def test_val_and_test_are_disjoint(tiny_paths):
    key = lambda ps: {(*map(int, ps.start[i]), *map(int, ps.target[i])) for i in range(len(ps))}  # noqa: E731
    assert not key(PathSet.load(tiny_paths / "val.npz")) & key(PathSet.load(tiny_paths / "test.npz"))


def test_deterministic_under_a_seed(tiny_paths, tiny_world, tiny_cfg, tmp_path):
    make_paths(tiny_world, tmp_path / "again", tiny_cfg, seed=0)
    for f in ("train.npz", "val.npz", "test.npz", "manifest.json"):
        a, b = (tiny_paths / f).read_bytes(), (tmp_path / "again" / f).read_bytes()
        assert a == b or f == "manifest.json" and json.loads(a)["splits"] == json.loads(b)["splits"]
    make_paths(tiny_world, tmp_path / "other", tiny_cfg, seed=1)
    assert (tmp_path / "other" / "train.npz").read_bytes() != (tiny_paths / "train.npz").read_bytes()


def test_cli_paths_and_bad_world(tiny_world, tmp_path, capsys):
    assert main(["paths", "--preset", "tiny", "--world", str(tiny_world), "--out", str(tmp_path / "p")]) == 0
    assert "train paths" in capsys.readouterr().out
    assert main(["paths", "--preset", "tiny", "--world", str(tmp_path / "none")]) == 2
    assert "not a world folder" in capsys.readouterr().err

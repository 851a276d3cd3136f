"""Policies over several worlds, and tested on a world never trained on (tiny preset)."""

import json

import numpy as np
import pytest

from cadence_bullet import seeds
from cadence_bullet.data.paths import PathSet, make_paths
from cadence_bullet.nav.env import CadenceNavEnv
from cadence_bullet.nav.evaluate import GreedyPolicy, evaluate_policy


def _inputs(root, worlds):
    return [root / "caches" / w.name for w in worlds], [w / "paths" for w in worlds]


def _same_obs(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("mode", ["ground_truth", "adaptive"])
def test_an_env_of_two_worlds_trains_on_both_and_flies_each_episode_in_its_own(two_worlds, mode):
    """Training resets draw paths of both worlds; every episode sees, step by step, what the env of
    its own world alone shows for the same path and actions (observations, rewards, the planner)."""
    root, worlds, cfg = two_worlds
    caches, paths = _inputs(root, worlds)
    both = CadenceNavEnv(caches, paths, cfg, mode=mode, seed=3)
    alone = [CadenceNavEnv(c, p, cfg, mode=mode) for c, p in zip(caches, paths, strict=True)]
    assert [len(b) for b in both.by_level] == [sum(len(np.flatnonzero(a.paths["train"].level == lv)) for a in alone)
                                             for lv in range(cfg.paths.n_levels)]
    seen, rng = set(), np.random.default_rng(0)
    for _ in range(40):
        obs, _ = both.reset()
        e = both.episode
        seen.add(e.world)
        ref = alone[e.world]
        ref_obs, _ = ref.reset(options={"split": "train", "index": e.index})
        assert _same_obs(obs, ref_obs) and both.optimal_actions().tolist() == ref.optimal_actions().tolist()
        for a in rng.integers(both.action_space.n, size=4):
            got, want = both.step(int(a)), ref.step(int(a))
            assert _same_obs(got[0], want[0]) and got[1:4] == want[1:4]
            if got[2] or got[3]:
                break
    assert seen == {0, 1}


def test_evaluation_over_two_worlds_is_each_worlds_own_laid_end_to_end(two_worlds):
    """Every world's test paths in turn, each record naming its world; a subset is shared out by the
    worlds' sizes and spread over each world's levels."""
    root, worlds, cfg = two_worlds
    caches, paths = _inputs(root, worlds)
    both = CadenceNavEnv(caches, paths, cfg, mode="ground_truth")
    summary, records = evaluate_policy(GreedyPolicy(both), both, "test")
    per_world = []
    for c, p in zip(caches, paths, strict=True):
        env = CadenceNavEnv(c, p, cfg, mode="ground_truth")
        per_world.append(evaluate_policy(GreedyPolicy(env), env, "test"))
    assert records == per_world[0][1] + per_world[1][1]
    assert summary["success_per_world"] == {w.name: s["success_rate"] for w, (s, _) in zip(worlds, per_world,
                                                                                          strict=True)}
    assert [r["world"] for r in records] == [w.name for w, (_, rs) in zip(worlds, per_world, strict=True) for _ in rs]
    sub, sub_records = evaluate_policy(GreedyPolicy(both), both, "test", n_paths=9)
    assert sub["paths"] == len(sub_records) == 9 and {r["world"] for r in sub_records} == {w.name for w in worlds}


def test_the_warm_start_over_two_worlds_shares_its_paths_out_and_keeps_one_worlds_draws(two_worlds):
    """Demonstrations over two worlds are world 0's (with the run's seed, as one world alone draws
    them) then world 1's; an odd count gives world 0 the extra path."""
    from cadence_bullet.nav.warm_start import collect_demonstrations, per_world

    root, worlds, cfg = two_worlds
    caches, paths = _inputs(root, worlds)
    both = CadenceNavEnv(caches, paths, cfg, mode="adaptive")
    world_1_seed = seeds.derive(5, "warm-start world", 1)
    assert per_world(both, 7, seed=5) == [(0, 4, 5), (1, 3, world_1_seed)]
    demos = collect_demonstrations(both, 7, seed=5)
    first = collect_demonstrations(CadenceNavEnv(caches[0], paths[0], cfg, mode="adaptive"), 4, seed=5)
    second = collect_demonstrations(CadenceNavEnv(caches[1], paths[1], cfg, mode="adaptive"), 3, seed=world_1_seed)
    for k in ("depth", "vec"):
        assert np.array_equal(demos.obs[k], np.concatenate([first.obs[k], second.obs[k]]))
    assert np.array_equal(demos.expert, np.concatenate([first.expert, second.expert]))
    assert np.array_equal(demos.actions, np.concatenate([first.actions, second.actions]))


@pytest.mark.numerics
def test_a_policy_trained_on_two_worlds_records_both_and_is_tested_on_a_third(two_worlds, tmp_path, monkeypatch,
                                                                                capsys):
    """`cadence train --world A B`: the run folder lists both worlds' inputs, its test covers both
    hold-out quadrants and `cadence evaluate` reproduces it from the folder; `--world C` flies the
    policy on another world (here its whole-map path set), named in the output file."""
    from cadence_bullet.cli import main

    root, worlds, cfg = two_worlds
    monkeypatch.chdir(root)
    run = tmp_path / "run"
    names = [str(w.relative_to(root)) for w in worlds]
    assert main(["train", "--preset", "tiny", "--world", *names, "--mode", "adaptive", "--timesteps", "300",
                 "--out", str(run), "--quiet", "--threads", "1"]) == 0
    record = json.loads((run / "config.json").read_text())
    assert [c.rsplit("/", 1)[1] for c in record["cache"]] == ["tiny-7", "tiny-8"]
    assert [w["world"]["dir"].rsplit("/", 1)[1] for w in record["inputs"]["worlds"]] == ["tiny-7", "tiny-8"]
    own = json.loads((run / "test.json").read_text())
    assert set(own["summary"]["success_per_world"]) == {"tiny-7", "tiny-8"}
    assert main(["evaluate", "--run", str(run)]) == 0
    again = json.loads((run / "eval_test.json").read_text())
    assert again["paths"] == own["paths"]
    whole = worlds[1] / "paths-whole"
    assert main(["paths", "--preset", "tiny", "--world", names[1], "--whole-world"]) == 0
    assert main(["evaluate", "--run", str(run), "--world", names[1], "--paths", str(whole)]) == 0
    other = json.loads((run / "eval_test_on_tiny-8_paths-whole.json").read_text())
    env = CadenceNavEnv(root / "caches" / "tiny-8", whole, cfg, mode="adaptive")
    from cadence_bullet.nav.algorithms import load_policy

    direct, _ = evaluate_policy(load_policy(run / "best_model.zip", record["model_class"]), env, "test")
    assert other["summary"]["success_rate"] == direct["success_rate"] and other["summary"]["world"] == names[1]
    assert main(["train", "--resume", str(run), "--timesteps", "400", "--quiet", "--threads", "1"]) == 0


def test_a_bad_world_list_is_one_line_naming_the_missing_stage_and_its_command(two_worlds, tmp_path, monkeypatch,
                                                                                capsys):
    import shutil

    from cadence_bullet.cli import main

    shared, _, cfg = two_worlds
    root = tmp_path / "root"  # a copy: the cases below break folders the other tests share
    shutil.copytree(shared, root)
    worlds = [root / "worlds" / "tiny-7", root / "worlds" / "tiny-8"]
    monkeypatch.chdir(root)
    other = root / "worlds" / "quick-3"
    other.mkdir(exist_ok=True)
    (other / "world.json").write_text(json.dumps({"preset": "quick"}))
    no_cache = root / "worlds" / "tiny-9"
    no_cache.mkdir(exist_ok=True)
    (no_cache / "world.json").write_text(json.dumps({"preset": "tiny"}))
    cases = [
        (["--world", "worlds/tiny-7", "worlds/quick-3"], "ground_truth", "several presets"),
        (["--world", "worlds/tiny-7", "worlds/tiny-9"], "ground_truth", "cadence cache --world worlds/tiny-9"),
        (["--world", "worlds/tiny-7", "worlds/nowhere"], "ground_truth", "cadence world generate"),
        (["--world-seeds", "7,11"], "ground_truth", "worlds/tiny-11: no world.json"),  # the seeds' folders
        (["--world-seeds", "7,7"], "ground_truth", "nav.world_seeds must be distinct"),
        (["--world", "worlds/tiny-7", "--world-seeds", "7,8"], "ground_truth", "not both"),
        (["--world", "worlds/tiny-7", "worlds/tiny-8"], "adaptive", "cadence mde predict --cache caches/tiny-8"),
    ]
    manifest = root / "caches" / "tiny-8" / "manifest.json"
    kept = manifest.read_text()
    for worlds_given, mode, expected in cases:
        if mode == "adaptive":  # tiny-8's cache without its predictions
            m = json.loads(kept)
            m["predictions"], m["latest_predictions"] = {}, None
            manifest.write_text(json.dumps(m))
        capsys.readouterr()
        code = main(["train", "--preset", "tiny", *worlds_given, "--mode", mode, "--timesteps", "10",
                     "--out", str(tmp_path / "r"), "--quiet"])
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and expected in err, err
    manifest.write_text(kept)
    shutil.rmtree(worlds[1] / "paths")
    assert main(["train", "--preset", "tiny", "--world", "worlds/tiny-7", "worlds/tiny-8", "--mode",
                 "ground_truth", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert "cadence paths --world worlds/tiny-8" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # refused before anything was written


def test_whole_world_paths_cover_the_map_and_quadrant_requests_are_unchanged(tiny_world, tiny_cfg, tmp_path):
    """--whole-world samples every split over the whole map (val and test leave the hold-out
    quadrant); the request of a quadrant path set keeps no region key, so sets made before stay valid."""
    whole = make_paths(tiny_world, tmp_path / "whole", tiny_cfg, seed=0, region="whole")
    quads = make_paths(tiny_world, tmp_path / "quads", tiny_cfg, seed=0)
    assert whole["request"]["region"] == "whole" and "region" not in quads["request"]
    with np.load(tiny_world / "occupancy.npz") as z:
        holdout = z["holdout"]
    test = PathSet.load(tmp_path / "whole" / "test.npz")
    starts_out = [not holdout[ix, iy] for ix, iy, _ in test.start]
    assert any(starts_out) and not all(starts_out)

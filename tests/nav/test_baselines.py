"""The baselines beside every navigation result (nav.baselines, ``cadence baselines``)."""

import json

from cadence_bullet.config import apply_overrides
from cadence_bullet.nav.baselines import BASELINES, evaluate_baselines
from cadence_bullet.nav.env import CadenceNavEnv


def test_every_baseline_flies_every_test_path_and_the_oracle_reaches_them_all(nav_data):
    """A* on the whole map reaches every test path; the seen-map expert (true occupancy of what it
    has seen) and the planner on the perceived map (only the depth it perceived) nearly all of them
    on the tiny world; random flight far fewer. The env has the quick preset's map switches and
    teacher."""
    cache, paths, cfg = nav_data
    nav = {"map_in_obs": True, "map_plan_in_obs": True, "map_range_sensor": True, "mask_blocked_moves": True}
    env = CadenceNavEnv(cache, paths, apply_overrides(cfg, {"nav": nav, "warm_start": {"expert": "route"}}),
                        mode="ground_truth")
    out = evaluate_baselines(env, "test")
    assert set(out) == set(BASELINES)
    n = len(env.paths["test"])
    assert all(s["paths"] == n for s in out.values())
    assert out["astar"]["success_rate"] == 1.0
    assert out["seen_map"]["success_rate"] >= 0.9 and out["map_plan"]["success_rate"] >= 0.9
    assert out["random"]["success_rate"] <= out["map_plan"]["success_rate"] - 0.3
    # the oracle flies A*'s shortest paths: no baseline needs fewer steps on average
    assert all(out["astar"]["mean_steps"] <= s["mean_steps"] + 1e-9 for s in out.values())


def test_the_baselines_command_writes_a_new_file_and_refuses_an_existing_one(nav_data, tiny_world, tmp_path):
    from cadence_bullet.cli import main

    cache, paths, _ = nav_data
    out = tmp_path / "baselines.json"
    args = ["baselines", "--preset", "tiny", "--world", str(tiny_world), "--cache", str(cache),
            "--paths", str(paths), "--baselines", "random,astar", "--n-paths", "10", "--out", str(out)]
    assert main(args) == 0
    record = json.loads(out.read_text())
    assert set(record["baselines"]) == {"random", "astar"} and record["baselines"]["astar"]["success_rate"] == 1.0
    before = out.read_bytes()
    assert main(args) == 2 and out.read_bytes() == before  # never overwrites
    assert main([*args[:-2], "--baselines", "random,oracle", "--out", str(tmp_path / "other.json")]) == 2
    assert not (tmp_path / "other.json").exists()

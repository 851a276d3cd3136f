"""The report's numbers: the headline table (policies pooled over seeds, CADENCE against the largest
static pipeline) and the width map."""

import numpy as np
import pytest

from cadence_bullet.analysis.report import PAPER_HEADLINE, headline, headline_md, perceived_width_grid


def _run(mode: str, seed: int, success: float, acquisitions: float, latency_ms: float, energy_mj: float,
         static_rho: float = 1.0) -> dict:
    config = {"static_rho": static_rho, "preset": {"nav": {"rhos": [1.0, 0.5, 0.0]}}}
    summary = {"success_rate": success, "mean_acquisitions": acquisitions, "mean_latency_ms": latency_ms,
               "mean_energy_mJ": energy_mj}
    return {"name": f"{mode}-{static_rho:g}-s{seed}", "mode": mode, "config": config, "summary": summary}


def test_headline_pools_seeds_and_compares_with_the_largest_static_width():
    runs = [_run("static", 0, 0.40, 50, 500, 10_000), _run("static", 1, 0.30, 50, 500, 10_000),
            _run("static", 0, 0.20, 50, 100, 1_000, static_rho=0.5),
            _run("adaptive", 0, 0.45, 40, 200, 2_000), _run("adaptive", 1, 0.39, 44, 220, 3_000),
            _run("ground_truth", 0, 0.5, 50, 0, 0)]
    table = headline(runs)
    assert set(table) == {"static rho 1", "static rho 0.5", "adaptive 1/0.5/0", "ground-truth depth"}
    static, adaptive = table["static rho 1"], table["adaptive 1/0.5/0"]
    assert {k: v for k, v in static["success"].items() if k != "values"} == pytest.approx(
        {"mean": 0.35, "sd": 0.05, "seeds": 2})
    assert static["success"]["values"] == [0.40, 0.30]
    assert static["latency"]["mean"] == pytest.approx(10.0)  # 500 ms over 50 inferences
    assert static["power"]["mean"] == pytest.approx(20.0)  # 10,000 mJ over 500 ms
    assert adaptive["latency"]["mean"] == pytest.approx((5.0 + 5.0) / 2)
    assert adaptive["power"]["mean"] == pytest.approx((10.0 + 3000 / 220) / 2)
    change = adaptive["vs_largest_static"]  # against rho 1, not rho 0.5
    assert change["energy"] == pytest.approx(100 * (2_500 - 10_000) / 10_000)
    assert change["acquisitions"] == pytest.approx(-16.0)
    assert change["success"] == pytest.approx(100 * (0.42 - 0.35) / 0.35)
    assert change["success_points"] == pytest.approx(7.0)
    assert table["ground-truth depth"]["latency"]["mean"] == 0.0 and "vs_largest_static" not in static
    md = headline_md(table)
    assert "| adaptive 1/0.5/0 | -16.0 % |" in md and f"{PAPER_HEADLINE['energy']:+.1f} %" in md


def test_without_a_static_policy_there_is_nothing_to_compare_with():
    table = headline([_run("adaptive", 0, 0.45, 40, 200, 2_000)])
    assert "vs_largest_static" not in table["adaptive 1/0.5/0"]
    assert "against the largest static" not in headline_md(table)


def test_the_width_map_is_a_mean_per_cell_where_each_map_was_perceived():
    """4 cells of 10 m over [-20, 20): the first observation (at the start) is not a choice; each
    later one counts where its move ended; two in one cell average; moving left keeps only the
    moves towards -x."""
    path = {"trajectory": [(-15.0, -15.0), (5.0, -15.0), (6.0, -14.0), (-15.0, 15.0)],
            "rhos": [1.0, 0.25, 0.75, 0.5]}
    grid = perceived_width_grid([path], 4, 40.0)
    assert grid[2, 0] == 0.5  # (0.25 + 0.75) / 2, both perceived in the cell at x in [0, 10), y in [-20, -10)
    assert grid[0, 3] == 0.5 and np.isnan(grid[0, 0])  # the start's own width is not drawn
    assert np.isfinite(grid).sum() == 2
    left = perceived_width_grid([path], 4, 40.0, moving_left=True)
    assert left[0, 3] == 0.5 and np.isfinite(left).sum() == 1


def test_width_behaviour_pairs_each_width_with_the_move_it_came_with():
    """Action t comes with width rhos[t + 1]; moves 2.. are strafe right, strafe left, forward over
    the magnitudes; runs of one width are counted within each path."""
    from cadence_bullet.analysis.report import width_behaviour

    mags = [2.0, 8.0]  # actions: 0, 1 rotations; 2, 3 strafe right 2 / 8 m; 4, 5 left; 6, 7 forward
    paths = [{"actions": [7, 7, 0, 2], "rhos": [1.0, 0.5, 0.5, 0.0, 1.0], "avoided": [False, True, False, False]},
             {"actions": [3], "rhos": [1.0, 0.25], "avoided": [True]}]
    b = width_behaviour(paths, mags)
    assert b["magnitude"][8.0] == {"mean": pytest.approx((0.5 + 0.5 + 0.25) / 3), "sd": pytest.approx(np.std(
        [0.5, 0.5, 0.25])), "steps": 3}
    assert b["magnitude"][0.0]["mean"] == 0.0 and b["magnitude"][2.0]["mean"] == 1.0
    assert b["avoided"][True]["mean"] == pytest.approx(0.375) and b["avoided"][False]["steps"] == 3
    assert b["persistence"] == {1.0: [1], 0.5: [2], 0.25: [1], 0.0: [1]}


def test_path_union_adds_static_policies_by_width_and_greedily():
    from cadence_bullet.analysis.report import path_union_saturation

    def static(rho: float, solved: set, seed: int = 0) -> dict:
        paths = [{"world": "w", "path": i, "success": i in solved} for i in range(10)]
        return {"name": f"s{rho:g}", "mode": "static", "config": {"static_rho": rho, "seed": seed}, "paths": paths,
                "summary": {}}

    runs = [static(1.0, {0, 1, 2}), static(0.5, {0, 1}), static(0.25, {3, 4, 5, 6}), static(1.0, {9}, seed=1)]
    union = path_union_saturation(runs)
    assert list(union["seeds"]) == [0] and union["paths"] == 10  # seed 1 has one static policy only
    curves = union["seeds"][0]
    assert curves["descending"] == [("static rho 1", 3), ("static rho 0.5", 3), ("static rho 0.25", 7)]
    assert curves["greedy"] == [("static rho 0.25", 4), ("static rho 1", 7), ("static rho 0.5", 7)]
    assert path_union_saturation(runs[:1]) == {}


def test_static_networks_are_their_own_policies_and_the_largest_one_is_compared_with():
    from cadence_bullet.analysis.report import path_union_saturation

    slim = {"alpha": 64, "rhos": [1.0, 0.5, 0.25, 0.125]}
    runs = [{**_run("static", 0, 0.30, 50, 500, 9_000), "network": {"alpha": 64, "rhos": [1.0]}},
            {**_run("static", 0, 0.20, 50, 300, 4_000), "network": {"alpha": 32, "rhos": [1.0]}},
            {**_run("static", 0, 0.35, 50, 500, 9_000), "network": slim},
            {**_run("static", 0, 0.25, 50, 300, 4_000, static_rho=0.5), "network": slim},
            {**_run("adaptive", 0, 0.33, 40, 200, 2_000), "network": slim}]
    gt = _run("ground_truth", 0, 0.5, 50, 0, 0)
    table = headline([runs[4], runs[2], gt, runs[1], runs[3], runs[0]])  # the paper's order, whatever the runs'
    assert list(table) == ["ground-truth depth", "static network 64", "static network 32", "static rho 1",
                           "static rho 0.5", "adaptive 1/0.5/0"]
    table.pop("ground-truth depth")
    assert [table[n]["size"] for n in list(table)[:4]] == [64, 32, 64, 32]
    # at equal size the separately trained network is the paper's static pipeline, not the slimmable at rho 1
    change = table["adaptive 1/0.5/0"]["vs_largest_static"]
    assert change["against"] == "static network 64" and change["success_points"] == pytest.approx(3.0)
    for r, solved in zip(runs[:4], ({0}, {1}, {2}, {3}), strict=True):
        r["paths"] = [{"world": "w", "path": i, "success": i in solved} for i in range(5)]
    descending = path_union_saturation(runs)["seeds"][0]["descending"]
    assert [n for n, _ in descending] == ["static network 64", "static rho 1", "static network 32", "static rho 0.5"]


def test_each_claim_of_the_paper_gets_a_verdict_from_its_interval_over_seeds():
    """Three seeds a side: energy far apart (held), success 0.38 against 0.40 with a spread of 0.1
    (inconclusive: the interval spans zero), acquisitions higher by far (contradicted)."""
    from cadence_bullet.analysis.claims import claims_md, paper_claims

    runs = [_run("static", s, 0.40 + d, 50 + d, 500, 10_000 + 100 * s) for s, d in enumerate((-0.1, 0.0, 0.1))]
    runs += [_run("adaptive", s, 0.38 + d, 60 + d, 200, 2_000 + 100 * s) for s, d in enumerate((-0.1, 0.0, 0.1))]
    union = {"paths": 10, "seeds": {0: {"greedy": [("a", 4), ("b", 6)], "descending": []}},
             "random": {"observed_mean": 6.0, "null_mean": 6.6, "null_95": [6.0, 7.0]}}
    depth = {"slim-I": {"test": {"1": {"r2": 0.95, "abs_rel": 0.2}}},
             "slim-II": {"test": {"1": {"r2": 0.96, "abs_rel": 0.19}}},
             "static-64": {"test": {"1": {"r2": 0.94, "abs_rel": 0.21}}}}
    claims = {c["claim"].split(" (")[0]: c for c in paper_claims(headline(runs), union, depth, "jetson-orin-nano")}
    verdict = {k: c["verdict"] for k, c in claims.items()}
    energy = "CADENCE spends less depth-network energy per path than the largest static pipeline"
    # 2,100 against 10,100 mJ
    assert verdict[energy] == "held" and claims[energy]["here"].startswith("-79.2 % (95 % interval [")
    assert "priced, not measured: the jetson-orin-nano's table" in claims[energy]["here"]
    assert verdict["CADENCE navigates more accurately"] == "inconclusive"  # -2 points, seed sd 10 points
    assert verdict["CADENCE acquires fewer camera images per path"] == "contradicted"  # 60 against 50, sd 0.1
    assert verdict["static networks of different sizes solve different paths: their union solves more paths than "
                   "the same policies would solving paths at random"] == "inconclusive"  # 6.0 inside [6, 7]
    assert verdict["a wider width range"].startswith("contradicted")  # configuration II scored higher
    assert "policies solving as many paths at random: 6.6" in claims_md(list(claims.values()))
    one_seed = paper_claims(headline([runs[0], runs[3]]), {}, {})
    assert {c["verdict"] for c in one_seed if "energy" in c["claim"]} == {"inconclusive"}  # no spread: no interval
    no_static = paper_claims(headline(runs[3:]), {}, {})
    assert {c["verdict"] for c in no_static} == {"n/a"}


def test_the_path_union_is_judged_against_random_paths_of_the_same_counts():
    """Two policies that solve disjoint halves beat the null (random halves overlap by about a
    quarter); two that solve the same paths fall below it."""
    from cadence_bullet.analysis.report import path_union_saturation

    def static(rho: float, solved: set) -> dict:
        paths = [{"world": "w", "path": i, "success": i in solved} for i in range(40)]
        return {"name": f"s{rho:g}", "mode": "static", "config": {"static_rho": rho, "seed": 0}, "paths": paths,
                "summary": {}}

    disjoint = path_union_saturation([static(1.0, set(range(20))), static(0.5, set(range(20, 40)))])["random"]
    assert disjoint["observed_mean"] == 40 and disjoint["null_95"][1] < 40
    assert 28 <= disjoint["null_mean"] <= 32  # 40 * (1 - 1/4): half each, independent
    same = path_union_saturation([static(1.0, set(range(20))), static(0.5, set(range(20)))])["random"]
    assert same["observed_mean"] == 20 and same["null_95"][0] > 20

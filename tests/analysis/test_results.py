"""Results folders (cadence_bullet/analysis/results.py): what they keep, what they refuse."""

import json

import pytest

from cadence_bullet.analysis import results
from cadence_bullet.errors import DatasetError


@pytest.mark.parametrize("n", [1, 3, 4, 5, 1000])
def test_the_solved_paths_come_back_path_for_path(n):
    import numpy as np

    solved = list(np.random.default_rng(n).random(n) < 0.6)
    assert results._unbits(results._bits(solved), n) == solved
    assert len(results._bits(solved)) == -(-n // 4)  # four paths a hex digit


def _run(name, mode, seed, success, energy, paths):
    rho = 1.0 if mode == "static" else None
    return {"name": name, "label": mode, "mode": mode, "static_rho": rho,
            "network": {"alpha": 8, "rhos": [1.0]} if mode == "static" else None,
            "config": {"seed": seed, "static_rho": rho, "preset": {"name": "tiny", "nav": {"rhos": [1.0, 0.5]}}},
            "validation": [],
            "summary": {"success_rate": success, "success_per_level": {"0": success}, "mean_energy_mJ": energy,
                        "mean_acquisitions": 10.0, "mean_latency_ms": 70.0, "mean_steps": 12.0},
            "paths": paths, "timing": {"pretrain_s": 60.0, "rl_s": 120.0, "test_s": 6.0}}


def test_a_results_folder_gives_the_headline_its_run_folders_give(tmp_path):
    from cadence_bullet.analysis.report import headline, path_union_saturation

    paths = lambda ok: [{"world": "tiny-7", "path": i, "success": i % ok == 0} for i in range(9)]  # noqa: E731
    runs = [_run(f"{m}-s{s}", m, s, 0.5 + 0.1 * s, e, paths(2 + s)) for m, e in (("static", 40.0), ("adaptive", 9.0))
            for s in range(3)]
    runs += [_run("static-b-s0", "static", 0, 0.4, 20.0, paths(3))]
    runs[-1]["network"] = {"alpha": 4, "rhos": [1.0]}
    base = {"random": {"success_rate": 0.1, "success_per_level": {"0": 0.1}, "mean_energy_mJ": 40.0}}
    results.write_results(tmp_path, runs, base, command=["cadence", "report"], profile="jetson-orin-nano")
    tables = results.results_tables(tmp_path)
    assert tables["headline"] == headline(runs)
    assert tables["path_union"] == path_union_saturation(runs)
    record = json.loads((tmp_path / "policies" / "adaptive-s1.json").read_text())
    assert record["minutes"] == {"pretrain": 1.0, "rl": 2.0, "test": 0.1, "total": 3.1}
    assert "| adaptive-s1 | adaptive | 1 | 60.0 % |  | 60 | 9 | 3.1 |" in tables["md"]


def test_a_partial_test_set_and_a_foreign_file_are_refused(tmp_path):
    partial = _run("x-s0", "ground_truth", 0, 1.0, 0.0, [{"world": "w", "path": 3, "success": True}])
    with pytest.raises(DatasetError, match="a subset of the test paths of w"):
        results.write_results(tmp_path, [partial], {})
    (tmp_path / "study.json").write_text(json.dumps({"schema": 0}))
    with pytest.raises(DatasetError, match="not a results file of schema 1"):
        results.load_results(tmp_path)
    with pytest.raises(DatasetError, match="missing"):
        results.load_results(tmp_path / "nothing")


def test_cadence_report_rebuilds_the_tables_and_figures_from_a_results_folder(tmp_path, capsys):
    from cadence_bullet.cli import main

    paths = [{"world": "tiny-7", "path": i, "success": i < 5} for i in range(8)]
    runs = [_run(f"ground-truth-s{s}", "ground_truth", s, 0.625, 0.0, paths) for s in range(2)]
    results.write_results(tmp_path / "results", runs, {}, command=["cadence", "report"])
    assert main(["report", "--results", str(tmp_path / "results"), "--out", str(tmp_path / "report")]) == 0
    md = (tmp_path / "report" / "report.md").read_text()
    assert "| ground-truth-s1 | ground_truth | 1 | 62.5 % |" in md and md in capsys.readouterr().out
    assert {p.name for p in (tmp_path / "report").iterdir()} == {"report.md", "report.json", "success_energy.png",
                                                                  "success_per_level.png"}
    assert main(["report", "--results", str(tmp_path / "nothing"), "--out", str(tmp_path / "r2")]) == 2
    assert "nothing/study.json: missing" in capsys.readouterr().err and not (tmp_path / "r2").exists()

"""Benchmark records: what ``--record`` writes, what it refuses to replace, and the benchmarks page
written from them."""

import json

import pytest

from cadence_bullet.bench.__main__ import main as bench_main
from cadence_bullet.bench.records import TARGETS, read_records, record_path, write_record
from cadence_bullet.errors import DatasetError


def test_a_record_holds_its_result_and_what_ran_it(tmp_path):
    write_record(tmp_path, "world", {"generate_s_paper": 12.0, "load_s_quick": 0.5}, 13.04, ["python", "x"])
    rec = read_records(tmp_path)["world"]
    assert rec["result"] == {"generate_s_paper": 12.0, "load_s_quick": 0.5}
    assert rec["seconds"] == 13.0 and rec["command"] == ["python", "x"] and rec["cores"] >= 1
    assert {"commit", "dirty", "cpu", "torch_cpu_capability"} <= set(rec)
    write_record(tmp_path, "world", {"generate_s_paper": 11.0, "load_s_quick": 0.4}, 1.0, ["python", "x"])
    assert read_records(tmp_path)["world"]["result"]["generate_s_paper"] == 11.0  # its own record: replaced


def test_a_foreign_file_is_refused_before_the_benchmark_runs(tmp_path, capsys):
    (tmp_path / "world.json").write_text(json.dumps({"mine": 1}))
    with pytest.raises(DatasetError, match="not a record of the world benchmark"):
        record_path(tmp_path, "world")
    # the world benchmark would take seconds to generate two worlds: the refusal comes first
    assert bench_main(["world", "--record", str(tmp_path)]) == 2
    assert "not replaced" in capsys.readouterr().err
    assert json.loads((tmp_path / "world.json").read_text()) == {"mine": 1}


def test_a_record_folder_that_cannot_be_made_is_one_error_line(tmp_path, capsys):
    (tmp_path / "file").write_text("not a folder")
    assert bench_main(["world", "--record", str(tmp_path / "file")]) == 2  # refused before the benchmark runs
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and "file" in err


def test_targets_judge_their_direction():
    paper_world = next(t for t in TARGETS if t.bench == "world" and "generated" in t.what)
    assert paper_world.met({"generate_s_paper": 59.0}) and not paper_world.met({"generate_s_paper": 61.0})
    assert paper_world.ratio({"generate_s_paper": 30.0}) == pytest.approx(2.0)
    lookups = next(t for t in TARGETS if t.what == "observation lookups")
    assert lookups.met({"lookups_per_s": 60_000}) and not lookups.met({"lookups_per_s": 40_000})


def test_the_page_shows_a_missed_target_and_an_unrecorded_one(tmp_path, monkeypatch):
    import cadence_bullet.docs as docs

    write_record(tmp_path, "world", {"generate_s_paper": 90.0, "load_s_quick": 0.5, "nested": {"a": 1}}, 91.0,
                 ["python", "-m", "cadence_bullet.bench", "world"])
    monkeypatch.setattr(docs, "REPO", tmp_path.parent)
    monkeypatch.setattr(docs, "BENCH", tmp_path.name)
    page = docs.benchmarks()
    assert "| world | paper world generated | <= 60 s | 90 | 0.67x | **no** |" in page
    assert "| world | quick world loaded into PyBullet | <= 5 s | 0.5 | 10.00x | yes |" in page
    assert "| render | RGB + depth views at 256x144, one process | >= 60 views/s | not recorded | | |" in page
    assert "| `nested[a]` | 1 |" in page

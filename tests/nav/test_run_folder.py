"""A finished run's folder, read once for every reader (report, replay, experiment, benchmarks)."""

import json

import pytest

from cadence_bullet.errors import DatasetError
from cadence_bullet.nav.run import read_run


def test_a_finished_run_reads_as_one_record(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"mode": "adaptive", "static_rho": 1.0}))
    (tmp_path / "test.json").write_text(json.dumps({"summary": {"success_rate": 0.5}, "paths": [{"path": 0}]}))
    r = read_run(tmp_path)
    assert (r.config["mode"], r.summary, r.paths, r.validation, r.timing) == \
        ("adaptive", {"success_rate": 0.5}, [{"path": 0}], [], {})
    (tmp_path / "timing.json").write_text(json.dumps({"rl_s": 3.0}))
    (tmp_path / "validation.json").write_text(json.dumps([{"timesteps": 10, "success_rate": 0.4}]))
    r = read_run(tmp_path)
    assert r.timing == {"rl_s": 3.0} and r.validation[0]["timesteps"] == 10


def test_an_unfinished_or_broken_run_is_named(tmp_path):
    with pytest.raises(DatasetError, match="config.json: missing .not a training run folder"):
        read_run(tmp_path)
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(DatasetError, match="test.json: missing .train the policy to the end first"):
        read_run(tmp_path)
    (tmp_path / "test.json").write_text("{not json")
    with pytest.raises(DatasetError, match="test.json: not valid JSON"):
        read_run(tmp_path)

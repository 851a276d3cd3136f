"""A missing or older input is an error naming it, never a default; derived files name their inputs."""

from __future__ import annotations

import json
import shutil

import pytest

from cadence_bullet.errors import DatasetError
from cadence_bullet.fsutil import sha256_file


def test_a_run_whose_cache_manifest_is_gone_is_an_error_not_network_size_one(tmp_path):
    """Grouped under a default size the run would pool with another policy and move the largest
    static pipeline, and with it every headline percentage."""
    from cadence_bullet.analysis.report import _network

    cache = tmp_path / "cache"
    cache.mkdir()
    config = {"inputs": {"predictions": "0123456789abcdef"}, "cache": [str(cache)]}
    with pytest.raises(DatasetError, match=r"cache/manifest.json: missing"):
        _network(config)
    (cache / "manifest.json").write_text(json.dumps({"predictions": {}}))
    with pytest.raises(DatasetError, match="records no predictions 0123456789ab"):
        _network(config)
    (cache / "manifest.json").write_text(json.dumps({"predictions": {"0123456789abcdef": {"alpha": 32}}}))
    assert _network(config) == {"alpha": 32}
    assert _network({"inputs": {}, "cache": str(cache)}) is None  # ground truth: no network


def test_a_cache_predicted_without_priced_sizes_is_refused_with_the_command_that_re_predicts(stages, tmp_path):
    """Priced at alpha x rho it would disagree with the live backend on the energy of one policy."""
    from cadence_bullet.config import get_preset
    from cadence_bullet.nav.env import CadenceNavEnv
    from cadence_bullet.perception.predict import predict_into_cache

    cache = tmp_path / "cache"
    shutil.copytree(stages["root"] / "cache", cache)
    predict_into_cache(cache, stages["root"] / "model", progress=False)
    manifest = json.loads((cache / "manifest.json").read_text())
    for info in manifest["predictions"].values():
        del info["priced_size"]
    (cache / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match=r"record no priced sizes .* cadence mde predict --model .*model --cache"):
        CadenceNavEnv(cache, stages["root"] / "paths", get_preset("tiny"), mode="adaptive")


def test_metrics_name_the_weights_and_the_data_set_they_scored(stages, tmp_path):
    from cadence_bullet.perception.train import evaluate_model

    model = tmp_path / "model"
    shutil.copytree(stages["root"] / "model", model)
    metrics = evaluate_model(model)
    assert metrics["inputs"] == {"weights_sha256": sha256_file(model / "best.safetensors"),
                                 "dataset_manifest_sha256": sha256_file(stages["root"] / "ds" / "manifest.json")}
    assert json.loads((model / "metrics.json").read_text())["inputs"] == metrics["inputs"]

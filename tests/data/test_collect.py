"""RGB-D collection: determinism across workers, resume after SIGKILL, splits, loader, bad input."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cadence_bullet.cli import main
from cadence_bullet.config import apply_overrides, get_preset
from cadence_bullet.data.collect import collect_rgbd
from cadence_bullet.data.dataset import RGBDDataset
from cadence_bullet.errors import DatasetError

from ..conftest import REPO


def _cfg(**collect):
    return apply_overrides(get_preset("tiny"), {"collect": collect})


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny_dataset(tiny_world, tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "tiny"
    collect_rgbd(tiny_world, out, _cfg(n_samples=40, shard_size=16), seed=3, progress=False)
    return out


def test_manifest_shards_and_preview(tiny_dataset):
    m = json.loads((tiny_dataset / "manifest.json").read_text())
    assert m["n_samples"] == 40 and m["n_shards"] == 3 and [s["count"] for s in m["shards"]] == [16, 16, 8]
    assert m["splits"]["counts"] == {"train": 16, "val": 4, "test": 20}  # the paper's 40 / 10 / 50
    assert m["depth"] == {"dtype": "uint16", "unit": "cm", "kind": "perspective", "min_m": 1.0, "max_m": 255.0}
    rgb = np.load(tiny_dataset / m["shards"][0]["files"]["rgb"])
    depth = np.load(tiny_dataset / m["shards"][0]["files"]["depth"])
    pose = np.load(tiny_dataset / m["shards"][0]["files"]["pose"])
    assert rgb.shape == (16, 36, 64, 3) and rgb.dtype == np.uint8
    assert depth.dtype == np.uint16 and 100 <= depth.min() and depth.max() <= 25500
    assert pose.shape == (16, 5) and (np.abs(pose[:, :2]) < 24).all()
    assert (tiny_dataset / "preview.png").stat().st_size > 1000


def test_output_is_identical_whatever_the_number_of_workers(tiny_world, tiny_dataset, tmp_path):
    out = tmp_path / "w2"
    collect_rgbd(tiny_world, out, _cfg(n_samples=40, shard_size=16, workers=2), seed=3, progress=False)
    assert _files(out) == _files(tiny_dataset)


def test_rerun_verifies_and_redoes_only_corrupt_shards(tiny_world, tiny_dataset, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(tiny_dataset, out)
    summary = collect_rgbd(tiny_world, out, _cfg(n_samples=40, shard_size=16), seed=3, progress=False)
    assert summary["rendered"] == 0
    (out / "shards" / "shard_00001.depth.npy").write_bytes(b"garbage")
    summary = collect_rgbd(tiny_world, out, _cfg(n_samples=40, shard_size=16), seed=3, progress=False)
    assert summary["rendered"] == 16
    assert _files(out) == _files(tiny_dataset)


def test_other_settings_over_an_existing_dataset_are_refused(tiny_world, tiny_dataset):
    with pytest.raises(DatasetError, match="other settings .*seed"):
        collect_rgbd(tiny_world, tiny_dataset, _cfg(n_samples=40, shard_size=16), seed=4, progress=False)


def test_quadrant_split_holds_out_the_top_left(tiny_world, tmp_path):
    out = tmp_path / "q"
    collect_rgbd(tiny_world, out, _cfg(n_samples=40, shard_size=40, split_mode="quadrant"), seed=3, progress=False)
    split = np.load(out / "split.npy")
    pose = np.load(out / "shards" / "shard_00000.pose.npy")
    hold = (pose[:, 0] < 0) & (pose[:, 1] >= 0)
    assert (split[~hold] == 0).all() and set(split[hold]) == {1, 2}


def test_dataset_loader(tiny_dataset):
    train, test = RGBDDataset(tiny_dataset, "train"), RGBDDataset(tiny_dataset, "test")
    assert len(train) == 16 and len(test) == 20 and len(RGBDDataset(tiny_dataset, "all")) == 40
    item = train[3]
    assert item["rgb"].shape == (3, 36, 64) and str(item["rgb"].dtype) == "torch.uint8"
    assert item["depth"].shape == (1, 36, 64) and 1.0 <= float(item["depth"].min())
    assert float(item["depth"].max()) <= 255.0
    split = np.load(tiny_dataset / "split.npy")
    assert all(split[train[k]["index"]] == 0 for k in range(len(train)))
    with pytest.raises(DatasetError, match="split 'dev'"):
        RGBDDataset(tiny_dataset, "dev")
    with pytest.raises(DatasetError, match="manifest.json: missing"):
        RGBDDataset(tiny_dataset / "nope")


def test_missing_world_is_one_error_line(tmp_path, capsys):
    assert main(["collect", "--preset", "tiny", "--world", str(tmp_path / "nowhere"), "--out",
                 str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a world folder" in err[0]


_KILL_IN_SHARD = """
import os, signal, sys
from cadence_bullet.data import shards
real, writes = shards.atomic_write_bytes, [0]
def atomic_write_bytes(path, data):  # SIGKILL after the fourth shard's first array: half a shard on disk
    real(path, data)
    writes[0] += 1
    if writes[0] == 3 * 3 + 1:  # three arrays a shard (rgb, depth, pose; its JSON sidecar goes by fsutil)
        os.kill(os.getpid(), signal.SIGKILL)
shards.atomic_write_bytes = atomic_write_bytes
from cadence_bullet.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_resume_after_sigkill_gives_the_same_files(tiny_world, tmp_path):
    """Killed in the middle of a shard (its first array written, not its sidecar), the rerun
    rewrites that shard and ends with the files of an uninterrupted run, byte for byte."""
    args = ["collect", "--preset", "tiny", "--world", str(tiny_world), "--n", "160", "--seed", "5", "--workers", "1",
            "--quiet"]
    ref, out = tmp_path / "ref", tmp_path / "killed"
    assert main([*args, "--out", str(ref)]) == 0
    proc = subprocess.run([sys.executable, "-c", _KILL_IN_SHARD, *args, "--out", str(out)], capture_output=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert len(list((out / "shards").glob("*.json"))) == 3  # three whole shards, the fourth half-written
    assert (out / "shards" / "shard_00003.rgb.npy").exists() and not (out / "manifest.json").exists()
    assert main([*args, "--out", str(out)]) == 0
    assert _files(out) == _files(ref)


def test_killing_the_collector_leaves_its_workers_quiet(tiny_world, tmp_path):
    """SIGKILL of the main process: its render workers exit at once without a traceback."""
    proc = subprocess.Popen([sys.executable, str(REPO / "scripts" / "collect_rgbd.py"), "--preset", "tiny",
                             "--world", str(tiny_world), "--n", "960", "--workers", "2", "--seed", "5", "--quiet",
                             "--out", str(tmp_path / "killed")], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline and len(list((tmp_path / "killed" / "shards").glob("*.json"))) < 2:
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    err = proc.stderr.read().decode()  # EOF once every worker holding the pipe has exited
    assert "Traceback" not in err and "Error" not in err, err

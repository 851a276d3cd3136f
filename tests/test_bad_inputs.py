"""Bad input, table-driven: every case exits 2 with exactly one ``error:`` line that names the file
or flag and the problem, no traceback, and what was already written stays as it was."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from cadence_bullet.cli import main
from cadence_bullet.fsutil import atomic_write_npz, sha256_file


def _copy_world(stages, tmp_path) -> Path:
    dst = tmp_path / "tiny-7"
    shutil.copytree(stages["world"], dst, ignore=shutil.ignore_patterns("moves"))
    return dst


def _garbage_occupancy(s, tmp):
    w = _copy_world(s, tmp)
    (w / "occupancy.npz").write_bytes(b"\x00garbage" * 100)
    return ["paths", "--preset", "tiny", "--world", w, "--out", tmp / "p"], "occupancy.npz: unreadable"


def _occupancy_without_layer(s, tmp):
    w = _copy_world(s, tmp)
    with np.load(w / "occupancy.npz") as z:
        grids = {k: z[k] for k in z.files if k != "occupied"}
    atomic_write_npz(w / "occupancy.npz", grids)
    return ["paths", "--preset", "tiny", "--world", w, "--out", tmp / "p"], "layer 'occupied' is missing"


def _occupancy_of_another_size(s, tmp):
    w = _copy_world(s, tmp)
    with np.load(w / "occupancy.npz") as z:
        grids = {k: (z[k][:10, :10] if z[k].ndim == 2 else z[k]) for k in z.files}
    atomic_write_npz(w / "occupancy.npz", grids)
    return ["paths", "--preset", "tiny", "--world", w, "--out", s["root"] / "paths"], "expected (24, 24)"


def _negative_seed(s, tmp):
    return ["paths", "--preset", "tiny", "--world", s["world"], "--seed", "-1", "--out", tmp / "p"], \
        "argument --seed: expected an integer >= 0"


def _yaml(tmp, text):
    (tmp / "over.yaml").write_text(text)
    return tmp / "over.yaml"


def _infinite_goal_radius(s, tmp):
    return ["paths", "--preset", "tiny", "--config", _yaml(tmp, "paths: {goal_radius_m: .inf}\n"), "--world",
            s["world"], "--out", tmp / "p"], "paths.goal_radius_m: expected a finite number"


def _infinite_max_range(s, tmp):
    return ["collect", "--preset", "tiny", "--config", _yaml(tmp, "camera: {max_range_m: .inf}\n"), "--world",
            s["world"], "--n", "4", "--out", tmp / "d", "--quiet"], "camera.max_range_m: expected a finite number"


def _copy_dataset(s, tmp) -> Path:
    dst = tmp / "ds"
    shutil.copytree(s["root"] / "ds", dst)
    return dst


def _overwritten_shard(s, tmp):
    ds = _copy_dataset(s, tmp)
    f = sorted((ds / "shards").glob("*.rgb.npy"))[1]
    data = bytearray(f.read_bytes())
    data[-500:-400] = bytes(100)
    f.write_bytes(bytes(data))
    return ["mde", "train", "--preset", "tiny", "--dataset", ds, "--out", tmp / "m", "--quiet"], \
        f"{f.name}: does not match its checksum"


def _truncated_shard(s, tmp):
    ds = _copy_dataset(s, tmp)
    f = sorted((ds / "shards").glob("*.depth.npy"))[0]
    f.write_bytes(f.read_bytes()[:-1000])
    return ["mde", "train", "--preset", "tiny", "--dataset", ds, "--out", tmp / "m", "--quiet"], \
        f"{f.name}: does not match its checksum"


def _truncated_weights(s, tmp):
    m = tmp / "model"
    shutil.copytree(s["root"] / "model", m)
    w = m / "best.safetensors"
    w.write_bytes(w.read_bytes()[: w.stat().st_size // 2])
    return ["mde", "eval", "--model", m, "--dataset", s["root"] / "ds"], "best.safetensors: unreadable"


def _rho_divided_by_zero(s, tmp):
    return ["train", "--preset", "tiny", "--world", s["world"], "--cache", s["root"] / "cache", "--paths",
            s["root"] / "paths", "--rhos", "1,1/0", "--out", tmp / "run", "--quiet"], \
        "argument --rhos: expected comma-separated numbers"


def _paths_of_another_world(s, tmp):
    return ["train", "--preset", "tiny", "--world", s["world"], "--cache", s["root"] / "cache", "--paths",
            s["other"] / "paths-17", "--mode", "ground_truth", "--out", tmp / "run", "--quiet"], \
        "planned on another world (preset tiny, seed 17)"


def _missing_paths(s, tmp):
    return ["train", "--preset", "tiny", "--world", s["world"], "--cache", s["root"] / "cache", "--paths",
            tmp / "MISSING", "--mode", "ground_truth", "--out", tmp / "run", "--quiet"], \
        "MISSING/manifest.json: missing"


CASES = [_garbage_occupancy, _occupancy_without_layer, _occupancy_of_another_size, _negative_seed,
         _infinite_goal_radius, _infinite_max_range, _overwritten_shard, _truncated_shard, _truncated_weights,
         _rho_divided_by_zero, _paths_of_another_world, _missing_paths]


@pytest.mark.parametrize("case", CASES, ids=[c.__name__.lstrip("_") for c in CASES])
def test_bad_input_gets_one_error_line(stages, tmp_path, capsys, case):
    argv, expected = case(stages, tmp_path)
    shared = [stages["root"], stages["world"]]  # this module's artefacts and the session's tiny world
    before = {f: sha256_file(f) for d in shared for f in sorted(d.rglob("*")) if f.is_file()}
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:  # argparse's own exit for a flag it cannot parse
        rc = e.code
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert rc == 2 and "Traceback" not in err, err
    assert len(lines) == 1 and expected in lines[0], err
    after = {f: sha256_file(f) for d in shared for f in sorted(d.rglob("*")) if f.is_file()}
    # nothing already written was touched (the path set the bad grid aimed at included); nothing new
    # but the world's move tables, which any stage may add on first use
    assert {f: after.get(f) for f in before} == before
    assert all(f.relative_to(stages["world"]).parts[0] == "moves" for f in set(after) - set(before))


def test_help_lists_the_stages_in_pipeline_order_with_an_example_each(capsys):
    from cadence_bullet.cli import EXAMPLES, PIPELINE, build_parser

    parser = build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    listed = capsys.readouterr().out
    positions = [listed.index(f"\n    {stage} ") for stage in PIPELINE]
    assert positions == sorted(positions)  # world, collect, cache, ... experiment
    for command, example in EXAMPLES.items():
        with pytest.raises(SystemExit):
            parser.parse_args([*command.split(), "--help"])
        assert capsys.readouterr().out.rstrip().endswith(f"example: {example}"), command
        assert example.split()[1:1 + len(command.split())] == command.split()  # it shows its own command
        parser.parse_args(example.split()[1:])  # and parses (argparse exits on a flag it lacks)


@pytest.mark.parametrize("argv,line", [(["trian"], "cadence: unknown command 'trian'; did you mean 'train'?"),
                                       (["mde", "prdict"], "cadence mde: unknown command 'prdict'; did you mean "
                                                           "'predict'?"),
                                       (["xyzzy"], "cadence: unknown command 'xyzzy' (one of world, collect,")])
def test_an_unknown_command_suggests_the_nearest(capsys, argv, line):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {line}")

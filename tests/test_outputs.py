"""No stage touches a file it did not write; one writer per output; a killed writer's temp files go.

Table-driven over every writing stage: an output folder holding a user's files is refused with one
line naming one of them, exit 2, and every file in it survives byte for byte."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cadence_bullet.cli import main
from cadence_bullet.fsutil import sha256_file


def _tree(folder: Path) -> dict[str, str]:
    return {f.relative_to(folder).as_posix(): sha256_file(f) for f in sorted(folder.rglob("*")) if f.is_file()}


def _with_foreign_files(folder: Path) -> Path:
    (folder / "important").mkdir(parents=True, exist_ok=True)
    (folder / "notes.md").write_text("my notes\n")
    (folder / "important" / "thesis.txt").write_bytes(b"chapter 1\x00\xff")
    return folder


CASES = {  # stage -> (argv given the output folder OUT, the folder)
    "world generate": lambda s, out: ["world", "generate", "--preset", "tiny", "--seed", "7", "--out", out],
    "world generate --force": lambda s, out: ["world", "generate", "--preset", "tiny", "--seed", "7", "--out", out,
                                              "--force"],
    "collect": lambda s, out: ["collect", "--preset", "tiny", "--world", s["world"], "--n", "4", "--out", out,
                               "--quiet"],
    "cache": lambda s, out: ["cache", "--preset", "tiny", "--world", s["world"], "--out", out, "--quiet"],
    "paths": lambda s, out: ["paths", "--preset", "tiny", "--world", s["world"], "--out", out],
    "mde train": lambda s, out: ["mde", "train", "--preset", "tiny", "--dataset", s["root"] / "ds", "--out", out,
                                 "--epochs", "1", "--quiet"],
    "mde experiments": lambda s, out: ["mde", "experiments", "--preset", "tiny", "--dataset", s["root"] / "ds",
                                       "--out", out, "--epochs-each", "1"],
    "train": lambda s, out: ["train", "--preset", "tiny", "--world", s["world"], "--cache", s["root"] / "cache",
                             "--paths", s["root"] / "paths", "--mode", "ground_truth", "--out", out, "--quiet"],
    "evaluate": lambda s, out: ["evaluate", "--run", out],  # a run folder is refused before it is read
    "report": lambda s, out: ["report", "--runs", s["root"] / "no-run", "--out", out],
    "experiment": lambda s, out: ["experiment", "--preset", "tiny", "--out", out],
}


def _copy(s, tmp, name: str) -> Path:
    dst = tmp / name
    shutil.copytree(s["root"] / name, dst)
    return dst


IN_PLACE = {  # stages that write into an input folder: (argv given a copy of that folder)
    "mde eval": ("model", lambda s, d: ["mde", "eval", "--model", d]),
    "mde predict": ("cache", lambda s, d: ["mde", "predict", "--cache", d, "--model", s["root"] / "model", "--quiet"]),
}


def _refused(argv, capsys) -> tuple[int, list[str], str]:
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err
    return rc, [ln for ln in err.splitlines() if "error:" in ln], err


@pytest.mark.parametrize("stage", list(CASES) + list(IN_PLACE))
def test_a_folder_of_foreign_files_is_refused_and_survives_byte_for_byte(stages, tmp_path, capsys, stage):
    if stage in CASES:
        out = _with_foreign_files(tmp_path / "out")
        argv = CASES[stage](stages, out)
    else:
        name, make = IN_PLACE[stage]
        out = _with_foreign_files(_copy(stages, tmp_path, name))
        argv = make(stages, out)
    before = _tree(out)
    rc, lines, err = _refused(argv, capsys)
    assert rc == 2 and "Traceback" not in err, err
    assert len(lines) == 1 and "notes.md, which cadence" in lines[0] and "did not write" in lines[0], err
    assert _tree(out) == before  # nothing changed, nothing added
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no lock file left beside it


def test_force_replaces_only_a_world_folder(stages, tmp_path, capsys):
    """--force on a world that is not of these inputs replaces it; on a folder that is not a world
    (no world.json) it is refused like any other."""
    world = tmp_path / "w"
    shutil.copytree(stages["other"] / "tiny-17", world)
    assert main(["world", "generate", "--preset", "tiny", "--seed", "7", "--out", str(world), "--force"]) == 0
    assert '"seed": 7' in (world / "world.json").read_text()
    rc, lines, _ = _refused(["world", "generate", "--preset", "tiny", "--seed", "7", "--out",
                             _with_foreign_files(tmp_path / "mine"), "--force"], capsys)
    assert rc == 2 and "--force replaces only a world folder (it has no world.json)" in lines[0]


def test_an_output_that_is_a_file_is_refused(stages, tmp_path, capsys):
    f = tmp_path / "paths"
    f.write_text("a file of mine\n")
    rc, lines, _ = _refused(["paths", "--preset", "tiny", "--world", stages["world"], "--out", f], capsys)
    assert rc == 2 and len(lines) == 1 and "is a file" in lines[0] and f.read_text() == "a file of mine\n"


_HOLD = """
import sys, time
from cadence_bullet.outputs import owned_output
with owned_output(sys.argv[1], "paths"):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_second_writer_is_refused_with_the_holders_pid(stages, tmp_path, capsys):
    out = tmp_path / "p"
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        rc, lines, _ = _refused(["paths", "--preset", "tiny", "--world", stages["world"], "--out", out], capsys)
        assert rc == 2 and len(lines) == 1 and f"in use by process {holder.pid}" in lines[0], lines
        assert not (out / "manifest.json").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder was killed: the kernel dropped its lock, so the next writer goes ahead
    assert main(["paths", "--preset", "tiny", "--world", str(stages["world"]), "--out", str(out)]) == 0


def test_two_writers_started_together_do_not_interleave(stages, tmp_path):
    """Two `cadence paths` on one folder at once: each either writes the whole set or is refused
    with the lock's line; at least one writes, and the set verifies."""
    from cadence_bullet.data.paths import load_path_sets

    out = tmp_path / "p"
    cmd = [sys.executable, "-m", "cadence_bullet.cli", "paths", "--preset", "tiny", "--world", str(stages["world"]),
           "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    assert all(rc == 0 or (rc == 2 and "in use by process" in err) for rc, err in results), results
    assert any(rc == 0 for rc, _ in results)
    _, sets = load_path_sets(out)
    assert all(len(s) > 0 for s in sets.values())
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # the lock went with its holder


def test_a_killed_writers_temp_files_are_cleared_by_the_next_run(stages, tmp_path):
    """A cache killed three times mid-write, rerun to completion, leaves no temp file anywhere."""
    out = tmp_path / "cache"
    shutil.copytree(stages["root"] / "cache", out)
    for k in range(3):  # what three kills between mkstemp and rename leave
        (out / f".cache.json.abcd{k:04d}.tmp").write_bytes(b"half")
        (out / "chunks" / f".chunk_0000.depth.npy.wxyz{k:04d}.tmp").write_bytes(b"half")
    assert main(["cache", "--preset", "tiny", "--world", str(stages["world"]), "--out", str(out), "--quiet"]) == 0
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    assert _tree(out) == _tree(stages["root"] / "cache")


def test_a_lock_is_reentrant_within_a_process_and_removed_on_release(tmp_path):
    from cadence_bullet.outputs import lock_path, output_lock

    out = tmp_path / "run"
    with output_lock(out):
        with output_lock(out):  # a run writing its own evaluation
            assert lock_path(out).read_text().strip() == str(os.getpid())
        assert lock_path(out).exists()
    assert not lock_path(out).exists()


def _full_disk_at(monkeypatch, name: str) -> None:
    """Every rename into a file called ``name`` fails as a full disk does (the data was written
    to the temp file; the rename is where an atomic write is committed)."""
    real = os.replace

    def replace(src, dst, *a, **k):
        if Path(dst).name == name:
            raise OSError(28, "No space left on device")
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)


@pytest.mark.parametrize("stage,failing", [("collect", "shard_00001.rgb.npy"), ("cache", "chunk_00001.depth.npy")])
def test_a_failing_write_leaves_what_was_written_whole_and_says_so_in_one_line(stages, tmp_path, capsys, monkeypatch,
                                                                                stage, failing):
    out = tmp_path / "out"
    argv = {"collect": ["collect", "--preset", "tiny", "--world", stages["world"], "--n", "24", "--workers", "1",
                        "--out", out, "--quiet"],
            "cache": ["cache", "--preset", "tiny", "--world", stages["world"], "--workers", "1", "--out", out,
                      "--quiet"]}[stage]
    argv = [str(a) for a in argv]
    _full_disk_at(monkeypatch, failing)
    rc, lines, err = _refused(argv, capsys)
    assert rc == 2 and "Traceback" not in err and len(lines) == 1, err
    assert f"{failing}: No space left on device" in lines[0]
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")] and not (out / "manifest.json").exists()
    written = _tree(out)
    monkeypatch.undo()
    assert main(argv) == 0  # the rerun resumes: what was whole is kept, the rest written
    after = _tree(out)
    assert all(after[k] == v for k, v in written.items() if "/" in k)  # the shards and chunks written before


def test_a_failing_report_write_keeps_the_previous_page(tmp_path, monkeypatch):
    from cadence_bullet.analysis.claims import study_page

    study_page(tmp_path, "study", "set-up", [], {})
    before = _tree(tmp_path)
    _full_disk_at(monkeypatch, "index.html")
    with pytest.raises(OSError, match="index.html"):
        study_page(tmp_path, "study 2", "another set-up", [], {})
    after = _tree(tmp_path)
    assert after["index.html"] == before["index.html"] and not [k for k in after if k.endswith(".tmp")]


@pytest.mark.parametrize("existing", ["local.json", "local.md"])
def test_the_energy_benchmark_replaces_only_its_own_profile(tmp_path, capsys, existing):
    mine = tmp_path / existing
    mine.write_text('{"my": "numbers"}\n')
    argv = ["mde", "bench", "--alpha", "16", "--rhos", "1", "--images", "1", "--height", "36", "--width", "64",
            "--warmup", "0", "--repeats", "1", "--out", tmp_path / "local.json"]
    rc, lines, _ = _refused(argv, capsys)
    assert rc == 2 and len(lines) == 1 and f"{existing}: exists and cadence mde bench did not write it" in lines[0]
    assert mine.read_text() == '{"my": "numbers"}\n' and sorted(p.name for p in tmp_path.iterdir()) == [existing]
    if existing == "local.md":
        return
    mine.unlink()
    assert main([str(a) for a in argv]) == 0  # its own profile: measured again in place
    assert main([str(a) for a in argv]) == 0

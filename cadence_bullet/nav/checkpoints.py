"""The saved models of a run folder, written whole and loaded only when they match their checksums.

A run folder is code: SB3's zips and the replay buffer's pickle run code when they are loaded, so
every one of them is checked against the checksum the run recorded when it wrote it, and a
mismatch (a file changed, replaced or truncated since) is refused with one line.

- ``best_model.zip`` and ``pretrained.zip`` are written atomically; ``files.json`` records their
  checksums (during a replacement both the old and the new one, so a kill at any point leaves a
  file that matches).
- The resume point is one unit: ``checkpoint-STEPS-SHA8.zip`` and ``replay_buffer-STEPS-SHA8.pkl``
  (named by their content, so a name never changes meaning), then ``state.json``, written last,
  naming both with their checksums. A kill before ``state.json`` leaves the previous unit whole;
  the files no ``state.json`` names are removed at the next save or start.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path

from cadence_bullet.errors import DatasetError
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json, named_os_error, sha256_bytes, sha256_file

CHECKPOINTS = {"best": "best_model.zip", "warm_start": "pretrained.zip", "last": "checkpoint"}
"""The saved models of a run folder: the best on validation, the warm start before RL, the last
(the resume point that ``state.json`` names)."""

RECORD = "files.json"
STATE = "state.json"


def _after(step: str) -> None:
    """Called after each write of a checkpoint; tests replace it to kill the process there."""


def _record(run: Path) -> dict[str, list[str]]:
    try:
        return json.loads((run / RECORD).read_text())
    except FileNotFoundError:
        return {}
    except ValueError as e:
        raise DatasetError(f"{run / RECORD}: not valid JSON ({e})") from None


def save_model(run: str | Path, name: str, model) -> str:
    """Write ``model`` to ``run/name`` atomically and record its checksum; returns it."""
    run = Path(run)
    buf = io.BytesIO()
    model.save(buf)
    data = buf.getvalue()
    sha = sha256_bytes(data)
    record = _record(run)
    atomic_write_json(run / RECORD, {**record, name: sorted(set(record.get(name, [])) | {sha})})
    atomic_write_bytes(run / name, data)
    atomic_write_json(run / RECORD, {**_record(run), name: [sha]})
    return sha


def verify(run: str | Path, name: str, allowed: list[str] | None = None) -> Path:
    """``run/name`` after checking it against the run's record (``allowed``: the checksums it may have;
    None: those ``files.json`` records).

    Raises:
        DatasetError: the file is missing, or no checksum is recorded for it, or it matches none.
    """
    path = Path(run) / name
    if not path.is_file():
        raise DatasetError(f"{path}: missing")
    if allowed is None:
        allowed = _record(Path(run)).get(name)
    if not allowed:
        raise DatasetError(f"{path}: its run records no checksum for it (a run folder is code: load only a run "
                           "that cadence-bullet wrote here)")
    if sha256_file(path) not in allowed:
        raise DatasetError(f"{path}: does not match the checksum its run recorded (changed since it was written; "
                           "a run folder is code: load only your own)")
    return path


def read_state(run: str | Path) -> dict | None:
    """The run's ``state.json`` (its resume point), or None where there is none."""
    path = Path(run) / STATE
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except ValueError as e:
        raise DatasetError(f"{path}: not valid JSON ({e})") from None


def model_file(run: str | Path, checkpoint: str) -> Path:
    """The verified file of one of :data:`CHECKPOINTS`.

    Raises:
        DatasetError: the run has no such model, or it does not match its checksum.
    """
    run = Path(run)
    if checkpoint != "last":
        return verify(run, CHECKPOINTS[checkpoint])
    state = read_state(run)
    if state is None or "checkpoint" not in state:
        raise DatasetError(f"{run}: no checkpoint (the last model) in this run folder")
    c = state["checkpoint"]
    return verify(run, c["model"], [c["sha256"][c["model"]]])


def _write_named(run: Path, stem: str, suffix: str, write) -> tuple[str, str]:
    """Write with ``write(file)`` to a temp file, then rename it to STEM-SHA8.SUFFIX; (name, sha)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=".tmp", dir=run)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        sha = sha256_file(Path(tmp))
        name = f"{stem}-{sha[:8]}.{suffix}"
        os.replace(tmp, run / name)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        named = named_os_error(e, run / f"{stem}.{suffix}")
        if named is e:
            raise
        raise named from e
    return name, sha


def save_checkpoint(run: str | Path, model, state: dict) -> None:
    """The resume point as one unit: the model, its replay buffer, then ``state.json`` (``state``
    plus the names and checksums of both), then the previous unit's files removed."""
    run = Path(run)
    stem = f"{model.num_timesteps:09d}"
    model_name, model_sha = _write_named(run, f"checkpoint-{stem}", "zip", model.save)
    _after("model")
    buffer_name, buffer_sha = _write_named(run, f"replay_buffer-{stem}", "pkl", model.save_replay_buffer)
    _after("buffer")
    atomic_write_json(run / STATE, {**state, "checkpoint": {
        "model": model_name, "buffer": buffer_name, "sha256": {model_name: model_sha, buffer_name: buffer_sha}}})
    _after("state")
    remove_unnamed(run)


def remove_unnamed(run: str | Path) -> None:
    """Delete the checkpoint files ``state.json`` does not name (a killed save's, or superseded)."""
    run = Path(run)
    state = read_state(run) or {}
    named = set((state.get("checkpoint") or {}).get("sha256", {}))
    for f in [*run.glob("checkpoint-*.zip"), *run.glob("replay_buffer-*.pkl")]:
        if f.name not in named:
            f.unlink(missing_ok=True)


def replay_buffer_file(run: str | Path, state: dict) -> Path:
    """The verified replay buffer that ``state`` (the run's state.json) names."""
    c = state["checkpoint"]
    return verify(run, c["buffer"], [c["sha256"][c["buffer"]]])


def drop_replay_buffer(run: str | Path) -> None:
    """Delete a finished run's replay buffer (only a resume needs it)."""
    state = read_state(run)
    if state and "checkpoint" in state:
        (Path(run) / state["checkpoint"]["buffer"]).unlink(missing_ok=True)


def checkpoint_record(run: str | Path, checkpoint: str, path: Path) -> dict:
    """What an evaluation file says it scored: the checkpoint, its file, and the sha256 of the
    network weights in it (SB3's ``policy.pth``: the same for the same network whatever folder or
    time it was saved at, which the zip's own checksum is not: SB3 stores the save time and the
    run's path beside the weights)."""
    with zipfile.ZipFile(path) as z:
        weights = sha256_bytes(z.read("policy.pth"))
    return {"checkpoint": checkpoint, "file": path.name, "weights_sha256": weights}

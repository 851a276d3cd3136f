"""Output folders a stage owns: what each stage writes, one writer at a time, no foreign file touched.

Every writing stage runs inside :func:`owned_output` (or a function decorated with
:func:`owns_output`), which, before anything is written:

- refuses an output folder that holds a file the stage does not write (a user's notes, another
  stage's output): one line naming that file, nothing changed. ``force`` (``world generate
  --force``) replaces only a folder of the stage's own kind, never an unrecognised one;
- takes the folder's lock (``PARENT/.NAME.lock``, ``fcntl.flock``): a second process on the same
  output is refused with the holder's pid; the lock is re-entrant within one process (a training
  run writes its test evaluation into its own folder) and its file is removed on release;
- removes the temp files a killed writer left (:func:`cadence_bullet.fsutil.atomic_write_bytes`'s
  ``.NAME.XXXXXXXX.tmp``), now that no other writer can be holding them.

The patterns of :data:`KINDS` are the one statement of what each stage's folder may hold.
"""

from __future__ import annotations

import fcntl
import functools
import inspect
import os
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path

from cadence_bullet.errors import OutputError

TEMP_FILE = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")
"""The name :func:`cadence_bullet.fsutil.atomic_write_bytes` writes before its rename (mkstemp's
eight characters): a file of this name in an owned folder is a killed writer's leftover."""
LOCK_FILE = re.compile(r"^\..+\.lock$")
"""The lock of a folder nested in an owned one (``WORLD/.paths.lock``)."""


@dataclass(frozen=True)
class OutputKind:
    """What one stage's output folder holds.

    ``command``: the command that writes it (for messages); ``patterns``: shell patterns of the
    relative POSIX paths of every file the stage (and the stages that write inside it) may leave,
    ``*`` matching across ``/``; ``marker``: the file only a folder of this kind holds."""

    name: str
    command: str
    patterns: tuple[str, ...]
    marker: str

    def owns(self, rel: str) -> bool:
        base = rel.rsplit("/", 1)[-1]
        return bool(TEMP_FILE.match(base) or LOCK_FILE.match(base)) or any(fnmatchcase(rel, p) for p in self.patterns)


_RUN = ("config.json", "state.json", "files.json", "checkpoint-*.zip", "replay_buffer-*.pkl", "best_model.zip",
        "pretrained.zip", "validation.json", "test.json", "timing.json", "eval_*.json", "tb/*")
_MODEL = ("best.safetensors", "config.json", "history.json", "last.pt", "metrics.json", "metrics-*.json",
          "test_subset_metrics.json",
          "tb/*")
_REPORT = ("*.png", "flight-*.gif", "report.json", "baselines.json", "report.md", "claims.md", "index.html",
           "results/study.json", "results/depth.json", "results/policies/*.json")

KINDS: dict[str, OutputKind] = {k.name: k for k in (
    OutputKind("world", "cadence world generate",
               ("world.json", "occupancy.npz", "map.png", "meshes/*", "textures/*", "moves/*", "paths/*",
                "paths-*/*"), "world.json"),
    OutputKind("dataset", "cadence collect",
               ("collect.json", "manifest.json", "preview.png", "split.npy", "shards/shard_*"), "collect.json"),
    OutputKind("cache", "cadence cache", ("cache.json", "manifest.json", "index.npz", "chunks/chunk_*"), "cache.json"),
    OutputKind("paths", "cadence paths", ("manifest.json", "train.npz", "val.npz", "test.npz"), "manifest.json"),
    OutputKind("model", "cadence mde train", _MODEL, "config.json"),
    OutputKind("mde_experiments", "cadence mde experiments",
               ("results.json", "r2_curves.png", "r2_table.md", "finding.md", "depth_examples.png",
                *(f"{m}-*/{p}" for m in ("static", "slim") for p in _MODEL)), "results.json"),
    OutputKind("run", "cadence train", _RUN, "config.json"),
    OutputKind("report", "cadence report", _REPORT, "report.json"),
    OutputKind("experiment", "cadence experiment",
               ("experiment.json", "models/*", "policies/*", "tune/*", "report/*", "rates.json", "rates/*",
                "cost.json", "cost.md"), "experiment.json"),
)}


def foreign_file(out: Path, kind: OutputKind) -> str | None:
    """The first file (sorted, relative to ``out``) under ``out`` that ``kind`` does not write, or None."""
    out = Path(out)
    if not out.is_dir():
        return None
    for root, dirs, files in os.walk(out):
        dirs.sort()
        for name in sorted(files):
            rel = (Path(root) / name).relative_to(out).as_posix()
            if not kind.owns(rel):
                return rel
    return None


def _remove_temp_files(out: Path) -> None:
    for root, _, files in os.walk(out):
        for name in files:
            if TEMP_FILE.match(name):
                Path(root, name).unlink(missing_ok=True)


def lock_path(out: Path) -> Path:
    """The lock file of the output folder (or file) ``out``: beside it, hidden."""
    out = Path(out)
    return out.parent / f".{out.name}.lock"


_held: dict[str, list] = {}  # lock path -> [fd, depth]: re-entrant within this process


@contextmanager
def output_lock(out: Path) -> Iterator[None]:
    """Hold ``out``'s lock for the block.

    Raises:
        OutputError: another process holds it (the message names its pid).
    """
    path = lock_path(out)
    key = str(path.absolute())
    if key in _held:
        _held[key][1] += 1
        try:
            yield
        finally:
            _held[key][1] -= 1
        return
    created = [d for d in (path.parent, *path.parent.parents) if not d.exists()]  # removed again if left empty
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            _remove_empty(created)
            raise OutputError(f"{out}: in use by process {holder} (its lock {path}); wait for it to end or "
                              "choose another --out") from None
        try:  # the holder before us may have removed the file after we opened it: lock the one on disk
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    _held[key] = [fd, 1]
    try:
        yield
    finally:
        if _held[key][1] == 1:
            del _held[key]
            path.unlink(missing_ok=True)  # while still holding it: the next opener re-checks the inode
            os.close(fd)
            _remove_empty(created)


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders the lock created (innermost first) where nothing was written into them."""
    for d in folders:
        try:
            d.rmdir()
        except OSError:  # not empty (the stage wrote there) or gone: leave it
            return


@contextmanager
def owned_output(out: str | Path, kind: str, force: bool = False) -> Iterator[Path]:
    """Lock ``out``, check that it holds only ``kind``'s files, clear killed writers' temp files.

    With ``force``, a folder of this kind (it holds the kind's marker) that also holds foreign
    files passes: the caller replaces the whole folder.

    Raises:
        OutputError: ``out`` is a file, holds a foreign file (named), or is in use.
    """
    k, out = KINDS[kind], Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: is a file, not a folder {k.command} writes; choose another --out")
    with output_lock(out):
        foreign = foreign_file(out, k)
        if foreign is not None and not (force and (out / k.marker).is_file()):
            how = (f"--force replaces only a {k.name} folder (it has no {k.marker})" if force
                   else "choose another --out (nothing was written)")
            raise OutputError(f"{out}: holds {foreign}, which {k.command} did not write; {how}")
        if out.is_dir():
            _remove_temp_files(out)
        yield out


def owns_output(kind: str, arg: str = "out") -> Callable:
    """Decorate a stage function whose parameter ``arg`` is its output folder: the call runs inside
    :func:`owned_output` (with the function's ``force`` argument, where it has one)."""
    def decorate(fn: Callable) -> Callable:
        sig = inspect.signature(fn)

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            with owned_output(bound.arguments[arg], kind, force=bool(bound.arguments.get("force", False))):
                return fn(*args, **kwargs)
        return wrapper
    return decorate

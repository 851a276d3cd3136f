"""Sharded array files with checksum sidecars, and a process pool that renders shards.

A shard ``STEM`` is a set of ``STEM.NAME.npy`` files plus ``STEM.json`` holding their checksums;
the sidecar is written last, so its presence with matching checksums means the shard is complete.
Each job renders and writes one shard on its own, so where it runs changes no byte: inside
:func:`job_executor` the jobs go to another executor (a Ray cluster's tasks,
cadence_bullet.experiment.cluster) instead of the local pool.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import io
import json
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from cadence_bullet.errors import DatasetError
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json, read_json, sha256_bytes, sha256_file


def npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def write_shard(folder: Path, stem: str, arrays: dict[str, np.ndarray], count: int) -> dict[str, str]:
    """Write the arrays, then the sidecar; returns the checksums."""
    sums = {}
    for name, a in arrays.items():
        data = npy_bytes(a)
        atomic_write_bytes(folder / f"{stem}.{name}.npy", data)
        sums[name] = sha256_bytes(data)
    atomic_write_json(folder / f"{stem}.json", {"count": count, "sha256": sums})
    return sums


def shard_checksums(folder: Path, stem: str, names: Iterable[str], count: int) -> dict[str, str] | None:
    """The shard's checksums when it is complete and intact, else None."""
    try:
        meta = json.loads((folder / f"{stem}.json").read_text())
        ok = meta["count"] == count and all(
            sha256_file(folder / f"{stem}.{n}.npy") == meta["sha256"][n] for n in names)
        return meta["sha256"] if ok else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _exit_with_parent() -> None:
    """In a worker: die quietly when the parent process dies, instead of printing a traceback.

    A worker of a killed parent would finish its job and fail to send the result
    (BrokenPipeError), and a Ctrl-C would raise KeyboardInterrupt in every worker. The kernel's
    parent-death signal (Linux) ends the worker at once; elsewhere a thread polls the parent.
    Shard files are written atomically, so a worker ended mid-job leaves nothing half-written.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends the pool
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        pr_set_pdeathsig = 1
        if libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0) == 0:
            if os.getppid() != parent:  # the parent died before the signal was armed
                os._exit(0)
            return
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


def _init_pool_worker(init: Callable, *initargs) -> None:
    _exit_with_parent()
    init(*initargs)


JobExecutor = Callable[[Callable, list, Callable, tuple], Iterator[int]]
"""``executor(fn, jobs, init, initargs)`` yields ``fn(job)`` of every job in any order, each run
in a process that ran ``init(*initargs)`` first."""

_executor: list[JobExecutor] = []


@contextmanager
def job_executor(executor: JobExecutor):
    """Inside the block, :func:`run_jobs` hands its jobs to ``executor`` instead of the local pool."""
    _executor.append(executor)
    try:
        yield
    finally:
        _executor.pop()


def run_jobs(fn: Callable, jobs: list, init: Callable, initargs: tuple, workers: int, progress: bool,
             total: int, done: int, desc: str, unit: str = "view") -> int:
    """Run ``fn(job) -> items`` over jobs, in ``workers`` spawned processes (each runs ``init``
    first), in this process, or with the executor of :func:`job_executor`; shows a progress bar;
    returns the number of items done."""
    from tqdm import tqdm

    bar = tqdm(total=total, initial=done, unit=unit, desc=desc, disable=not progress)
    finished = 0
    try:
        if _executor and jobs:
            for k in _executor[-1](fn, jobs, init, initargs):
                finished += k
                bar.update(k)
        elif workers <= 1 or len(jobs) <= 1:
            if jobs:
                init(*initargs)
            for job in jobs:
                k = fn(job)
                finished += k
                bar.update(k)
        else:
            ctx = mp.get_context("spawn")  # a fresh interpreter per worker: no PyBullet state is inherited
            with ctx.Pool(min(workers, len(jobs)), initializer=_init_pool_worker, initargs=(init, *initargs)) as pool:
                for k in pool.imap_unordered(fn, jobs):
                    finished += k
                    bar.update(k)
    finally:
        bar.close()
    return finished


def check_or_write_request(path: Path, request: dict) -> None:
    """Record what a stage was asked to build; refuse to resume a folder built with other inputs.

    Raises:
        DatasetError: ``path`` exists and holds a different request (names the differing keys).
    """
    path = Path(path)
    canonical = json.loads(json.dumps(request))
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            old = None
        if old is not None and old != canonical:
            diff = sorted(k for k in canonical if old.get(k) != canonical[k])
            raise DatasetError(f"{path.parent}: holds data made with other settings ({', '.join(diff)} differ); "
                               "choose another --out or delete the folder")
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, request)


_VERIFIED: set[tuple] = set()  # (file, size, mtime_ns) already checked in this process


def verify_manifest_shards(folder: Path, manifest: dict, made_by: str) -> None:
    """Check every shard file listed in a manifest against its recorded sha256, once per process.

    Raises:
        DatasetError: a file is missing, truncated or overwritten, naming it and the script that
        renders it again.
    """
    for entry in manifest.get("shards", []):
        for name, rel in entry["files"].items():
            path = Path(folder) / rel
            try:
                st = path.stat()
            except FileNotFoundError:
                raise DatasetError(f"{path}: missing (rerun {made_by} to render it again)") from None
            key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
            if key in _VERIFIED:
                continue
            if sha256_file(path) != entry["sha256"][name]:
                raise DatasetError(f"{path}: does not match its checksum in manifest.json (truncated or "
                                   f"overwritten; rerun {made_by} to render it again)")
            _VERIFIED.add(key)


def read_manifest(folder: Path, made_by: str) -> dict:
    """A stage's manifest.json, or one DatasetError line saying which script makes it."""
    return read_json(Path(folder) / "manifest.json", f"run {made_by} first, or let it finish")

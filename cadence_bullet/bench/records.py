"""Benchmark records: one JSON file a benchmark, with what ran it, and the targets it is judged by.

``python -m cadence_bullet.bench NAME --record DIR`` writes ``DIR/NAME.json``::

    {"schema": 1, "bench": NAME, "commit": ..., "dirty": ..., "command": [...], "cpu": "...",
     "cores": 2, "torch_cpu_capability": "AVX2", "seconds": 71.4, "result": {...}}

``result`` is the object ``--json`` prints. The committed records under ``results/bench/`` are
what ``docs/benchmarks.md``'s tables are written from (``python -m cadence_bullet.docs``).
"""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cadence_bullet.errors import DatasetError
from cadence_bullet.fsutil import atomic_write_json

SCHEMA = 1
"""The layout version of a benchmark record (``schema``)."""


@dataclass(frozen=True)
class Target:
    """One speed or size target: ``value(result)`` compared with ``bound`` (``at_least`` or not)."""

    bench: str
    what: str
    value: Callable[[dict], float]
    bound: float
    at_least: bool
    unit: str

    def met(self, result: dict) -> bool:
        v = self.value(result)
        return v >= self.bound if self.at_least else v <= self.bound

    def ratio(self, result: dict) -> float:
        """How far past the bound the measure is: > 1 where the target is met."""
        v = self.value(result)
        return v / self.bound if self.at_least else self.bound / v


def _key(name: str) -> Callable[[dict], float]:
    return lambda r: float(r[name])


def _worst_render_ratio(r: dict) -> float:
    sizes = [k.removeprefix("views_per_s_") for k in r if k.startswith("views_per_s_")]
    return min(r[f"views_per_s_{s}"] / r[f"naive_views_per_s_{s}"] for s in sizes)


TARGETS: tuple[Target, ...] = (
    Target("world", "paper world generated", _key("generate_s_paper"), 60, False, "s"),
    Target("world", "quick world loaded into PyBullet", _key("load_s_quick"), 5, False, "s"),
    Target("render", "RGB + depth views at 256x144, one process", _key("views_per_s_256x144"), 60, True, "views/s"),
    Target("render", "RGB + depth views at 128x72, one process", _key("views_per_s_128x72"), 200, True, "views/s"),
    Target("render", "against the naive one-body-per-object scene (worst size)", _worst_render_ratio, 2, True, "x"),
    Target("cache", "observation lookups", _key("lookups_per_s"), 50_000, True, "lookups/s"),
    Target("cache", "lookups against the live render", lambda r: r["lookups_per_s"] / r["live_views_per_s"], 500,
           True, "x"),
    Target("moves", "live drone moves the cache's grid move (worst world)", _key("live_cache_move_agreement"), 1.0,
           True, "share"),
    Target("network", "slimmed network against the static one of its width (worst)", _key("slim_overhead_max"), 1.3,
           False, "x"),
    Target("env", "cached env without the map, random policy", _key("env_steps_per_s"), 20_000, True, "steps/s"),
    Target("env", "double-DQN training with the map and its route (the quick defaults)",
           _key("train_env_steps_per_s_route"), 2_000, True, "env steps/s"),
    Target("env", "double-DQN training with the map without its route", _key("train_env_steps_per_s_map"), 2_000,
           True, "env steps/s"),
    Target("env", "training speed-up over one env, batch 32, NatureCNN (without the map)", _key("train_speedup"), 5,
           True, "x"),
    Target("env", "evaluation, batched", _key("eval_paths_per_s"), 50, True, "paths/s"),
    Target("env", "one quick policy's warm start", _key("warm_start_s"), 180, False, "s"),
    Target("env", "one quick policy's peak memory", _key("peak_rss_gb"), 4, False, "GB"),
    Target("smoke", "the paper preset's smoke study from nothing", _key("smoke_s"), 600, False, "s"),
)
"""Every benchmark target, in the order of ``docs/benchmarks.md``."""


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def record_path(folder: str | Path, bench: str) -> Path:
    """``folder``/``bench``.json, refused (before the benchmark runs) where that file exists and is
    not a record of the same benchmark; the folder is made here (OSError where it cannot be)."""
    Path(folder).mkdir(parents=True, exist_ok=True)
    path = Path(folder) / f"{bench}.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError):
            old = None
        if not isinstance(old, dict) or old.get("bench") != bench:
            raise DatasetError(f"{path}: exists and is not a record of the {bench} benchmark; not replaced")
    return path


def write_record(folder: str | Path, bench: str, result: dict, seconds: float, command: list[str]) -> Path:
    """``folder``/``bench``.json holding ``result`` (``seconds`` the benchmark's wall time) and what
    produced it: the commit, the command, the CPU."""
    import torch

    from cadence_bullet.provenance import git_commit

    path = record_path(folder, bench)
    atomic_write_json(path, {"schema": SCHEMA, "bench": bench, **git_commit(), "command": command,
                             "cpu": _cpu(), "cores": os.cpu_count(),
                             "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
                             "seconds": round(seconds, 1), "result": result})
    return path


def read_records(folder: str | Path) -> dict[str, dict]:
    """Every benchmark record in ``folder``, by benchmark name."""
    records = {}
    for path in sorted(Path(folder).glob("*.json")):
        data = json.loads(path.read_text())
        if data.get("schema") != SCHEMA or data.get("bench") != path.stem:
            raise DatasetError(f"{path}: not a benchmark record of schema {SCHEMA}")
        records[path.stem] = data
    return records

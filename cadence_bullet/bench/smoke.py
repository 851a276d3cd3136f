"""Smoke benchmark: ``cadence experiment --preset paper --smoke`` from nothing, in a temporary
folder (every rate measured afresh), against its 10-minute budget on 2 cores, and the whole
paper study's cost it extrapolates."""

from __future__ import annotations

import contextlib
import os
import tempfile
import time

from cadence_bullet.config import apply_overrides, get_preset
from cadence_bullet.experiment.smoke import run_smoke

BUDGET_S = 600.0
"""The smoke run's limit on 2 cores (issue 15)."""


def run(seed: int = 7, log=print) -> dict:
    cfg = apply_overrides(get_preset("paper"), {"seed": seed})
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        started = time.perf_counter()
        record = run_smoke(cfg, use_ray=False, log=lambda m: None)
        seconds = time.perf_counter() - started
    cost = record["cost"]
    out = {"smoke_s": round(seconds, 1), "budget_ratio": round(seconds / BUDGET_S, 2), "cores": os.cpu_count(),
           "hours_on_this_machine": cost["hours_on_this_machine"],
           "hours_on_one_gpu_at_least": cost["hours_on_one_gpu_at_least"], "disk_gb": cost["disk_gb"]["total"],
           "replay_buffer_gb": cost["replay_buffer_gb"], "hours": cost["hours"]}
    log(f"paper smoke: {seconds / 60:.1f} min ({out['budget_ratio']:.2f}x the 10-minute budget) on "
        f"{out['cores']} cores")
    log(f"the paper study: about {out['hours_on_this_machine']:,.0f} h on this machine, at least "
        f"{out['hours_on_one_gpu_at_least']:,.0f} h beside one GPU, {out['disk_gb']:,.0f} GB disk, "
        f"{out['replay_buffer_gb']:,.0f} GB per replay buffer")
    return out

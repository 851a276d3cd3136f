"""Cluster benchmark: the tiny study on a cluster started by ``ray start --head`` (joined with
``--ray-address``) gives the same bytes as the same study on the local Ray instance
``cadence experiment`` starts itself.

Each run goes into its own temporary folder (the data stages' default folders are relative to
the working directory); compared are every data array (``*.npy``, ``*.npz``), every depth
network's weights (``*.safetensors``) and every policy's ``test.json`` and ``validation.json``:
the files that carry results. Manifests and reports hold absolute paths and timings, which
differ between two folders by design. The study is cut to two policy families, one seed and 200
RL steps (its wiring is what is compared, not its learning): about 3 minutes a run on 2 cores.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cadence_bullet.errors import CadenceError
from cadence_bullet.fsutil import sha256_file

STUDY = ["experiment", "--preset", "tiny", "--policies", "static_networks,adaptive_I", "--seeds", "0",
         "--timesteps", "200"]
COMPARED = ("*.npy", "*.npz", "*.safetensors", "test.json", "validation.json")


def _results(root: Path) -> dict[str, str]:
    files = {f for pattern in COMPARED for f in root.rglob(pattern) if f.is_file() and "tune" not in f.parts}
    return {f.relative_to(root).as_posix(): sha256_file(f) for f in sorted(files)}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _study(cwd: Path, extra: list[str], env: dict) -> float:
    started = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "cadence_bullet.cli", *STUDY, *extra], cwd=cwd, env=env,
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise CadenceError(f"the study in {cwd} failed: {(r.stderr.strip().splitlines() or ['?'])[-1]}")
    return time.perf_counter() - started


def run(seed: int = 7, log=print) -> dict:
    ray_cli = Path(sys.executable).with_name("ray")
    if not ray_cli.is_file():
        raise CadenceError(f"{ray_cli}: missing (install the package with the README's set-up)")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    with tempfile.TemporaryDirectory() as tmp:
        local, cluster = Path(tmp, "local"), Path(tmp, "cluster")
        local.mkdir()
        cluster.mkdir()
        local_s = _study(local, [], env)
        port = _free_port()
        started = subprocess.run([str(ray_cli), "start", "--head", f"--port={port}", "--num-cpus=2",
                                  "--include-dashboard=false", "--disable-usage-stats"], cwd=cluster, env=env,
                                 capture_output=True, text=True)
        if started.returncode != 0:
            raise CadenceError(f"ray start --head failed: {(started.stderr.strip().splitlines() or ['?'])[-1]}")
        try:
            cluster_s = _study(cluster, ["--ray-address", f"127.0.0.1:{port}"], env)
        finally:
            subprocess.run([str(ray_cli), "stop", "--force"], env=env, capture_output=True)
        a, b = _results(local), _results(cluster)
        differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    out = {"files": len(a), "identical": not differ, "differ": differ[:20], "local_s": round(local_s, 1),
           "cluster_s": round(cluster_s, 1), "cluster_over_local": round(cluster_s / local_s, 2)}
    same = "all identical" if not differ else f"{len(differ)} differ: " + ", ".join(differ[:5])
    log(f"cluster: {len(a)} result files, {same}; local {local_s:.0f} s, cluster {cluster_s:.0f} s "
        f"({out['cluster_over_local']:.2f}x)")
    return out

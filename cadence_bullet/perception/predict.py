"""Add the depth network's predictions to the observation cache: for every cached view and every
width of the model, the predicted depth (uint16 centimetres, like the ground truth) as another
array under the cache's index (``chunk_K.pred-{model sha}-rho{rho}.npy``), so that the DQN trains with no
network in the loop. Batched, resumable per chunk (a checksum sidecar per chunk and model)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from cadence_bullet.data.cache import Cache, chunk_name
from cadence_bullet.data.shards import npy_bytes, run_jobs
from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json, sha256_bytes, sha256_file
from cadence_bullet.outputs import owns_output
from cadence_bullet.perception.model_folder import load_model, model_checksum, model_spec
from cadence_bullet.world.grid import depth_to_cm


def pred_array(model_sha16: str, rho: float) -> str:
    """Name of a model's prediction array at width rho: several models can share one cache."""
    return f"pred-{model_sha16}-rho{rho:g}"


@torch.no_grad()
def predict_views(net, rgb: np.ndarray, rho: float, batch: int = 64) -> np.ndarray:
    """(N, H, W) uint16 cm predictions for (N, H, W, 3) uint8 images at width rho."""
    net.eval()
    net.set_width(rho)
    out = np.empty(rgb.shape[:3], np.uint16)
    for s in range(0, len(rgb), batch):
        x = torch.from_numpy(np.array(rgb[s:s + batch])).permute(0, 3, 1, 2)  # a writable copy of the memmap
        out[s:s + batch] = depth_to_cm(net(x)[:, 0].numpy())
    return out


def _complete(side: Path, chunk_dir: Path, k: int, names: list[str]) -> bool:
    try:
        sums = json.loads(side.read_text())["sha256"]
        return all(sha256_file(chunk_dir / f"{chunk_name(k)}.{n}.npy") == sums[n] for n in names)
    except (OSError, ValueError, KeyError):
        return False


_worker: dict = {}


def _init_worker(model_dir: str, threads: int) -> None:
    torch.set_num_threads(threads)
    _worker["net"] = load_model(model_dir)


def _predict_chunk(job: tuple[int, str, str, list[str]]) -> int:
    """Every width's predictions of one chunk, then its sidecar (written last: the chunk is done)."""
    k, cache_dir, model_sha, names = job
    net, cache = _worker["net"], Cache(cache_dir)
    chunk_dir = cache.folder / "chunks"
    rgb = cache.read_chunk("rgb", k)
    sums = {}
    for n, r in zip(names, net.rhos, strict=True):
        # arrays sit beside the chunk's rgb and depth so that Cache.array(name) finds them
        data = npy_bytes(predict_views(net, rgb, r))
        atomic_write_bytes(chunk_dir / f"{chunk_name(k)}.{n}.npy", data)
        sums[n] = sha256_bytes(data)
    atomic_write_json(chunk_dir / f"{chunk_name(k)}.model-{model_sha}.json", {"count": len(rgb), "sha256": sums})
    return 1


@owns_output("cache", arg="cache_dir")
def predict_into_cache(cache_dir: str | Path, model_dir: str | Path, progress: bool = True) -> dict:
    """Write every width's predictions for every chunk not done yet (a job per chunk, run like the
    cache's own: in this process, or as Ray tasks inside ``data.shards.job_executor``); returns
    the manifest's predictions entry."""
    cache = Cache(cache_dir)
    model_sha = model_checksum(model_dir)
    spec = model_spec(model_dir)
    names = [pred_array(model_sha, r) for r in load_model(model_dir).rhos]  # in the network's order of widths
    chunk_dir = cache.folder / "chunks"
    todo = [k for k in range(len(cache.manifest["chunks"]))
            if not _complete(chunk_dir / f"{chunk_name(k)}.model-{model_sha}.json", chunk_dir, k, names)]
    jobs = [(k, str(cache.folder.resolve()), model_sha, names) for k in todo]
    done = run_jobs(_predict_chunk, jobs, _init_worker, (str(Path(model_dir).resolve()), torch.get_num_threads()),
                    1, progress, total=len(cache.manifest["chunks"]), done=len(cache.manifest["chunks"]) - len(todo),
                    desc="predict", unit="chunk")
    info = {"model": str(Path(model_dir).resolve()), "model_sha256_16": model_sha, "rhos": list(spec.rhos),
            "arrays": names, "alpha": spec.alpha, "min_channels": spec.min_channels,
            "priced_size": {f"{r:g}": spec.priced_size(r) for r in spec.rhos}, "unit": "cm"}
    cache.register_predictions(model_sha, info)
    return {**info, "chunks_predicted_now": done}

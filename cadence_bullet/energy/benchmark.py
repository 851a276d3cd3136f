"""Benchmark the depth network on this machine: latency per forward pass and, where the machine
can tell, power and energy, read through Zeus (RAPL for CPU and DRAM, NVML for NVIDIA GPUs, the
power rails of Jetson boards). Where no power source is readable the profile says so and stores
null, never a guess.

As the paper measured Table I: iterate over a set of real RGB images, warm up first, then repeat
in randomised order over (network, image) pairs; latency is per pass (batch 1); energy per pass is
the power counter integrated over the pass.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from cadence_bullet.perception.network import SlimmableDepthNet


class ZeusMeter:
    """Energy of a block of code, read through Zeus (the ML.ENERGY project's ``ZeusMonitor``): an
    NVIDIA GPU by NVML, the CPU packages and DRAM by Intel/AMD RAPL, a Jetson board by its power
    rails (whole-board energy, as the paper's Table I).

    Args:
        device: 'cpu' (CPU packages + DRAM, or the SoC's total) or 'cuda[:k]' (that GPU, or the SoC's total).

    Attributes:
        sources: what Zeus can read here, empty when nothing.
    """

    def __init__(self, device: str):
        import logging

        from zeus.monitor import ZeusMonitor

        logging.getLogger("zeus").setLevel(logging.ERROR)  # its "no GPU / no RAPL" notes are ours to say
        cuda = device.startswith("cuda")
        gpus = [torch.device(device).index or 0] if cuda else []
        self.monitor = ZeusMonitor(gpu_indices=gpus, cpu_indices=None if not cuda else [],
                                   sync_execution_with="torch")
        self.soc = type(self.monitor.soc).__name__ != "EmptySoC"
        self.sources = ([f"GPU {g} (NVML)" for g in self.monitor.gpu_indices]
                        + [f"CPU package {c} (RAPL)" for c in self.monitor.cpu_indices]
                        + ([f"SoC ({type(self.monitor.soc).__name__})"] if self.soc else []))
        self._n = 0

    def begin(self) -> None:
        self._n += 1
        self.monitor.begin_window(f"pass-{self._n}", sync_execution=True)

    def end(self) -> float:
        """Joules since ``begin``."""
        m = self.monitor.end_window(f"pass-{self._n}", sync_execution=True)
        if self.soc and m.soc_energy is not None and getattr(m.soc_energy, "total_energy_mj", None) is not None:
            return m.soc_energy.total_energy_mj / 1000.0  # the whole board, as Table I
        return (sum(m.gpu_energy.values()) + sum((m.cpu_energy or {}).values())
                + sum((m.dram_energy or {}).values()))


def find_power_meter(device: str) -> tuple[ZeusMeter | None, str]:
    """A Zeus meter for ``device`` where it can read energy, and a sentence saying what it found.

    Where nothing is readable (no NVML device, no readable RAPL zone, no Jetson) the meter is None
    and the sentence gives the reason: the profile then stores null power, never an estimate.
    """
    try:
        meter = ZeusMeter(device)
    except Exception as e:  # noqa: BLE001 (Zeus raises on unreadable RAPL permissions and the like)
        return None, f"no power source: Zeus could not start ({type(e).__name__}: {str(e).splitlines()[0][:120]})"
    if not meter.sources:
        what = "no NVML device" if device.startswith("cuda") else "no readable RAPL zone"
        return None, f"no power source: Zeus finds {what} and no Jetson or other SoC on this machine"
    return meter, "Zeus: " + ", ".join(meter.sources)


@dataclass
class Measured:
    alpha: int
    rho: float
    latencies_ms: list[float]
    energy_mj: list[float]

    @property
    def size(self) -> float:
        return self.alpha * self.rho


def benchmark(networks: list[tuple[SlimmableDepthNet, float]], images: np.ndarray, device: str = "cpu",
              warmup: int = 5, repeats: int = 3, seed: int = 0, meter=None) -> list[Measured]:
    """Time every (network, rho) on every image, ``repeats`` times, in a seeded random order.

    Args:
        networks: (model, rho) pairs; a model may appear with several widths.
        images: (N, H, W, 3) uint8.
    """
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).to(device)
    results = [Measured(m.alpha, rho, [], []) for m, rho in networks]
    for m, _ in networks:
        m.to(device).eval()
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    with torch.no_grad():
        for m, rho in networks:
            m.set_width(rho)
            for i in range(warmup):
                m(x[i % len(x)][None])
        order = [(k, i) for _ in range(repeats) for k in range(len(networks)) for i in range(len(x))]
        np.random.default_rng(seed).shuffle(order)
        for k, i in order:
            m, rho = networks[k]
            m.set_width(rho)
            sync()
            if meter:
                meter.begin()
            t0 = time.perf_counter()
            m(x[i][None])
            sync()
            dt = time.perf_counter() - t0
            results[k].latencies_ms.append(1000 * dt)
            if meter:
                results[k].energy_mj.append(1000 * meter.end())
    return results


def profile_dict(results: list[Measured], device_name: str, power_note: str, method: str) -> dict:
    rows = []
    for r in sorted(results, key=lambda r: r.size):
        lat = np.asarray(r.latencies_ms)
        energy = float(np.mean(r.energy_mj)) if r.energy_mj else None
        rows.append({"size": r.size, "alpha": r.alpha, "rho": r.rho, "passes": len(lat),
                     "latency_ms": round(float(np.median(lat)), 3),
                     "latency_p90_ms": round(float(np.percentile(lat, 90)), 3),
                     "energy_mJ": None if energy is None else round(energy, 3),
                     "power_mW": None if energy is None else round(energy / float(np.mean(lat)) * 1000, 1)})
    return {"schema_version": 1, "device": device_name, "source": f"cadence_bullet.energy.benchmark; {power_note}",
            "method": method, "rows": rows}


def markdown_table(profile: dict) -> str:
    fmt = lambda v, d: "n/a" if v is None else f"{v:.{d}f}"  # noqa: E731
    lines = [f"Device: {profile['device']}  ", f"Power: {profile['source'].split('; ', 1)[-1]}", "",
             "| size (alpha x rho) | alpha | rho | power [mW] | latency [ms] (median) | p90 [ms] | energy [mJ] |",
             "|---|---|---|---|---|---|---|"]
    for r in profile["rows"]:
        lines.append(f"| {r['size']:g} | {r['alpha']} | {r['rho']:g} | {fmt(r['power_mW'], 0)} | "
                     f"{fmt(r['latency_ms'], 2)} | {fmt(r['latency_p90_ms'], 2)} | {fmt(r['energy_mJ'], 1)} |")
    return "\n".join(lines) + "\n"


def plot_png(profile: dict, reference: dict | None = None) -> bytes:

    import matplotlib.pyplot as plt

    from cadence_bullet.plotting import png_bytes

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6), dpi=110)
    sizes = [r["size"] for r in profile["rows"]]
    a1.plot(sizes, [r["latency_ms"] for r in profile["rows"]], "o-", label=profile["device"])
    if any(r["energy_mJ"] is not None for r in profile["rows"]):
        a2.plot(sizes, [r["energy_mJ"] for r in profile["rows"]], "o-", label=profile["device"])
    else:
        a2.text(0.5, 0.5, f"{profile['device']}:\nno power source readable", ha="center", va="center",
                transform=a2.transAxes, fontsize=9)
    if reference:
        rs = [r["size"] for r in reference["rows"]]
        a1.plot(rs, [r["latency_ms"] for r in reference["rows"]], "s--", label=reference["device"])
        a2.plot(rs, [r["energy_mJ"] for r in reference["rows"]], "s--", label=reference["device"])
    for ax, label in ((a1, "latency per pass [ms]"), (a2, "energy per pass [mJ]")):
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("network size alpha x rho")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return png_bytes(fig)


def benchmark_images(dataset: str | Path | None, n: int, height: int, width: int, seed: int = 0) -> np.ndarray:
    """(n, H, W, 3) uint8 images: the first of a data set's test split, or procedural textures
    (the world's brick, siding, grass, ...) resized, when no data set is given."""
    import cv2

    if dataset is not None:
        from cadence_bullet.data.dataset import RGBDDataset

        ds = RGBDDataset(dataset, "test")
        imgs = [ds[i]["rgb"].permute(1, 2, 0).numpy() for i in range(min(n, len(ds)))]
        return np.stack([cv2.resize(im, (width, height), interpolation=cv2.INTER_AREA) for im in imgs])
    from cadence_bullet.world.textures import MATERIALS, draw_texture

    names = sorted(MATERIALS)
    rng = np.random.default_rng(seed)
    out = [cv2.resize(draw_texture(names[int(rng.integers(len(names)))], 128, seed + i), (width, height))
           for i in range(n)]
    return np.stack(out)


def _check_own_profile(out: Path) -> None:
    """Refuse an ``out`` (or its ``.md`` / ``.png``) that exists and is not a profile this benchmark
    wrote: a re-measurement replaces its own files only.

    Raises:
        OutputError: naming the file.
    """
    import json

    from cadence_bullet.errors import OutputError

    try:
        ours = out.is_file() and {"device", "method", "rows"} <= set(json.loads(out.read_text()))
    except (ValueError, TypeError, UnicodeDecodeError):
        ours = False
    for f in (out, out.with_suffix(".md"), out.with_suffix(".png")):
        if f.exists() and not ours:
            raise OutputError(f"{f}: exists and cadence mde bench did not write it; choose another --out "
                              "(nothing was written)")


def run_benchmark(out: str | Path, alpha: int = 256, rhos: tuple[float, ...] = (1.0, 0.5, 0.25, 0.125),
                  sizes: tuple[int, ...] | None = None, device: str = "cpu", dataset: str | Path | None = None,
                  n_images: int = 10, height: int = 144, width: int = 256, warmup: int = 5, repeats: int = 3,
                  log=print) -> dict:
    """Measure a slimmable network at ``rhos`` (or static networks of ``sizes``) and write the
    profile ``out`` (JSON), its Table I as ``.md`` and a plot against the Jetson as ``.png``.

    Raises:
        ConfigError: ``device`` is CUDA on a machine without one.
    """
    import json
    import platform

    from cadence_bullet.energy.profile import SHIPPED
    from cadence_bullet.errors import ConfigError
    from cadence_bullet.fsutil import atomic_write_bytes, atomic_write_json

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"--device {device}: no CUDA device on this machine")
    _check_own_profile(Path(out))
    torch.manual_seed(0)
    if sizes:
        nets = [(SlimmableDepthNet(int(a), (1.0,)), 1.0) for a in sizes]
    else:
        net = SlimmableDepthNet(int(alpha), tuple(rhos))
        nets = [(net, r) for r in rhos]
    images = benchmark_images(dataset, n_images, height, width)
    meter, note = find_power_meter(device)
    log(f"power: {note}")
    results = benchmark(nets, images, device, warmup, repeats, meter=meter)
    name = torch.cuda.get_device_name(0) if device.startswith("cuda") else (
        f"{platform.processor() or platform.machine()} CPU, {torch.get_num_threads()} threads")
    method = (f"batch 1, {width}x{height} RGB, {len(images)} images, {warmup} warm-up passes per network, "
              f"{repeats} repeats in randomised order; latency median and p90 per size")
    prof = profile_dict(results, name, note, method)
    out = Path(out)
    atomic_write_json(out, prof)
    atomic_write_bytes(out.with_suffix(".md"), markdown_table(prof).encode())
    ref = json.loads((SHIPPED / "jetson-orin-nano.json").read_text())
    atomic_write_bytes(out.with_suffix(".png"), plot_png(prof, ref))
    return prof

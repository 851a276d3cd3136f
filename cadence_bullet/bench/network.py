"""Depth-network benchmark: CPU latency (batch 1, median of repeats) for each (alpha, rho) of the
quick and paper shapes, the overhead of a slimmed network against a static one of width
alpha * rho in the same process, and training images per second."""

from __future__ import annotations

import time

import numpy as np
import torch

from cadence_bullet.config import get_preset
from cadence_bullet.energy.benchmark import benchmark, benchmark_images
from cadence_bullet.perception.network import SlimmableDepthNet

SHAPES = {"quick": (64, (1.0, 0.5, 0.25, 0.125)), "paper": (256, (1.0, 0.5, 0.25, 0.125))}


def run(seed: int = 7, log=print) -> dict:
    torch.manual_seed(0)
    out: dict = {"latency_ms": {}, "static_latency_ms": {}, "slim_overhead": {}}
    for preset, (alpha, rhos) in SHAPES.items():
        cam = get_preset(preset).camera
        images = benchmark_images(None, 8, cam.height_px, cam.width_px, seed)
        slim = SlimmableDepthNet(alpha, rhos)
        nets = [(slim, r) for r in rhos] + [(SlimmableDepthNet(int(alpha * r), (1.0,)), 1.0) for r in rhos]
        res = benchmark(nets, images, warmup=5, repeats=5, seed=seed)
        k = len(rhos)
        for r, m_slim, m_static in zip(rhos, res[:k], res[k:], strict=True):
            a = float(np.median(m_slim.latencies_ms))
            b = float(np.median(m_static.latencies_ms))
            key = f"alpha={alpha},rho={r:g}"
            out["latency_ms"][key] = round(a, 3)
            out["static_latency_ms"][f"alpha={int(alpha * r)}"] = round(b, 3)
            out["slim_overhead"][key] = round(a / b, 3)
            log(f"{preset:5s} {cam.width_px}x{cam.height_px} {key:20s} {a:7.2f} ms   static alpha={int(alpha * r):<3d} "
                f"{b:7.2f} ms   overhead {a / b:.2f}x")
    out["slim_overhead_max"] = max(out["slim_overhead"].values())
    # the quick preset's network: with its channel floor its narrow widths do a larger static network's work
    q = get_preset("quick")
    cam = q.camera
    floored = SlimmableDepthNet.from_config(q.mde)
    images = benchmark_images(None, 8, cam.height_px, cam.width_px, seed)
    res = benchmark([(floored, r) for r in q.mde.rhos], images, warmup=5, repeats=5, seed=seed)
    out["latency_ms_floored"] = {f"alpha={q.mde.alpha},rho={r:g}": round(float(np.median(m.latencies_ms)), 3)
                                 for r, m in zip(q.mde.rhos, res, strict=True)}
    shape = (f"channel floor {q.mde.min_channels} ({q.mde.deep_min_channels or q.mde.min_channels} at 1/4 resolution "
             f"and below), image skip {'on' if q.mde.image_skip else 'off'}, "
             f"{q.mde.encoder_residuals} encoder residual block(s) a stage, "
             f"{'signed' if q.mde.signed_head else 'unsigned'} head")
    log(f"quick, {shape}: " + ", ".join(f"{k} {v:.2f} ms" for k, v in out["latency_ms_floored"].items()))

    # the depth head's readout (quick: 4 channels -> 1 at the floored narrow widths, 8 at rho 1, at full
    # resolution), forward and backward at the training batch: the slimmable layer's weighted sum against
    # oneDNN's convolution
    import torch.nn.functional as F

    from cadence_bullet.perception.slim import SlimConv2d

    def head_ms(fn) -> float:
        times = []
        for _ in range(25):
            t = time.perf_counter()
            fn().sum().backward()
            times.append((time.perf_counter() - t) * 1000)
        return float(np.median(times[5:]))

    out["head_ms"], out["head_speedup"] = {}, {}
    for k in sorted({q.mde.min_channels, q.mde.alpha // 8}):
        head = SlimConv2d(k, 1, 1, slim_out=False)
        feats = torch.randn(q.mde.batch_size, k, cam.height_px, cam.width_px, requires_grad=True)
        c = head.conv
        conv_ms = head_ms(lambda: F.conv2d(feats, c.weight, c.bias))  # noqa: B023 (called at once)
        sum_ms = head_ms(lambda: head(feats))  # noqa: B023
        out["head_ms"][f"{k}->1"] = {"weighted_sum": round(sum_ms, 3), "conv2d": round(conv_ms, 3)}
        out["head_speedup"][f"{k}->1"] = round(conv_ms / sum_ms, 2)
        log(f"depth head readout {k} -> 1 channel, batch {q.mde.batch_size}, forward + backward: weighted sum "
            f"{sum_ms:.2f} ms, conv2d {conv_ms:.2f} ms ({conv_ms / sum_ms:.2f}x)")

    # training throughput: the quick recipe (its batch, loss, gradient term and width sampling), first with
    # glibc's default malloc, then with freed memory retained (what train_mde sets; it cannot be undone in a
    # process, so it is measured second), in both layouts; mde.memory_format "auto" picks one by the CPU
    from cadence_bullet.malloc import retain_freed_memory
    from cadence_bullet.perception.train import make_optimizer, memory_format, step_widths, train_step

    q = get_preset("quick").mde
    cam, bs = get_preset("quick").camera, q.batch_size
    x = torch.from_numpy(benchmark_images(None, bs, cam.height_px, cam.width_px, seed)).permute(0, 3, 1, 2)
    y = torch.rand(bs, 1, cam.height_px, cam.width_px) * 100 + 1
    gen = torch.Generator().manual_seed(seed)
    auto = "channels_last" if memory_format("auto") is torch.channels_last else "contiguous"

    def recipe_step(layout: torch.memory_format, share_stem: bool = True):
        """A function running one training step of a fresh quick network, as train_mde runs it."""
        net = SlimmableDepthNet.from_config(q).to(memory_format=layout)
        opt = make_optimizer(net, q)
        xs = x.contiguous(memory_format=layout)
        return lambda: train_step(net, opt, xs, y, q.distill, q.loss, step_widths(net.rhos, q.width_sampling, gen),
                                  q.grad_weight, share_stem)

    def images_per_s(layout: torch.memory_format) -> float:
        step = recipe_step(layout)
        step()
        t, n = time.perf_counter(), 0
        while time.perf_counter() - t < 5.0:
            step()
            n += len(x)
        return round(n / (time.perf_counter() - t), 1)

    layouts = {"contiguous": torch.contiguous_format, "channels_last": torch.channels_last}
    default_malloc = images_per_s(layouts[auto])
    out["train_malloc_retained"] = retain_freed_memory()
    for name, layout in layouts.items():
        out[f"train_images_per_s_{name}"] = images_per_s(layout)
    out["train_layout_auto"] = auto
    # the image-level convolutions once a step for all widths (train_step's share_stem) against once a
    # width: a few percent, less than the machine's drift between 5-second windows, so in alternating rounds
    steps = {share: recipe_step(layouts[auto], share) for share in (True, False)}
    times: dict[bool, list[float]] = {True: [], False: []}
    for k in range(16):
        for share in (True, False) if k % 2 else (False, True):
            t = time.perf_counter()
            for _ in range(3):
                steps[share]()
            times[share].append((time.perf_counter() - t) / 3 * 1000)
    out["train_step_ms_shared_stem"] = round(float(np.median(times[True][2:])), 1)  # rounds 0-1: warm-up
    out["train_step_ms_per_width_stem"] = round(float(np.median(times[False][2:])), 1)
    out["train_shared_stem_speedup"] = round(out["train_step_ms_per_width_stem"] / out["train_step_ms_shared_stem"], 3)
    out["train_images_per_s"] = out[f"train_images_per_s_{auto}"]
    out["train_images_per_s_default_malloc"] = default_malloc
    out["train_retained_malloc_speedup"] = round(out["train_images_per_s"] / default_malloc, 2)
    out["train_channels_last_speedup"] = round(out["train_images_per_s_channels_last"]
                                               / out["train_images_per_s_contiguous"], 2)
    log(f"training (quick recipe, batch {bs}, widths: {q.width_sampling}): {out['train_images_per_s']:.0f} "
        f"images/s as train_mde runs it ({auto}, freed memory retained), {default_malloc:.0f} with glibc's "
        f"default malloc ({out['train_retained_malloc_speedup']:.2f}x); channels-last "
        f"{out['train_images_per_s_channels_last']:.0f}, contiguous {out['train_images_per_s_contiguous']:.0f} "
        f"({out['train_channels_last_speedup']:.2f}x; auto picks {auto} on {torch.backends.cpu.get_cpu_capability()}); "
        f"a step with the image-level convolutions once for all widths {out['train_step_ms_shared_stem']:.0f} ms, "
        f"once a width {out['train_step_ms_per_width_stem']:.0f} ms ({out['train_shared_stem_speedup']:.2f}x; "
        f"medians of alternating rounds)")
    log(f"target: slimmed within 1.3x of static ({out['slim_overhead_max']:.2f}x worst)")
    return out

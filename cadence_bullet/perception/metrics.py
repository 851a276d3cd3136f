"""Depth metrics, accumulated over batches: R^2 pooled over all valid pixels (the paper's score)
and the monodepth2 set (AbsRel, RMSE, RMSE(log), delta < 1.25, 1.25^2, 1.25^3).

The sky sits at max_depth and dominates the variance of a street-level depth map, so R^2 over all
pixels is mostly "is it sky?". ``r2_no_sky`` pools only the pixels whose truth is below
max_depth: the harder number, reported beside the paper's."""

from __future__ import annotations

import torch


class DepthMetrics:
    """Streaming sums over every pixel whose ground truth lies in [min_depth, max_depth] metres."""

    def __init__(self, min_depth: float = 1.0, max_depth: float = 255.0):
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)
        self.n = 0
        self.sums = {k: 0.0 for k in ("y", "y2", "se", "absrel", "selog", "d1", "d2", "d3", "ny", "ny2", "nse")}
        self.n_ground = 0

    @torch.no_grad()
    def update(self, pred: torch.Tensor, gt: torch.Tensor) -> None:
        """pred, gt: (N, 1, H, W) metres."""
        valid = (gt >= self.min_depth) & (gt <= self.max_depth)
        p = pred[valid].double().clamp(self.min_depth, self.max_depth)
        g = gt[valid].double()
        ratio = torch.maximum(p / g, g / p)
        s = self.sums
        self.n += int(g.numel())
        s["y"] += float(g.sum())
        s["y2"] += float((g * g).sum())
        s["se"] += float(((p - g) ** 2).sum())
        s["absrel"] += float(((p - g).abs() / g).sum())
        s["selog"] += float(((p.log() - g.log()) ** 2).sum())
        for k, t in (("d1", 1.25), ("d2", 1.25**2), ("d3", 1.25**3)):
            s[k] += float((ratio < t).sum())
        ground = g < self.max_depth
        gg, pg = g[ground], p[ground]
        self.n_ground += int(gg.numel())
        s["ny"] += float(gg.sum())
        s["ny2"] += float((gg * gg).sum())
        s["nse"] += float(((pg - gg) ** 2).sum())

    def compute(self) -> dict[str, float]:
        n, s = max(self.n, 1), self.sums
        ss_tot = s["y2"] - s["y"] ** 2 / n
        ng = max(self.n_ground, 1)
        ss_tot_ground = s["ny2"] - s["ny"] ** 2 / ng
        return {"r2": 1.0 - s["se"] / ss_tot if ss_tot > 0 else float("nan"),
                "r2_no_sky": 1.0 - s["nse"] / ss_tot_ground if ss_tot_ground > 0 else float("nan"),
                "abs_rel": s["absrel"] / n, "rmse": (s["se"] / n) ** 0.5, "rmse_log": (s["selog"] / n) ** 0.5,
                "delta1": s["d1"] / n, "delta2": s["d2"] / n, "delta3": s["d3"] / n, "pixels": self.n}

"""Depth metrics, accumulated over batches: R^2 pooled over all valid pixels (the paper's score),
the monodepth2 set (AbsRel, RMSE, RMSE(log), delta < 1.25, 1.25^2, 1.25^3), and AbsRel, RMSE and
delta < 1.25 over the pixels nearer than ``near_m`` (what navigation needs).

The sky sits at max_depth and dominates the variance of a street-level depth map, so R^2 over all
pixels is mostly "is it sky?". ``r2_no_sky`` pools only the pixels whose truth is below
max_depth: the harder number, reported beside the paper's. The near-range set (default 32 m, the
longest move of the quick and paper presets) is what the avoidance and the policy act on."""

from __future__ import annotations

import torch

NEAR_RANGE_M = 32.0
"""Default upper end of the near-range metrics, metres: the quick and paper presets' longest move."""


class DepthMetrics:
    """Streaming sums over every pixel whose ground truth lies in [min_depth, max_depth] metres
    (the ``near_*`` keys: in [min_depth, near_m))."""

    def __init__(self, min_depth: float = 1.0, max_depth: float = 255.0, near_m: float = NEAR_RANGE_M):
        self.min_depth, self.max_depth, self.near_m = float(min_depth), float(max_depth), float(near_m)
        self.n = 0
        self.sums = {k: 0.0 for k in ("y", "y2", "se", "absrel", "selog", "d1", "d2", "d3", "ny", "ny2", "nse",
                                      "near_se", "near_absrel", "near_d1")}
        self.n_ground = 0
        self.n_near = 0

    @torch.no_grad()
    def update(self, pred: torch.Tensor, gt: torch.Tensor) -> None:
        """pred, gt: (N, 1, H, W) metres."""
        valid = (gt >= self.min_depth) & (gt <= self.max_depth)
        p = pred[valid].double().clamp(self.min_depth, self.max_depth)
        g = gt[valid].double()
        ratio = torch.maximum(p / g, g / p)
        se, absrel = (p - g) ** 2, (p - g).abs() / g
        s = self.sums
        self.n += int(g.numel())
        s["y"] += float(g.sum())
        s["y2"] += float((g * g).sum())
        s["se"] += float(se.sum())
        s["absrel"] += float(absrel.sum())
        s["selog"] += float(((p.log() - g.log()) ** 2).sum())
        for k, t in (("d1", 1.25), ("d2", 1.25**2), ("d3", 1.25**3)):
            s[k] += float((ratio < t).sum())
        ground = g < self.max_depth
        gg, pg = g[ground], p[ground]
        self.n_ground += int(gg.numel())
        s["ny"] += float(gg.sum())
        s["ny2"] += float((gg * gg).sum())
        s["nse"] += float(((pg - gg) ** 2).sum())
        near = g < self.near_m
        self.n_near += int(near.sum())
        s["near_se"] += float(se[near].sum())
        s["near_absrel"] += float(absrel[near].sum())
        s["near_d1"] += float((ratio[near] < 1.25).sum())

    def compute(self) -> dict[str, float]:
        """R2 and r2_no_sky are NaN where the truth has no variance; near_* are NaN without near pixels."""
        n, s = max(self.n, 1), self.sums
        ss_tot = s["y2"] - s["y"] ** 2 / n
        ng = max(self.n_ground, 1)
        ss_tot_ground = s["ny2"] - s["ny"] ** 2 / ng
        nn = self.n_near
        near = lambda v: v / nn if nn else float("nan")  # noqa: E731
        return {"r2": 1.0 - s["se"] / ss_tot if ss_tot > 0 else float("nan"),
                "r2_no_sky": 1.0 - s["nse"] / ss_tot_ground if ss_tot_ground > 0 else float("nan"),
                "abs_rel": s["absrel"] / n, "rmse": (s["se"] / n) ** 0.5, "rmse_log": (s["selog"] / n) ** 0.5,
                "delta1": s["d1"] / n, "delta2": s["d2"] / n, "delta3": s["d3"] / n, "pixels": self.n,
                "near_abs_rel": near(s["near_absrel"]), "near_rmse": near(s["near_se"]) ** 0.5,
                "near_delta1": near(s["near_d1"]), "near_pixels": nn, "near_m": self.near_m}

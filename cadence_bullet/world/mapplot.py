"""map.png: a top-down plan of a world that a person can read at a glance."""

from __future__ import annotations

import numpy as np
from matplotlib.patches import Circle, Patch, Rectangle

from cadence_bullet.plotting import plt, png_bytes
from cadence_bullet.world.grid import HOLDOUT_QUADRANT, QUADRANT_SIGNS

KIND_COLOURS = {
    "road": "#4d4d52", "sidewalk": "#b8b5ad", "marking": "#f2f2e6", "driveway": "#c9c6be",
    "lawn": "#8fc47a", "path": "#cdb98f", "house": "#b5523b", "garage": "#d9a066",
    "fence": "#7a5230", "hedge": "#2f6b2a", "tree": "#2e8b3a", "pole": "#111111", "car": "#2255cc",
}
_ORDER = ("lawn", "path", "road", "sidewalk", "driveway", "marking", "hedge", "fence", "garage", "house", "car")


def render_map(world: dict, grids: dict[str, np.ndarray]) -> bytes:
    """PNG bytes of the plan: objects coloured by kind, occupancy, quadrants, hold-out, scale bar."""
    b = world["bounds"]
    size = b["x_max"] - b["x_min"]
    fig, ax = plt.subplots(figsize=(9, 9.6), dpi=110)
    ax.set_facecolor("#a9d18e")
    objs = sorted(world["objects"], key=lambda o: (_ORDER.index(o["kind"]) if o["kind"] in _ORDER else 99, o["id"]))
    for o in objs:
        k, p, d = o["kind"], o["pose"], o["dims"]
        col = KIND_COLOURS[k]
        if k == "house":
            for dx0, dy0, dx1, dy1 in d["parts"]:
                ax.add_patch(Rectangle((p["x"] + dx0, p["y"] + dy0), dx1 - dx0, dy1 - dy0,
                                       fc=col, ec="#5a2418", lw=0.4))
        elif k == "tree":
            ax.add_patch(Circle((p["x"], p["y"]), d["crown_radius_m"], fc=col, ec="#1b5222", lw=0.3, alpha=0.85))
        elif k == "pole":
            ax.add_patch(Circle((p["x"], p["y"]), max(0.35, size / 400), fc=col, ec="none"))
        elif k == "car":
            yaw = np.radians(p["yaw_deg"])
            L, W = d["length_m"], d["width_m"]
            c, s = np.cos(yaw), np.sin(yaw)
            x0 = p["x"] - (c * L - s * W) / 2
            y0 = p["y"] - (s * L + c * W) / 2
            ax.add_patch(Rectangle((x0, y0), L, W, angle=p["yaw_deg"], fc=col, ec="none"))
        else:
            ax.add_patch(Rectangle((p["x"] - d["size_x_m"] / 2, p["y"] - d["size_y_m"] / 2),
                                   d["size_x_m"], d["size_y_m"], fc=col, ec="none"))
    occ = grids["occupied"]
    overlay = np.zeros((*occ.T.shape, 4))
    overlay[occ.T] = (1.0, 0.0, 0.0, 0.22)
    ax.imshow(overlay, origin="lower", extent=(b["x_min"], b["x_max"], b["y_min"], b["y_max"]),
              interpolation="nearest", zorder=5)
    # quadrants: lines through the origin, the hold-out (top-left) hatched
    ax.axhline(0, color="white", lw=1.5, ls="--", zorder=6)
    ax.axvline(0, color="white", lw=1.5, ls="--", zorder=6)
    hx, hy = QUADRANT_SIGNS[HOLDOUT_QUADRANT]
    ax.add_patch(Rectangle((0, 0), hx * b["x_max"], hy * b["y_max"], fc="none", ec="#ffd400", lw=2.5,
                           hatch="//", zorder=6, alpha=0.6))
    for q, (sx, sy) in QUADRANT_SIGNS.items():
        split = world["quadrants"][q]["split"]
        ax.text(sx * size / 4, sy * size / 4, f"{q}\n{split}", ha="center", va="center", fontsize=13,
                weight="bold", color="#ffd400" if split == "holdout" else "white", zorder=7,
                bbox=dict(fc="black", alpha=0.45, ec="none"))
    # scale bar: a round length near a fifth of the map
    bar = float(10 ** np.floor(np.log10(size / 5)))
    bar *= 5 if size / 5 / bar >= 5 else (2 if size / 5 / bar >= 2 else 1)
    x0, y0 = b["x_min"] + size * 0.04, b["y_min"] + size * 0.04
    ax.add_patch(Rectangle((x0, y0), bar, size * 0.008, fc="black", ec="white", lw=1, zorder=8))
    ax.text(x0 + bar / 2, y0 + size * 0.015, f"{bar:g} m", ha="center", va="bottom", fontsize=10, zorder=8,
            bbox=dict(fc="white", alpha=0.7, ec="none"))
    ax.set_xlim(b["x_min"], b["x_max"])
    ax.set_ylim(b["y_min"], b["y_max"])
    ax.set_aspect("equal")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    n_house = sum(o["kind"] == "house" for o in world["objects"])
    n_tree = sum(o["kind"] == "tree" for o in world["objects"])
    ax.set_title(f"{world['preset']} world, seed {world['seed']}: {size:g} m square, {n_house} houses, "
                 f"{n_tree} trees; red = occupied at {world['flight_alt_m']:g} m", fontsize=10)
    handles = [Patch(fc=KIND_COLOURS[k], label=k) for k in ("road", "sidewalk", "house", "garage", "tree",
                                                            "hedge", "fence", "car", "pole", "lawn")]
    handles.append(Patch(fc=(1, 0, 0, 0.3), label="occupied cell"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=6, fontsize=8, frameon=False)
    fig.tight_layout()
    return png_bytes(fig)

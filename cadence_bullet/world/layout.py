"""Procedural suburban neighbourhood: streets, blocks, lots, houses, trees, cars, poles, parks.

``generate_objects(cfg, seed)`` returns the list of object dicts that ``world.json`` stores (see
:mod:`cadence_bullet.world.spec` for the schema). Everything is axis-aligned to the street grid,
as in AirSimNH. The street network always crosses at the origin so that every quadrant borders
streets; block sizes vary, and a smooth random density field makes some blocks tight rows of
two-storey houses with narrow gaps and others open lawns and parks, in every quadrant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cadence_bullet.config import WorldConfig
from cadence_bullet.world.grid import QUADRANT_SIGNS, QUADRANTS, quadrant_name

WALL_MATERIALS = ("brick_red", "brick_brown", "siding_white", "siding_blue", "siding_yellow",
                  "siding_grey", "stucco_beige")
ROOF_MATERIALS = ("shingle_dark", "shingle_red", "shingle_brown", "shingle_grey")
PAINT_MATERIALS = ("paint_red", "paint_blue", "paint_silver", "paint_black", "paint_white", "paint_green")
LEAF_MATERIALS = ("leaves_green", "leaves_light", "leaves_autumn")
TREE_SPECIES = ("deciduous", "conifer", "columnar", "small")
STOREY_M = 2.9
FOUNDATION_M = 0.3
CAR_DIMS_M = (4.5, 1.8, 1.5)  # length, width, height


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle in the world frame, metres."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    @property
    def cx(self) -> float:
        return 0.5 * (self.x0 + self.x1)

    @property
    def cy(self) -> float:
        return 0.5 * (self.y0 + self.y1)

    def dist_to(self, x: float, y: float) -> float:
        dx = max(self.x0 - x, 0.0, x - self.x1)
        dy = max(self.y0 - y, 0.0, y - self.y1)
        return math.hypot(dx, dy)


@dataclass(frozen=True)
class Street:
    """A straight street across the whole map: centre line at ``c`` on the given axis."""

    axis: str  # "x": runs along x (centre line y = c); "y": runs along y (centre line x = c)
    c: float
    width: float

    @property
    def sidewalk(self) -> float:
        return float(np.clip(0.18 * self.width, 1.5, 2.2))

    @property
    def lo(self) -> float:
        return self.c - self.width / 2

    @property
    def hi(self) -> float:
        return self.c + self.width / 2


def _r(v: float) -> float:
    """Round to millimetres so that world.json is short and exact."""
    return round(float(v), 3)


class _Builder:
    """Accumulates objects and keeps obstacle footprints for overlap checks."""

    def __init__(self, cfg: WorldConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self.half = cfg.size_m / 2
        self.objects: list[dict] = []
        self.blockers: list[Rect] = []  # house, garage and driveway footprints
        self.tree_discs: list[tuple[float, float, float]] = []  # x, y, crown radius

    # -- object constructors -------------------------------------------------------------
    def add(self, kind: str, x: float, y: float, dims: dict, material, yaw_deg: float = 0.0,
            z: float = 0.0) -> dict:
        obj = {"id": len(self.objects), "kind": kind,
               "pose": {"x": _r(x), "y": _r(y), "z": _r(z), "yaw_deg": _r(yaw_deg)},
               "dims": {k: (_r(v) if isinstance(v, (float, int)) and not isinstance(v, bool) else v)
                        for k, v in dims.items()},
               "material": material}
        self.objects.append(obj)
        return obj

    def flat(self, kind: str, r: Rect, material: str, z: float) -> None:
        if r.w <= 0.01 or r.h <= 0.01:
            return
        self.add(kind, r.cx, r.cy, {"size_x_m": r.w, "size_y_m": r.h}, material, z=z)

    def box_obj(self, kind: str, r: Rect, height: float, material) -> None:
        self.add(kind, r.cx, r.cy, {"size_x_m": r.w, "size_y_m": r.h, "height_m": height}, material)

    def inside(self, x: float, y: float, pad: float = 0.0) -> bool:
        return -self.half + pad <= x <= self.half - pad and -self.half + pad <= y <= self.half - pad

    def tree_fits(self, x: float, y: float, crown_r: float) -> bool:
        if not self.inside(x, y, pad=crown_r):
            return False
        if any(b.dist_to(x, y) < crown_r + 0.3 for b in self.blockers):
            return False
        return all(math.hypot(x - tx, y - ty) > 0.7 * (crown_r + tr) for tx, ty, tr in self.tree_discs)

    def tree(self, x: float, y: float, species: str | None = None, max_crown_r: float = 3.5,
             check: bool = True) -> bool:
        """Add a tree of a random species; returns False when it would not fit."""
        rng, alt = self.rng, self.cfg.flight_alt_m
        species = species or str(rng.choice(TREE_SPECIES, p=[0.45, 0.25, 0.12, 0.18]))
        if species == "deciduous":
            crown_r = rng.uniform(2.0, 3.5)
            crown_h = crown_r * rng.uniform(1.6, 2.4)
            base = rng.uniform(1.8, 3.2)
        elif species == "conifer":
            crown_r = rng.uniform(1.5, 2.8)
            crown_h = rng.uniform(5.0, 10.0)
            base = rng.uniform(0.8, 2.0)
        elif species == "columnar":
            crown_r = rng.uniform(0.9, 1.5)
            crown_h = rng.uniform(6.0, 11.0)
            base = rng.uniform(1.2, 2.2)
        else:  # small ornamental tree
            crown_r = rng.uniform(1.2, 2.0)
            crown_h = crown_r * rng.uniform(1.5, 2.0)
            base = rng.uniform(1.5, 2.2)
        scale = min(1.0, max_crown_r / crown_r)
        crown_r *= scale
        # every tree is an obstacle at flight altitude: its top clears the flight slab
        crown_h = max(crown_h, alt + self.cfg.vertical_margin_m + 0.8 - base)
        if check and not self.tree_fits(x, y, crown_r):
            return False
        leaves = "leaves_dark" if species == "conifer" else str(rng.choice(LEAF_MATERIALS, p=[0.6, 0.25, 0.15]))
        self.add("tree", x, y, {"species": species, "height_m": base + crown_h, "crown_radius_m": crown_r,
                                "crown_base_m": base, "trunk_radius_m": rng.uniform(0.12, 0.28)},
                 {"bark": "bark", "leaves": leaves}, yaw_deg=float(rng.uniform(0, 360)))
        self.tree_discs.append((x, y, crown_r))
        return True

    def car(self, x: float, y: float, yaw_deg: float) -> None:
        length, width, height = CAR_DIMS_M
        s = self.rng.uniform(0.9, 1.1)
        if not self.inside(x, y, pad=length * s / 2 + 0.1):
            return
        self.add("car", x, y, {"length_m": length * s, "width_m": width * s, "height_m": height * s},
                 {"paint": str(self.rng.choice(PAINT_MATERIALS)), "glass": "car_glass"}, yaw_deg=yaw_deg)


def _street_centres(rng: np.random.Generator, cfg: WorldConfig) -> list[tuple[float, float]]:
    """Centre lines and widths of the streets along one axis, always including one through 0."""
    half = cfg.size_m / 2
    w0 = rng.uniform(cfg.street_width_min_m, cfg.street_width_max_m)
    lines = [(0.0, w0)]
    for sign in (1.0, -1.0):
        pos, w_prev = 0.0, w0
        while True:
            block = rng.uniform(cfg.block_min_m, cfg.block_max_m)
            w = rng.uniform(cfg.street_width_min_m, cfg.street_width_max_m)
            c = pos + sign * (w_prev / 2 + block + w / 2)
            if abs(c) + w / 2 > half - 0.5 * cfg.block_min_m:
                break
            lines.append((c, w))
            pos, w_prev = c, w
    return sorted(lines)


def _intervals(streets: list[Street], half: float) -> list[tuple[float, float]]:
    """Free intervals between consecutive streets (and the map edges) along one axis."""
    edges = [-half] + [e for s in streets for e in (s.lo, s.hi)] + [half]
    return [(edges[i], edges[i + 1]) for i in range(0, len(edges), 2) if edges[i + 1] - edges[i] > 0.5]


def _density_field(rng: np.random.Generator, half: float):
    """A smooth random field in [0, 1]: high values are tight rows of houses."""
    k = 5
    centres = rng.uniform(-half, half, size=(k, 2))
    sigmas = rng.uniform(0.25, 0.5, size=k) * half
    weights = rng.uniform(0.5, 1.0, size=k)

    def f(x: float, y: float) -> float:
        d2 = ((centres - (x, y)) ** 2).sum(1)
        v = float((weights * np.exp(-d2 / (2 * sigmas**2))).sum())
        return min(1.0, v)

    return f


def generate_objects(cfg: WorldConfig, seed: int) -> list[dict]:
    """Lay out the neighbourhood for ``cfg`` under ``seed``; returns world.json's object list."""
    rng = np.random.default_rng(seed)
    b = _Builder(cfg, rng)
    half = b.half
    xs = [Street("y", c, w) for c, w in _street_centres(rng, cfg)]  # run north-south
    ys = [Street("x", c, w) for c, w in _street_centres(rng, cfg)]  # run east-west
    _lay_streets(b, xs, ys)
    density = _density_field(rng, half)

    blocks = [Rect(x0, y0, x1, y1) for x0, x1 in _intervals(xs, half) for y0, y1 in _intervals(ys, half)]
    kinds = []
    for blk in blocks:
        u = rng.random()
        if min(blk.w, blk.h) < 12.0:
            kinds.append("strip")
        elif u < cfg.park_fraction:
            kinds.append("park")
        elif u < cfg.park_fraction + cfg.field_fraction:
            kinds.append("field")
        else:
            kinds.append("dense" if rng.random() < density(blk.cx, blk.cy) else "suburban")
    # every quadrant holds houses: turn its largest block into housing if none is
    for q in QUADRANTS:
        idx = [i for i, blk in enumerate(blocks) if quadrant_name(blk.cx, blk.cy) == q]
        if idx and not any(kinds[i] in ("dense", "suburban") for i in idx):
            big = max(idx, key=lambda i: blocks[i].w * blocks[i].h)
            kinds[big] = "suburban"
    # and the map has at least one park when parks are asked for
    if cfg.park_fraction > 0 and "park" not in kinds:
        cand = [i for i, k in enumerate(kinds) if k in ("dense", "suburban")
                and sum(kinds[j] in ("dense", "suburban") for j in range(len(kinds))
                        if quadrant_name(blocks[j].cx, blocks[j].cy) == quadrant_name(blocks[i].cx, blocks[i].cy)) > 1]
        if cand:
            kinds[int(rng.choice(cand))] = "park"

    for blk, kind in zip(blocks, kinds, strict=True):
        if kind in ("dense", "suburban", "strip"):
            # the block's own lawn: no ground plane under the whole map, so no pixel is drawn twice
            b.flat("lawn", blk, "grass", 0.0)
        if kind in ("dense", "suburban"):
            _lay_housing_block(b, blk, dense=kind == "dense")
    # trees go in after every house so that the overlap check sees all of them
    for blk, kind in zip(blocks, kinds, strict=True):
        if kind == "park":
            _lay_park(b, blk)
        elif kind == "field":
            _lay_field(b, blk)
        elif kind == "strip":
            _lay_strip(b, blk)
    _lay_street_furniture(b, xs, ys)
    _ensure_trees_everywhere(b)
    b.objects.sort(key=lambda o: o["id"])
    return b.objects


def _ensure_trees_everywhere(b: _Builder) -> None:
    """Every quadrant holds at least three trees (small maps may otherwise have none in one)."""
    for q in QUADRANTS:
        have = sum(1 for o in b.objects if o["kind"] == "tree" and quadrant_name(o["pose"]["x"], o["pose"]["y"]) == q)
        sx, sy = (float(v) for v in QUADRANT_SIGNS[q])
        for _ in range(400):
            if have >= 3:
                break
            x, y = sx * b.rng.uniform(1.0, b.half), sy * b.rng.uniform(1.0, b.half)
            if b.tree(x, y, species="small", max_crown_r=1.6):
                have += 1


def _lay_streets(b: _Builder, xs: list[Street], ys: list[Street]) -> None:
    """Asphalt, sidewalks, dashed centre lines and crosswalks for both street families."""
    half = b.half
    for fam, cross in ((xs, ys), (ys, xs)):
        for s in fam:
            sw = s.sidewalk
            road = (s.lo + sw, s.hi - sw)
            if s.axis == "y":
                b.flat("road", Rect(road[0], -half, road[1], half), "asphalt", 0.02)
            else:
                b.flat("road", Rect(-half, road[0], half, road[1]), "asphalt", 0.02)
            # sidewalks and markings are split at the crossing streets
            edges = [-half] + [e for t in cross for e in (t.lo, t.hi)] + [half]
            for i in range(0, len(edges), 2):
                a0, a1 = edges[i], edges[i + 1]
                if a1 - a0 <= 0.5:
                    continue
                for lo, hi in ((s.lo, s.lo + sw), (s.hi - sw, s.hi)):
                    r = Rect(lo, a0, hi, a1) if s.axis == "y" else Rect(a0, lo, a1, hi)
                    b.flat("sidewalk", r, "concrete", 0.15)
                # dashed centre line, 3 m dashes every 9 m, clear of the intersections
                t = a0 + (4.0 if i > 0 else 1.0)
                while t + 3.0 < a1 - (4.0 if i + 2 < len(edges) - 1 else 1.0):
                    r = (Rect(s.c - 0.075, t, s.c + 0.075, t + 3.0) if s.axis == "y"
                         else Rect(t, s.c - 0.075, t + 3.0, s.c + 0.075))
                    b.flat("marking", r, "paint_marking", 0.03)
                    t += 9.0
            # zebra crosswalk on each approach to every intersection
            for t in cross:
                for edge, out in ((t.lo, -1.0), (t.hi, 1.0)):
                    a = edge + out * 0.5
                    a_far = a + out * 3.0
                    lo_a, hi_a = min(a, a_far), max(a, a_far)
                    u = road[0] + 0.3
                    while u + 0.5 <= road[1] - 0.3:
                        r = Rect(u, lo_a, u + 0.5, hi_a) if s.axis == "y" else Rect(lo_a, u, hi_a, u + 0.5)
                        if b.inside(r.cx, r.cy):
                            b.flat("marking", r, "paint_marking", 0.03)
                        u += 1.0


def _lot_rect(front: str, blk: Rect, u0: float, v0: float, u1: float, v1: float) -> Rect:
    """Map lot-local (u along the street, v away from the street) to a world rectangle."""
    if front == "S":
        return Rect(blk.x0 + u0, blk.y0 + v0, blk.x0 + u1, blk.y0 + v1)
    if front == "N":
        return Rect(blk.x0 + u0, blk.y1 - v1, blk.x0 + u1, blk.y1 - v0)
    if front == "W":
        return Rect(blk.x0 + v0, blk.y0 + u0, blk.x0 + v1, blk.y0 + u1)
    return Rect(blk.x1 - v1, blk.y0 + u0, blk.x1 - v0, blk.y0 + u1)  # "E"


_FRONT_YAW = {"S": 270.0, "N": 90.0, "W": 180.0, "E": 0.0}


def _lay_housing_block(b: _Builder, blk: Rect, dense: bool) -> None:
    rng, half = b.rng, b.half
    # lots front onto streets, never onto the map edge
    street_side = {"S": blk.y0 > -half + 0.5, "N": blk.y1 < half - 0.5,
                   "W": blk.x0 > -half + 0.5, "E": blk.x1 < half - 0.5}
    opts_x = [f for f in ("S", "N") if street_side[f]]
    opts_y = [f for f in ("W", "E") if street_side[f]]
    along_x = (blk.w >= blk.h and bool(opts_x)) or not opts_y
    fronts = (opts_x or ["S"]) if along_x else opts_y
    length, depth = (blk.w, blk.h) if along_x else (blk.h, blk.w)
    min_depth = 11.0 if dense else 14.0
    if len(fronts) == 2 and depth >= 2 * min_depth:
        rows = [(fronts[0], depth / 2), (fronts[1], depth / 2)]
    else:
        rows = [(fronts[int(rng.integers(len(fronts)))], depth)]
    for front, lot_depth in rows:
        # split the street frontage into lots of random widths
        widths = []
        lw_lo, lw_hi = (9.0, 13.0) if dense else (14.0, 22.0)
        rest = length
        while rest > 0:
            w = rng.uniform(lw_lo, lw_hi)
            if rest - w < lw_lo:
                w = rest
            widths.append(w)
            rest -= w
        u = 0.0
        for w in widths:
            _lay_lot(b, blk, front, u, w, lot_depth, dense)
            u += w


def _lay_lot(b: _Builder, blk: Rect, front: str, u: float, lw: float, ld: float, dense: bool) -> None:
    rng = b.rng
    L = lambda u0, v0, u1, v1: _lot_rect(front, blk, u + u0, v0, u + u1, v1)  # noqa: E731
    gap = rng.uniform(0.8, 2.0) if dense else rng.uniform(2.5, 5.0)
    setback = rng.uniform(2.5, 4.0) if dense else rng.uniform(3.5, 6.5)
    garage_w = 3.6 if (not dense or rng.random() < 0.3) and lw - 2 * gap - 3.6 >= 7.0 and rng.random() < 0.7 else 0.0
    hw = lw - 2 * gap - garage_w
    hd = min(rng.uniform(8.0, 13.0), ld - setback - 2.5)
    if hw < 5.0 or hd < 5.0:
        # too small a lot for a house: lawn with a tree
        c = L(0, 0, lw, ld)
        b.tree(c.cx, c.cy, max_crown_r=min(lw, ld) / 2)
        return
    left = rng.random() < 0.5  # garage on the left or the right of the house
    hu0 = gap + (garage_w if left else 0.0)
    parts_local = []
    if rng.random() < 0.35 and hd >= 8.0 and hw >= 8.0:  # L-shaped: main wing plus a rear wing
        d1 = hd * rng.uniform(0.5, 0.65)
        ww = hw * rng.uniform(0.4, 0.6)
        parts_local.append((hu0, setback, hu0 + hw, setback + d1))
        wu0 = hu0 if rng.random() < 0.5 else hu0 + hw - ww
        parts_local.append((wu0, setback + d1, wu0 + ww, setback + hd))
    else:
        parts_local.append((hu0, setback, hu0 + hw, setback + hd))
    parts = [L(*p) for p in parts_local]
    storeys = 2 if rng.random() < (0.6 if dense else 0.45) else 1
    wall_h = STOREY_M * storeys + FOUNDATION_M
    roof = "gable" if rng.random() < 0.6 else "hip"
    span = min(min(p.w, p.h) for p in parts)
    roof_h = max(span * rng.uniform(0.3, 0.45), 2.2)
    x0 = min(p.x0 for p in parts)
    y0 = min(p.y0 for p in parts)
    x1 = max(p.x1 for p in parts)
    y1 = max(p.y1 for p in parts)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    b.add("house", cx, cy,
          {"parts": [[_r(p.x0 - cx), _r(p.y0 - cy), _r(p.x1 - cx), _r(p.y1 - cy)] for p in parts],
           "wall_height_m": wall_h, "roof_height_m": roof_h, "roof": roof, "storeys": storeys},
          {"walls": str(rng.choice(WALL_MATERIALS)), "roof": str(rng.choice(ROOF_MATERIALS))},
          yaw_deg=_FRONT_YAW[front])
    b.blockers.extend(parts)

    # garage with a driveway to the street, or a driveway beside the house
    drive = None
    if garage_w > 0:
        gu0 = gap if left else gap + hw
        garage = L(gu0, setback, gu0 + garage_w, setback + 6.0)
        b.box_obj("garage", garage, 2.8, {"walls": "siding_white" if rng.random() < 0.5 else "siding_grey",
                                          "roof": "roof_flat"})
        b.blockers.append(garage)
        drive = L(gu0 + 0.3, 0.0, gu0 + garage_w - 0.3, setback)
    elif not dense and gap >= 3.2:
        du0 = 0.2 if left else lw - 3.0
        drive = L(du0, 0.0, du0 + 2.8, setback + 5.0)
    if drive is not None:
        b.flat("driveway", drive, "concrete", 0.03)
        b.blockers.append(drive)
        if rng.random() < 0.5 and (drive.h if front in "NS" else drive.w) >= 5.0:
            yaw = 90.0 if front in "NS" else 0.0
            along = drive.h if front in "NS" else drive.w
            off = min(along / 2, 3.0)
            if front == "S":
                b.car(drive.cx, drive.y0 + off, yaw)
            elif front == "N":
                b.car(drive.cx, drive.y1 - off, yaw + 180)
            elif front == "W":
                b.car(drive.x0 + off, drive.cy, yaw)
            else:
                b.car(drive.x1 - off, drive.cy, yaw + 180)

    # fences or hedges along the back and one side of some lots
    if rng.random() < 0.4:
        hedge = rng.random() < 0.5
        kind = "hedge" if hedge else "fence"
        t = rng.uniform(0.6, 0.9) if hedge else 0.08
        h = rng.uniform(1.0, 2.0) if hedge else rng.uniform(1.1, 1.8)
        mat = "hedge" if hedge else "wood_fence"
        back = L(0.3, ld - 0.1 - t, lw - 0.3, ld - 0.1)
        b.box_obj(kind, back, h, mat)
        side_u = lw - 0.1 - t if rng.random() < 0.5 else 0.1
        side = L(side_u, setback + 1.0, side_u + t, ld - 0.2 - t)
        if (side.h if front in "NS" else side.w) > 1.0 and b.blockers and all(
                not _overlap(side, p) for p in parts):
            b.box_obj(kind, side, h, mat)

    # trees in the back yard and sometimes the front yard
    back_v0 = setback + hd + 1.0
    if ld - back_v0 > 2.5:
        for _ in range(int(rng.integers(1, 4))):
            r = L(1.0, back_v0, lw - 1.0, ld - 1.0)
            b.tree(rng.uniform(r.x0, r.x1), rng.uniform(r.y0, r.y1), max_crown_r=max(1.2, ld - back_v0))
    if setback >= 4.0 and rng.random() < 0.3:
        r = L(1.0, 1.0, lw - 1.0, setback - 1.0)
        b.tree(rng.uniform(r.x0, r.x1), rng.uniform(r.y0, r.y1), species="small", max_crown_r=setback - 1.0)


def _overlap(a: Rect, c: Rect) -> bool:
    return a.x0 < c.x1 and c.x0 < a.x1 and a.y0 < c.y1 and c.y0 < a.y1


def _lay_park(b: _Builder, blk: Rect) -> None:
    rng = b.rng
    b.flat("lawn", blk, "grass_park", 0.01)
    # a footpath across the park
    if blk.w >= blk.h:
        path = Rect(blk.x0, blk.cy - 1.0, blk.x1, blk.cy + 1.0)
    else:
        path = Rect(blk.cx - 1.0, blk.y0, blk.cx + 1.0, blk.y1)
    b.flat("path", path, "gravel", 0.02)
    b.blockers.append(path)
    # clusters of trees with open lawn between them
    n_clusters = max(1, int(blk.w * blk.h / 300))
    for _ in range(n_clusters):
        cx, cy = rng.uniform(blk.x0 + 3, blk.x1 - 3), rng.uniform(blk.y0 + 3, blk.y1 - 3)
        for _ in range(int(rng.integers(4, 11))):
            x, y = cx + rng.normal(0, 6.0), cy + rng.normal(0, 6.0)
            if blk.x0 + 1 < x < blk.x1 - 1 and blk.y0 + 1 < y < blk.y1 - 1:
                b.tree(x, y)


def _lay_field(b: _Builder, blk: Rect) -> None:
    rng = b.rng
    b.flat("lawn", blk, "grass_field", 0.01)
    for _ in range(int(rng.integers(2, 7))):
        b.tree(rng.uniform(blk.x0 + 2, blk.x1 - 2), rng.uniform(blk.y0 + 2, blk.y1 - 2))


def _lay_strip(b: _Builder, blk: Rect) -> None:
    """A block too thin for houses: a row of trees."""
    rng = b.rng
    along_x = blk.w >= blk.h
    t, end = (blk.x0 + 2, blk.x1 - 2) if along_x else (blk.y0 + 2, blk.y1 - 2)
    while t < end:
        if rng.random() < 0.6:
            x, y = (t, blk.cy) if along_x else (blk.cx, t)
            b.tree(x, y, max_crown_r=max(1.0, min(blk.w, blk.h) / 2))
        t += rng.uniform(5.0, 10.0)


def _lay_street_furniture(b: _Builder, xs: list[Street], ys: list[Street]) -> None:
    """Street trees, lamp poles and parked cars along every street segment."""
    rng, half = b.rng, b.half
    for fam, cross in ((xs, ys), (ys, xs)):
        for s in fam:
            sw = s.sidewalk
            edges = [-half] + [e for t in cross for e in (t.lo, t.hi)] + [half]
            for i in range(0, len(edges), 2):
                a0, a1 = edges[i] + 2.0, edges[i + 1] - 2.0
                if a1 - a0 < 4.0:
                    continue
                for side in (-1.0, 1.0):
                    walk = s.c + side * (s.width / 2 - sw / 2)   # sidewalk centre line
                    kerb = s.c + side * (s.width / 2 - sw - 1.1)  # parking lane centre
                    pt = (lambda a, off: (off, a)) if s.axis == "y" else (lambda a, off: (a, off))
                    # lamp poles on one side only, every 25-35 m
                    if side > 0:
                        a = a0 + rng.uniform(2.0, 10.0)
                        while a < a1:
                            x, y = pt(a, s.c + side * (s.width / 2 - sw + 0.35))
                            if b.inside(x, y, pad=0.5):
                                b.add("pole", x, y, {"height_m": rng.uniform(6.0, 8.0), "radius_m": 0.1},
                                      "metal", yaw_deg=(180.0 if side > 0 else 0.0) + (90.0 if s.axis == "x" else 0.0))
                            a += rng.uniform(25.0, 35.0)
                    # street trees on the sidewalk
                    a = a0 + rng.uniform(3.0, 12.0)
                    while a < a1 - 2.0:
                        if rng.random() < 0.7:
                            x, y = pt(a, walk)
                            b.tree(x, y, max_crown_r=3.0)
                        a += rng.uniform(8.0, 14.0)
                    # parked cars, clear of the intersections
                    a = a0 + 6.0
                    while a < a1 - 6.0:
                        if rng.random() < 0.25:
                            x, y = pt(a, kerb)
                            if b.inside(x, y, pad=3.0):
                                yaw = (90.0 if s.axis == "y" else 0.0) + (180.0 if rng.random() < 0.5 else 0.0)
                                b.car(x, y, yaw)
                        a += 6.5

"""An expert that plans on the map as far as the drone has seen it (issue 16's local-view expert).

A* on the whole map (:class:`~cadence_bullet.data.planning.Planner`) chooses moves from cells the
drone has never looked at, so a policy that sees a 90-degree depth view cannot tell its choices
apart. The seen-map expert is the classic optimistic planner of exploration (Koenig and
Likhachev's "freespace assumption"): every cell the drone has not seen counts as free, every
step into a seen cell is what the drone's motion model says, and the plan is redone when a step
it relied on turns out blocked. Its optimal actions depend only on what the drone's sensors have
shown along its own flight, so they are labels a policy with a memory of its views could follow.

What is seen from a state (:func:`visible_cells`): the camera's horizontal field of view at flight
altitude, ray-marched on the occupancy grid up to the camera's range, each ray ending at the
first occupied cell (which is seen), and the distance sensor's forward, right and left rays up to
its range.
"""

from __future__ import annotations

import math

import numpy as np

from cadence_bullet.data.planning import Planner, plan_steps
from cadence_bullet.world.motion import HEADING_STEP, GridMotion

_SAMPLES_PER_CELL = 3  # ray-march points per cell length: a ray cannot step over a cell's corner by more


def visible_cells(occupied: np.ndarray, ix: int, iy: int, heading: int, hfov_deg: float, camera_range_cells: float,
                  sensor_range_cells: float) -> np.ndarray:
    """Flat indices (ix * n + iy) of the cells seen from the centre of cell (ix, iy) facing
    ``heading`` (index 0..3, 0 faces +x, counter-clockwise positive).

    Args:
        occupied: (n, n) bool, indexed [ix, iy].
        hfov_deg: the camera's horizontal field of view, degrees.
        camera_range_cells, sensor_range_cells: the camera's and the distance sensor's ranges, cells.

    Returns:
        (k,) int64 unique flat indices: every cell a ray crosses up to and including the first
        occupied one (or the range, or the map's edge); the drone's own cell included.
    """
    n = occupied.shape[0]
    yaw = math.radians(90.0 * heading)
    # one ray per half a cell of arc at the camera's range: no cell within it falls between two rays
    n_rays = max(3, int(math.ceil(math.radians(hfov_deg) * camera_range_cells * 2)) + 1)
    half = math.radians(hfov_deg) / 2
    angles = np.concatenate([yaw + np.linspace(-half, half, n_rays), yaw + np.array([0.0, -math.pi / 2, math.pi / 2])])
    ranges = np.concatenate([np.full(n_rays, camera_range_cells), np.full(3, sensor_range_cells)])
    n_samples = int(math.ceil(ranges.max() * _SAMPLES_PER_CELL)) + 1
    t = np.arange(n_samples) / _SAMPLES_PER_CELL  # (S,) cells along the ray
    x = ix + 0.5 + np.cos(angles)[:, None] * t
    y = iy + 0.5 + np.sin(angles)[:, None] * t
    cx, cy = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    inside = (cx >= 0) & (cx < n) & (cy >= 0) & (cy < n) & (t[None, :] <= ranges[:, None])
    hit = np.zeros_like(inside)
    hit[inside] = occupied[cx[inside], cy[inside]]
    # a sample is seen while the ray is inside and no earlier sample hit: the first hit itself is seen
    blocked_before = np.cumsum(hit, axis=1) - hit > 0
    outside_before = np.cumsum(~inside, axis=1) > 0
    seen = ~blocked_before & ~outside_before
    return np.unique(cx[seen] * n + cy[seen])


class SeenMap:
    """What the seen-map expert knows of one world: its true motion model and what is visible from
    each state (remembered: the world does not change). :meth:`flight` starts one flight's plan.

    Args:
        motion: the world's true motion model (its ``step_free`` is the drone's own).
        goal_radius_m: as :class:`~cadence_bullet.data.planning.Planner`'s.
        hfov_deg, camera_range_m, sensor_range_m: what the drone sees (:func:`visible_cells`).
    """

    def __init__(self, motion: GridMotion, goal_radius_m: float, hfov_deg: float, camera_range_m: float,
                 sensor_range_m: float):
        self.motion = motion
        self.goal_radius_m = float(goal_radius_m)
        res = motion.grid_res_m
        self.view = (float(hfov_deg), camera_range_m / res, sensor_range_m / res)
        self._visible: dict[int, np.ndarray] = {}
        n = motion.n
        # the cell each step lands on, per (heading, ix, iy); -1 off the map (a step there is always known)
        ix, iy = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        self.dest = np.stack([np.where((0 <= ix + dx) & (ix + dx < n) & (0 <= iy + dy) & (iy + dy < n),
                                       (ix + dx) * n + (iy + dy), -1) for dx, dy in HEADING_STEP])

    def visible(self, ix: int, iy: int, heading: int) -> np.ndarray:
        """:func:`visible_cells` from this state on this world."""
        s = int(self.motion.state_index(ix, iy, heading))
        if s not in self._visible:
            self._visible[s] = visible_cells(self.motion.occupied, ix, iy, heading, *self.view)
        return self._visible[s]

    def flight(self, target: tuple[int, int]) -> SeenMapFlight:
        """A new flight to ``target`` (tx, ty), nothing seen yet."""
        return SeenMapFlight(self, target)


class SeenMapFlight:
    """The optimistic planner along one flight: :meth:`observe` each state the drone perceives
    from, then ask :meth:`optimal_motions` there.

    The plan is redone only when a step of its shortest paths from the state asked about has
    become blocked (:func:`~cadence_bullet.data.planning.plan_steps`): where those paths stand,
    the plan's motions still reach the goal in the actions it counted. A newly seen obstacle can
    also stop a long move short at a better cell, which only a new plan would find; the motions
    given are then one optimal set short of a few ties (measured against replanning at every
    step: tests/nav/test_perceived_map.py)."""

    def __init__(self, seen_map: SeenMap, target: tuple[int, int]):
        self.map = seen_map
        self.target = (int(target[0]), int(target[1]))
        n = seen_map.motion.n
        self.seen = np.zeros(n * n, bool)
        """(n * n,) bool, flat [ix * n + iy]: the cells seen so far."""
        self.replans = 0
        self._ctg: np.ndarray | None = None
        self._table: np.ndarray | None = None
        self._optimistic = None

    def observe(self, ix: int, iy: int, heading: int) -> None:
        """The drone perceives from (ix, iy, heading): what it sees joins the map."""
        cells = self.map.visible(ix, iy, heading)
        self.seen[cells] = True

    def optimistic_step_free(self) -> np.ndarray:
        """(4, n, n) bool: the drone's free steps where their cell is seen, every step into an
        unseen cell free (steps off the map stay blocked)."""
        dest = self.map.dest
        return self.map.motion.step_free | ((dest >= 0) & ~self.seen[np.maximum(dest, 0)])

    def optimal_motions(self, ix: int, iy: int, heading: int) -> np.ndarray:
        """(n_motion,) bool: the motions that start a shortest path to the goal on the optimistic
        map from this state (:meth:`observe` it first). All False at the goal, or where even the
        optimistic map has no way there."""
        motion = self.map.motion
        s = int(motion.state_index(ix, iy, heading))
        if self._ctg is not None and self._ctg[s] > 0:
            h, x, y = plan_steps(self._optimistic, self._table, self._ctg, s).T
            dest = self.map.dest[h, x, y]
            if (self.seen[dest] & ~motion.step_free[h, x, y]).any():  # a step of the plan is now blocked
                self._ctg = None
        if self._ctg is None:
            self._optimistic = motion.with_step_free(self.optimistic_step_free())
            planner = Planner(self._optimistic, motion.grid_res_m, self.map.goal_radius_m)
            self._table, self._ctg = planner.table, planner.cost_to_go(self.target)
            self.replans += 1
        ctg = self._ctg
        if ctg[s] <= 0:
            return np.zeros(self._table.shape[0], bool)
        return ctg[self._table[:, s]] == ctg[s] - 1


_WORKER_MAP: SeenMap | None = None  # the seen map forked workers label on (set before the fork)


def _label_flight(job: tuple) -> np.ndarray:
    target, states = job
    flight = _WORKER_MAP.flight(target)
    out = []
    for ix, iy, heading in states:
        flight.observe(ix, iy, heading)
        out.append(flight.optimal_motions(ix, iy, heading))
    return np.array(out, bool).reshape(len(states), -1)


def label_flights(seen_map: SeenMap, flights: list[tuple[tuple[int, int], list]], workers: int = 1) -> list:
    """The seen-map expert's optimal motions along whole flights, as :meth:`SeenMapFlight.observe`
    then :meth:`~SeenMapFlight.optimal_motions` at each state would give them.

    Args:
        flights: (target (tx, ty), [(ix, iy, heading), ...] the states in flight order) per flight.
        workers: processes to share the flights out over (forked: numpy only; the result is the
            same for any count).

    Returns:
        one (len(states), n_motion) bool array per flight, in order.
    """
    global _WORKER_MAP
    if workers <= 1 or len(flights) < 2:
        _WORKER_MAP = seen_map
        try:
            return [_label_flight(f) for f in flights]
        finally:
            _WORKER_MAP = None
    import multiprocessing

    _WORKER_MAP = seen_map
    try:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            return pool.map(_label_flight, flights, chunksize=max(1, len(flights) // (8 * workers)))
    finally:
        _WORKER_MAP = None

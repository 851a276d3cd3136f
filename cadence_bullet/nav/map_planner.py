"""The classical pipeline on the perceived map: A* over the map a flight has built from its own
depth (``nav.perceived_map``), unknown cells taken for free, replanned when the plan runs into a
cell the map has since found occupied.

It is the seen-map expert's planner (:mod:`cadence_bullet.data.seen_map`) with the true
occupancy of the cells seen replaced by what the depth maps showed: with the rendered depth it
measures what a local view with a perfect memory of its depth is worth, with a network's estimate
at each width what that width is worth to a mapper. It reads the episode's map and the drone's
motion rules (the move magnitudes), never the world's occupancy.
"""

from __future__ import annotations

import weakref

import numpy as np

from cadence_bullet.data.planning import Planner, plan_steps
from cadence_bullet.nav.perceived_map import OCCUPIED, PerceivedMap
from cadence_bullet.world.grid import goal_offsets
from cadence_bullet.world.motion import HEADING_STEP, GridMotion, move_heading, steps_from_free


class PerceivedMapPlan:
    """The optimistic plan of one flight over its :class:`PerceivedMap`.

    Args:
        perceived: the episode's map (it changes as the flight goes on; the plan follows it).
        magnitudes_m: the drone's move magnitudes, metres.
        goal_radius_m: as :class:`~cadence_bullet.data.planning.Planner`'s.
    """

    def __init__(self, perceived: PerceivedMap, magnitudes_m: tuple[float, ...], goal_radius_m: float):
        self.map = perceived
        self.magnitudes_m = tuple(magnitudes_m)
        self.goal_radius_m = float(goal_radius_m)
        self.replans = 0
        self._ctg: np.ndarray | None = None
        self._table: np.ndarray | None = None
        self._motion: GridMotion | None = None

    def _replan(self) -> None:
        g = self.map.geometry
        occupied = self.map.world_state() == OCCUPIED
        self._motion = GridMotion(occupied, g.res_m, self.magnitudes_m, step_free=steps_from_free(~occupied))
        planner = Planner(self._motion, g.res_m, self.goal_radius_m)
        self._table, self._ctg = planner.table, planner.cost_to_go(self.map.target)
        self.replans += 1

    def optimal_motions(self, ix: int, iy: int, heading: int) -> np.ndarray:
        """(n_motion,) bool: the motions that start a shortest path to the goal on the optimistic
        map from this state; replanned first where a step of the plan's shortest paths from here
        (:func:`~cadence_bullet.data.planning.plan_steps`) now enters an occupied cell (otherwise
        the plan still reaches the goal in the actions it counted; as for the seen-map expert, a
        new obstacle that stops a long move short at a better cell is seen only by a new plan). All
        False at the goal, or where even the optimistic map has no way there."""
        if self._ctg is not None:
            s = int(self._motion.state_index(ix, iy, heading))
            if self._ctg[s] > 0:
                h, x, y = plan_steps(self._motion, self._table, self._ctg, s).T
                dx, dy = np.array(HEADING_STEP)[h].T
                if (self.map.world_state()[x + dx, y + dy] == OCCUPIED).any():
                    self._ctg = None
        if self._ctg is None:
            self._replan()
        s = int(self._motion.state_index(ix, iy, heading))
        ctg = self._ctg
        if ctg[s] <= 0:
            return np.zeros(self._table.shape[0], bool)
        return ctg[self._table[:, s]] == ctg[s] - 1


class PerceivedMapPlannerPolicy:
    """A baseline policy (``predict(obs)``) that flies :class:`PerceivedMapPlan` on the env's
    episode map (the env needs ``nav.map_in_obs``): the lowest-index optimal motion, at the env's
    first width (its largest); a motion that moves nothing is taken where no way is known.

    Args:
        env: a :class:`~cadence_bullet.nav.env.CadenceNavEnv` with the map on.
    """

    def __init__(self, env):
        if not env.nav.map_in_obs:
            raise ValueError("the perceived-map planner needs nav.map_in_obs")
        self.env = env
        self._plans: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # episode map -> its plan

    def predict(self, obs, deterministic: bool = True):
        e = self.env.episode
        plan = self._plans.get(e.map)
        if plan is None:
            plan = self._plans[e.map] = PerceivedMapPlan(e.map, self.env.cfg.drone.move_magnitudes_m,
                                                         self.env.cfg.paths.goal_radius_m)
        motions = plan.optimal_motions(e.ix, e.iy, e.heading)
        return (int(np.flatnonzero(motions)[0]) if motions.any() else 0), None


class PerceivedRoute:
    """The first moves of the shortest route to the goal on the optimistic perceived map: the
    observation's ``plan`` part (``nav.map_plan_in_obs``), a global planner's hint beside the local
    policy as in Active Neural SLAM (Chaplot et al. 2020).

    The route is a cell-to-cell one: D, the fewest 4-connected cell steps from each cell to the goal
    disk through the cells the map does not hold occupied (unknown cells taken for free, the cells
    the drone has stood in free whatever the frames said). A move is on the route where it gains
    the most, D(here) - D(where it ends), of all moves, provided it gains at all; where none does
    (the route starts behind the drone), both rotations are. Each move ends where it would on the
    map: the last free cell of its run before an occupied one. It reads only the episode's map and
    the drone's motion rules, never the world's occupancy.

    D is computed again only where the map has changed in a way that can change the answer: a
    newly occupied cell nearer the goal than the drone (D below D(here): every cell of a route from
    here, and of the route from a better move's end, lies there), or a newly free cell.

    Args:
        perceived: the episode's map.
        motion_kinds: each motion action's kind (``world.motion.Action.kind``), in index order.
        motion_cells: (n_motion,) cells each motion asks for (0 for the rotations).
        goal_radius_cells: the goal disk's radius, cells.
    """

    def __init__(self, perceived: PerceivedMap, motion_kinds: tuple[str, ...], motion_cells,
                 goal_radius_cells: float):
        self.map = perceived
        self.kinds = tuple(motion_kinds)
        self.cells = np.asarray(motion_cells, np.int64)
        n = perceived.geometry.n
        dx, dy = goal_offsets(goal_radius_cells).T
        gx, gy = perceived.target[0] + dx, perceived.target[1] + dy
        on = (gx >= 0) & (gx < n) & (gy >= 0) & (gy < n)
        self._goal = gx[on] * n + gy[on]
        self._src, self._dst = _grid_edges(n)
        self.replans = 0
        self._blocked: np.ndarray | None = None
        self._dist: np.ndarray | None = None

    def _blocked_now(self) -> np.ndarray:
        """(n * n,) bool: the cells the route may not enter."""
        p, n = self.map.geometry.pad, self.map.geometry.n
        visited = self.map.visits[p:p + n, p:p + n] > 0
        return ((self.map.world_state() == OCCUPIED) & ~visited).reshape(-1)

    def _replan(self, blocked: np.ndarray) -> None:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        n2 = blocked.size
        keep = ~blocked[self._src] & ~blocked[self._dst]
        src, dst = self._src[keep], self._dst[keep]  # sorted by src: a CSR's layout as it is
        indptr = np.zeros(n2 + 1, np.int64)
        np.cumsum(np.bincount(src, minlength=n2), out=indptr[1:])
        graph = csr_matrix((np.ones(len(dst), np.float32), dst, indptr), shape=(n2, n2))
        goal = self._goal[~blocked[self._goal]]
        self._dist = (dijkstra(graph, directed=True, indices=goal, min_only=True, unweighted=True)
                      if len(goal) else np.full(n2, np.inf))
        self._blocked = blocked
        self.replans += 1

    def distance(self, ix: int, iy: int) -> float:
        """D at cell (ix, iy), cells (inf where no route is known); replanned first where needed."""
        n = self.map.geometry.n
        here = ix * n + iy
        blocked = self._blocked_now()
        if self._dist is not None:
            newly_blocked = blocked & ~self._blocked
            if (~blocked & self._blocked).any() or (self._dist[newly_blocked] < self._dist[here]).any():
                self._dist = None
        if self._dist is None:
            self._replan(blocked)
        return float(self._dist[here])

    def first_motions(self, ix: int, iy: int, heading: int) -> np.ndarray:
        """(n_motion,) bool: the motions on the route from cell (ix, iy) facing ``heading`` (the
        class docstring); all False where the map knows no route."""
        here = self.distance(ix, iy)
        out = np.zeros(len(self.kinds), bool)
        if not np.isfinite(here):
            return out
        n, blocked, dist = self.map.geometry.n, self._blocked, self._dist
        gain = np.full(len(self.kinds), -np.inf)
        runs: dict[int, int] = {}
        for a, kind in enumerate(self.kinds):
            if kind.startswith("rotate"):
                continue
            h = move_heading(heading, kind)
            want = int(self.cells[a])
            if h not in runs:  # free cells ahead in direction h on the map, up to the longest move
                dx, dy = HEADING_STEP[h]
                k = 0
                for k in range(int(self.cells.max())):
                    x, y = ix + (k + 1) * dx, iy + (k + 1) * dy
                    if not (0 <= x < n and 0 <= y < n) or blocked[x * n + y]:
                        break
                else:
                    k = int(self.cells.max())
                runs[h] = k
            k = min(want, runs[h])
            dx, dy = HEADING_STEP[h]
            gain[a] = here - dist[(ix + k * dx) * n + (iy + k * dy)]
        best = gain.max()
        if best > 0:
            out[gain == best] = True
        else:
            out[[a for a, kind in enumerate(self.kinds) if kind.startswith("rotate")]] = True
        return out


def _grid_edges(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(src, dst) int32 of every 4-neighbour step of an (n, n) grid (flat ix * n + iy), sorted by src."""
    if n not in _EDGES:
        idx = np.arange(n * n).reshape(n, n)
        pairs = [(idx[:-1], idx[1:]), (idx[1:], idx[:-1]), (idx[:, :-1], idx[:, 1:]), (idx[:, 1:], idx[:, :-1])]
        src = np.concatenate([a.ravel() for a, _ in pairs])
        dst = np.concatenate([b.ravel() for _, b in pairs])
        order = np.argsort(src, kind="stable")
        _EDGES[n] = (src[order].astype(np.int32), dst[order].astype(np.int32))
    return _EDGES[n]


_EDGES: dict[int, tuple[np.ndarray, np.ndarray]] = {}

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

    D is kept exact as the map changes, and searched again only where a change moves a distance
    other than the changed cell's own: a newly blocked cell whose children (its neighbours one step
    farther from the goal) do not all have another neighbour one step nearer, a blocked goal cell,
    or a newly free cell next to a cell that it brings more than one step nearer
    (:meth:`_update`); otherwise only the changed cells' own D change.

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
        from scipy.sparse.csgraph import dijkstra

        graph = _grid_graph(self.map.geometry.n)
        # a step into or out of a blocked cell costs more than any route: past the search's limit
        graph.data[:] = np.where(blocked[self._src] | blocked[self._dst], _NO_STEP, 1.0)
        goal = self._goal[~blocked[self._goal]]
        self._dist = (dijkstra(graph, directed=True, indices=goal, min_only=True, limit=_NO_STEP / 2)
                      if len(goal) else np.full(blocked.size, np.inf))
        self._blocked = blocked
        self.replans += 1

    def _update(self, blocked: np.ndarray) -> bool:
        """Bring D to the map's ``blocked`` cells without a search, where the change leaves every
        distance but the changed cells' own as it was; False (D untouched) where a search is needed.

        A newly blocked cell's D becomes inf; no other D changes if each of its children (the
        neighbours whose D is one more) keeps a neighbour, not blocked, whose D is one less (by
        induction over D from the goal: every cell keeps a parent at its distance). A newly free
        cell's D becomes one more than its nearest neighbour's (0 in the goal disk); no other D
        changes if no neighbour's D is more than one more than that. Free cells are taken one at a
        time, each on the map the ones before it left."""
        n = self.map.geometry.n
        newly_blocked = np.flatnonzero(blocked & ~self._blocked)
        newly_free = np.flatnonzero(~blocked & self._blocked)
        in_goal = np.zeros(blocked.size, bool)
        in_goal[self._goal] = True
        dist = np.where(blocked, np.inf, self._dist)
        if len(newly_blocked):
            if in_goal[newly_blocked].any():
                return False
            nb, on_grid = _neighbours(newly_blocked, n)
            child = on_grid & ~blocked[nb] & (self._dist[nb] == self._dist[newly_blocked][:, None] + 1)
            children = np.unique(nb[child])
            if len(children):
                cn, cn_on_grid = _neighbours(children, n)
                nearest = np.where(cn_on_grid, dist[cn], np.inf).min(axis=1)
                if (nearest != self._dist[children] - 1).any():
                    return False
        still_blocked = blocked.copy()
        still_blocked[newly_free] = True
        for cell in newly_free:
            nb, on_grid = _neighbours(np.array([cell]), n)
            nb = nb[0][on_grid[0]]
            d = 0.0 if in_goal[cell] else 1.0 + dist[nb].min()
            if (dist[nb][~still_blocked[nb]] > d + 1).any():
                return False
            dist[cell], still_blocked[cell] = d, False
        self._dist, self._blocked = dist, blocked
        return True

    def distance(self, ix: int, iy: int) -> float:
        """D at cell (ix, iy), cells (inf where no route is known), on the map as it is now."""
        blocked = self._blocked_now()
        if self._dist is None or not self._update(blocked):
            self._replan(blocked)
        return float(self._dist[ix * self.map.geometry.n + iy])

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

_NO_STEP = 1e9
"""The cost of a step into or out of a blocked cell in :func:`_grid_graph`'s weights."""


def _grid_graph(n: int):
    """The (n * n, n * n) CSR graph of :func:`_grid_edges`, its weights for the caller to set
    (one per process and grid size: rebuilding the structure cost as much as the search)."""
    from scipy.sparse import csr_matrix

    if n not in _GRAPHS:
        src, dst = _grid_edges(n)
        indptr = np.zeros(n * n + 1, np.int32)
        np.cumsum(np.bincount(src, minlength=n * n), out=indptr[1:])
        _GRAPHS[n] = csr_matrix((np.ones(len(dst)), dst, indptr), shape=(n * n, n * n))
    return _GRAPHS[n]


_GRAPHS: dict[int, object] = {}


def _neighbours(cells: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(len(cells), 4) flat indices of each flat cell's 4-neighbours on an (n, n) grid (0 where
    off the grid) and (len(cells), 4) bool, which are on it."""
    x, y = np.divmod(cells, n)
    nb = cells[:, None] + np.array([n, -n, 1, -1])
    on_grid = np.stack([x + 1 < n, x > 0, y + 1 < n, y > 0], axis=1)
    return np.where(on_grid, nb, 0), on_grid

"""Length-optimal planning on the flight grid with the drone's exact motion model.

Every action costs 1, so an optimal path has the fewest actions. ``Planner.astar`` answers one
start/target query with A* and an admissible heuristic; ``Planner.bfs`` runs a vectorised
breadth-first search from a start over the whole state space (cell x heading), which gives the
optimal number of actions to every target at once; the episode sets are sampled from it.
Both agree by construction of the motion model (``GridMotion``), and a test checks it.
"""

from __future__ import annotations

import heapq
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from cadence_bullet.world.grid import goal_offsets, in_goal_disk
from cadence_bullet.world.motion import GridMotion


@dataclass
class BFSResult:
    """Breadth-first search tree from one start state.

    dist: (S,) int32 actions from the start, -1 where unreachable; parent: (S,) int32 previous
    state; action: (S,) int16 action that led here. S = n * n * 4 (state index of GridMotion).
    """

    start: int
    dist: np.ndarray
    parent: np.ndarray
    action: np.ndarray


GOAL_CACHE = 256
"""Targets whose cost-to-go a Planner remembers (100 kB each on quick)."""


def by_target(indices, targets: np.ndarray) -> list[int]:
    """``indices`` reordered so that paths of one target are neighbours (stable: ties keep their
    order); ``targets`` is the (N, 2) target cells of the whole path set."""
    indices = [int(i) for i in indices]
    t = np.asarray(targets)[indices]
    order = np.lexsort((np.arange(len(indices)), t[:, 1], t[:, 0])) if indices else []
    return [indices[k] for k in order]


class Planner:
    """Args:
        motion: the grid motion model.
        grid_res_m: cell size, metres.
        goal_radius_m: the goal is reached within this 2D distance of the target cell centre.
    """

    def __init__(self, motion: GridMotion, grid_res_m: float, goal_radius_m: float = 4.0):
        self.motion = motion
        self.n = motion.n
        self.res = float(grid_res_m)
        self.goal_radius_m = float(goal_radius_m)
        self.table = motion.transition_table()
        self._succ = None
        self._pred = None
        self._goal_ctg: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()
        self.goal_offsets = goal_offsets(goal_radius_m / grid_res_m)
        self.max_cells_per_action = int(max(motion.steps.max(), 1))

    # -- goals ---------------------------------------------------------------------------
    def in_goal(self, ix, iy, tx, ty):
        """Whether cell (ix, iy) is within the goal radius of target cell (tx, ty) (arrays welcome)."""
        return in_goal_disk((np.asarray(ix) - tx) * self.res, (np.asarray(iy) - ty) * self.res, self.goal_radius_m)

    def heuristic(self, ix: int, iy: int, tx: int, ty: int) -> int:
        """Admissible lower bound on the actions left: reaching the goal disk needs |dx| and |dy|
        each within the radius, and one action moves at most max_cells_per_action cells along one axis."""
        r_cells = self.goal_radius_m / self.res
        m = self.max_cells_per_action
        hx = math.ceil(max(0.0, abs(ix - tx) - r_cells - 1e-9) / m)
        hy = math.ceil(max(0.0, abs(iy - ty) - r_cells - 1e-9) / m)
        return hx + hy

    # -- A* --------------------------------------------------------------------------------
    def astar(self, start: tuple[int, int, int], target: tuple[int, int]) -> list[int] | None:
        """The fewest actions from start (ix, iy, heading) to within the goal radius of target
        (tx, ty), or None when no path exists. Ties break deterministically."""
        if self._succ is None:
            self._succ = self.table.T.tolist()
        tx, ty = target
        n = self.n
        s0 = int(self.motion.state_index(*start))
        came: dict[int, tuple[int, int]] = {s0: (-1, -1)}
        g = {s0: 0}
        heap = [(self.heuristic(start[0], start[1], tx, ty), 0, s0)]
        while heap:
            f, gs, s = heapq.heappop(heap)
            if gs > g[s]:
                continue
            ix, iy = divmod(s // 4, n)
            if self.in_goal(ix, iy, tx, ty):
                return self._unwind(came, s)
            for a, t in enumerate(self._succ[s]):
                if t == s:
                    continue
                gt = gs + 1
                if gt < g.get(t, 1 << 30):
                    g[t] = gt
                    came[t] = (s, a)
                    tix, tiy = divmod(t // 4, n)
                    heapq.heappush(heap, (gt + self.heuristic(tix, tiy, tx, ty), gt, t))
        return None

    @staticmethod
    def _unwind(came: dict[int, tuple[int, int]], s: int) -> list[int]:
        actions = []
        while came[s][0] >= 0:
            s, a = came[s]
            actions.append(a)
        return actions[::-1]

    # -- BFS ------------------------------------------------------------------------------
    def bfs(self, start: tuple[int, int, int]) -> BFSResult:
        """Optimal action counts from start to every state (vectorised, deterministic)."""
        n_states = self.table.shape[1]
        s0 = int(self.motion.state_index(*start))
        dist = np.full(n_states, -1, np.int32)
        parent = np.full(n_states, -1, np.int32)
        action = np.full(n_states, -1, np.int16)
        dist[s0] = 0
        frontier = np.array([s0], np.int32)
        level = 0
        n_actions = self.table.shape[0]
        while len(frontier):
            cand = self.table[:, frontier].ravel()  # action-major: lower action indices win ties
            src = np.tile(frontier, n_actions)
            act = np.repeat(np.arange(n_actions, dtype=np.int16), len(frontier))
            new = dist[cand] < 0
            cand, src, act = cand[new], src[new], act[new]
            uniq, first = np.unique(cand, return_index=True)
            level += 1
            dist[uniq] = level
            parent[uniq] = src[first]
            action[uniq] = act[first]
            frontier = uniq.astype(np.int32)
        return BFSResult(s0, dist, parent, action)

    def goal_distance_map(self, bfs: BFSResult) -> tuple[np.ndarray, np.ndarray]:
        """For every target cell: the fewest actions to reach its goal disk from the BFS start,
        and the goal state reached (ties: lowest state index).

        Returns:
            (n, n) int32 actions (-1: unreachable) and (n, n) int32 state index.
        """
        n = self.n
        big = np.iinfo(np.int32).max
        d = np.where(bfs.dist < 0, big, bfs.dist).reshape(n, n, 4)
        best_h = d.argmin(axis=2)
        cell_d = np.take_along_axis(d, best_h[..., None], axis=2)[..., 0]
        cell_state = (np.arange(n)[:, None] * n + np.arange(n)[None, :]) * 4 + best_h
        out_d = np.full((n, n), big, np.int64)
        out_s = np.full((n, n), -1, np.int64)
        # key = distance * S + state: the minimum picks the nearest, then the lowest state index
        key_cell = np.where(cell_d < big, cell_d.astype(np.int64) * (4 * n * n) + cell_state, np.iinfo(np.int64).max)
        key = np.full((n, n), np.iinfo(np.int64).max, np.int64)
        for dx, dy in self.goal_offsets:  # target t's disk holds cell t + (dx, dy)
            src = key_cell[max(dx, 0):n + min(dx, 0), max(dy, 0):n + min(dy, 0)]
            dst = key[max(-dx, 0):n + min(-dx, 0), max(-dy, 0):n + min(-dy, 0)]
            np.minimum(dst, src, out=dst)
        ok = key < np.iinfo(np.int64).max
        out_d[ok] = key[ok] // (4 * n * n)
        out_s[ok] = key[ok] % (4 * n * n)
        out_d[~ok] = -1
        return out_d.astype(np.int32), out_s.astype(np.int32)

    # -- cost to go ------------------------------------------------------------------------
    def _predecessors(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR of the reversed transition graph (self-loops left out): the predecessors of state t
        are ``src[indptr[t]:indptr[t + 1]]``."""
        if self._pred is None:
            n_actions, n_states = self.table.shape
            dst = self.table.ravel()
            src = np.tile(np.arange(n_states, dtype=np.int32), n_actions)
            keep = dst != src
            dst, src = dst[keep], src[keep]
            # a stable sort of 16-bit keys is a radix sort (2x timsort's speed) where the states fit
            order = np.argsort(dst.astype(np.uint16) if n_states <= 1 << 16 else dst, kind="stable")
            indptr = np.zeros(n_states + 1, np.int64)
            np.cumsum(np.bincount(dst, minlength=n_states), out=indptr[1:])
            self._pred = (indptr, src[order])
        return self._pred

    def cost_to_go(self, target: tuple[int, int], max_actions: int | None = None) -> np.ndarray:
        """(S,) int32: the fewest actions from every state to the goal disk of target (tx, ty), by a
        breadth-first search backwards from the disk; -1 where unreachable or, with ``max_actions``,
        further than that (the search stops there). Action a is optimal in state s when
        ``ctg[table[a, s]] == ctg[s] - 1``."""
        indptr, src = self._predecessors()
        n_states = self.table.shape[1]
        cells = np.arange(n_states) // 4
        ctg = np.full(n_states, -1, np.int32)
        frontier = np.flatnonzero(self.in_goal(cells // self.n, cells % self.n, *target)).astype(np.int32)
        ctg[frontier] = 0
        level = 0
        while len(frontier) and (max_actions is None or level < max_actions):
            starts, counts = indptr[frontier], indptr[frontier + 1] - indptr[frontier]
            offsets = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))
            cand = src[offsets]
            level += 1
            ctg[cand[ctg[cand] < 0]] = level
            # the new states once each, in order (a scan of the states beats np.unique's hashing)
            frontier = np.flatnonzero(ctg == level).astype(np.int32)
        return ctg

    def goal_cost_to_go(self, target: tuple[int, int]) -> np.ndarray:
        """``cost_to_go(target)``, remembered (read-only) for the last ``GOAL_CACHE`` targets: paths
        flown grouped by target (:func:`by_target`) search once per target."""
        key = (int(target[0]), int(target[1]))
        if key in self._goal_ctg:
            self._goal_ctg.move_to_end(key)
        else:
            ctg = self.cost_to_go(key)
            ctg.flags.writeable = False
            self._goal_ctg[key] = ctg
            if len(self._goal_ctg) > GOAL_CACHE:
                self._goal_ctg.popitem(last=False)
        return self._goal_ctg[key]

    def path_to(self, bfs: BFSResult, goal_state: int) -> tuple[list[int], list[int]]:
        """Actions and visited states (start first) from the BFS start to goal_state."""
        actions, states = [], [goal_state]
        s = goal_state
        while s != bfs.start:
            actions.append(int(bfs.action[s]))
            s = int(bfs.parent[s])
            states.append(s)
        return actions[::-1], states[::-1]


def plan_steps(motion: GridMotion, table: np.ndarray, ctg: np.ndarray, state: int) -> np.ndarray:
    """The single-cell steps of the shortest paths a cost-to-go prescribes from ``state``: for each
    optimal motion there, the path that starts with it and then takes the lowest-index optimal
    motion each action, every cell-to-cell step of its moves.

    Args:
        motion: the motion model the plan was made on (its actions and state indexing).
        table: (n_actions, S) its transition table; ctg: (S,) the plan's cost-to-go
            (:meth:`Planner.cost_to_go`).

    Returns:
        (k, 3) int64 rows (heading of the step, ix, iy of the cell it leaves). Where none of these
        steps has become blocked, the plan's motions from ``state`` still reach the goal in the
        actions it counted (a new obstacle elsewhere can only lengthen other paths, or stop a
        long move short at a cell that is better, which a new plan would find).
    """
    from cadence_bullet.world.motion import HEADING_STEP, move_heading

    n, rows = motion.n, []
    if ctg[state] <= 0:
        return np.zeros((0, 3), np.int64)
    for first in np.flatnonzero(ctg[table[:, state]] == ctg[state] - 1):
        s, a = state, int(first)
        while True:
            nxt = int(table[a, s])
            if motion.steps[a]:
                x, y, h = s // 4 // n, s // 4 % n, s % 4
                hm = move_heading(h, motion.actions[a].kind)
                dx, dy = HEADING_STEP[hm]
                k = abs(nxt // 4 // n - x) + abs(nxt // 4 % n - y)
                rows.extend((hm, x + j * dx, y + j * dy) for j in range(k))
            s = nxt
            if ctg[s] <= 0:
                break
            a = int(np.flatnonzero(ctg[table[:, s]] == ctg[s] - 1)[0])
    return np.array(rows, np.int64).reshape(-1, 3)

"""The drone's discrete motion model on the occupancy grid (no PyBullet).

Actions, in index order: rotate clockwise 90, rotate counter-clockwise 90, then strafe right,
strafe left and forward with each configured magnitude. A move runs cell by cell and stops in the
last free cell before an occupied cell or the map edge, exactly as the live drone's collision
avoidance does; a move never ends in an occupied cell. Headings are indices 0..3 for
0, 90, 180, 270 degrees (0 faces +x, counter-clockwise positive). This module is the drone in
cache mode, and the transition function A* plans with.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np

HEADINGS_DEG = (0.0, 90.0, 180.0, 270.0)
HEADING_STEP = ((1, 0), (0, 1), (-1, 0), (0, -1))  # cell offset of one step, per heading
ActionKind = Literal["rotate_cw", "rotate_ccw", "strafe_right", "strafe_left", "forward"]


@dataclass(frozen=True)
class Action:
    kind: ActionKind
    magnitude_m: float = 0.0

    @property
    def name(self) -> str:
        return self.kind if self.kind.startswith("rotate") else f"{self.kind}_{self.magnitude_m:g}m"


def action_set(magnitudes_m: tuple[float, ...]) -> tuple[Action, ...]:
    """The discrete actions in index order (see the module docstring)."""
    moves = tuple(Action(k, float(m)) for k in ("strafe_right", "strafe_left", "forward") for m in magnitudes_m)
    return (Action("rotate_cw"), Action("rotate_ccw")) + moves


def move_heading(heading: int, kind: ActionKind) -> int:
    """Heading index of the direction a move goes in (right is clockwise of the heading)."""
    return {"forward": heading, "strafe_right": (heading - 1) % 4, "strafe_left": (heading + 1) % 4}[kind]


def steps_from_free(free: np.ndarray) -> np.ndarray:
    """(4, n, n) bool: whether one step in each heading from each cell lands on a free cell of the map.

    The occupancy-only definition of a free step; the drone's own (the occupancy and its distance
    sensor) is :meth:`cadence_bullet.sim.drone.KinematicDrone.free_steps`.
    """
    n = free.shape[0]
    out = np.zeros((4, n, n), bool)
    out[0, :-1, :] = free[1:, :]
    out[1, :, :-1] = free[:, 1:]
    out[2, 1:, :] = free[:-1, :]
    out[3, :, 1:] = free[:, :-1]
    return out


def run_lengths(step_free: np.ndarray) -> np.ndarray:
    """(4, n, n) int32: how many steps in a row one can make in each heading from each cell.

    Args:
        step_free: (4, n, n) bool, ``step_free[h, ix, iy]``: one step in heading h from (ix, iy) is free.
    """
    n = step_free.shape[1]
    run = np.zeros((4, n, n), np.int32)
    # turn each heading into +x (axis 0 increasing), run back from the far edge, turn back
    orient = (lambda a: a, lambda a: a.T, lambda a: a[::-1, :], lambda a: a[:, ::-1].T)
    unorient = (lambda a: a, lambda a: a.T, lambda a: a[::-1, :], lambda a: a.T[:, ::-1])
    for h in range(4):
        f = orient[h](step_free[h])
        r = np.zeros((n, n), np.int32)
        for i in range(n - 2, -1, -1):
            r[i] = np.where(f[i], r[i + 1] + 1, 0)
        run[h] = unorient[h](r)
    return run


class GridMotion:
    """Moves on a flight grid.

    Args:
        occupied: (n, n) bool, indexed [ix, iy].
        grid_res_m: cell size, metres; every magnitude must be a multiple of it.
        magnitudes_m: move magnitudes, metres.
        step_free: (4, n, n) bool, which single steps are free (the live drone's definition, see
            :func:`cadence_bullet.sim.free_steps.world_motion`); None: a step is free where it lands on a
            free cell (:func:`steps_from_free`).
    """

    def __init__(self, occupied: np.ndarray, grid_res_m: float, magnitudes_m: tuple[float, ...],
                 step_free: np.ndarray | None = None):
        self.occupied = np.asarray(occupied, bool)
        self.n = self.occupied.shape[0]
        self.grid_res_m = float(grid_res_m)
        self.magnitudes_m = tuple(float(m) for m in magnitudes_m)
        self.actions = action_set(magnitudes_m)
        self.steps = np.array([0, 0] + [int(round(a.magnitude_m / grid_res_m)) for a in self.actions[2:]])
        self.step_free = steps_from_free(~self.occupied) if step_free is None else np.asarray(step_free, bool)
        if self.step_free.shape != (4, self.n, self.n):
            raise ValueError(f"step_free has shape {self.step_free.shape}, expected (4, {self.n}, {self.n})")
        self.run = run_lengths(self.step_free)
        self._table: np.ndarray | None = None

    def with_step_free(self, step_free: np.ndarray) -> GridMotion:
        """The same grid and moves over another (4, n, n) table of free steps."""
        return GridMotion(self.occupied, self.grid_res_m, self.magnitudes_m, step_free=step_free)

    def step(self, ix: int, iy: int, heading: int, action: int) -> tuple[int, int, int, int, str | None]:
        """Apply one action; returns (ix, iy, heading, cells moved, stopped_by).

        stopped_by is None when the move ran its full magnitude (and for rotations), else
        'obstacle' or 'edge', whichever stopped it.
        """
        a = self.actions[action]
        if a.kind == "rotate_cw":
            return ix, iy, (heading - 1) % 4, 0, None
        if a.kind == "rotate_ccw":
            return ix, iy, (heading + 1) % 4, 0, None
        h = move_heading(heading, a.kind)
        want = int(self.steps[action])
        k = min(want, int(self.run[h, ix, iy]))
        dx, dy = HEADING_STEP[h]
        stopped = None
        if k < want:
            bx, by = ix + (k + 1) * dx, iy + (k + 1) * dy
            stopped = "edge" if not (0 <= bx < self.n and 0 <= by < self.n) else "obstacle"
        return ix + k * dx, iy + k * dy, heading, k, stopped

    def state_index(self, ix, iy, heading):
        """Flat state index (ix * n + iy) * 4 + heading (works on arrays)."""
        return (np.asarray(ix) * self.n + np.asarray(iy)) * 4 + np.asarray(heading)

    def transition_table(self) -> np.ndarray:
        """(n_actions, n * n * 4) int32: the next state index of every (action, state)."""
        if self._table is None:
            rotations, base, run_index, steps, delta = _move_geometry(self.n, tuple(int(k) for k in self.steps))
            k = np.minimum(steps, self.run.reshape(-1)[run_index])  # cells each move flies
            self._table = np.concatenate([rotations, base + k * delta]).astype(np.int32)
        return self._table


@lru_cache(maxsize=4)
def _move_geometry(n: int, steps: tuple[int, ...]):
    """What every grid motion of this size and move table shares (the table's index arithmetic):
    the rotations' (2, S) next states, each state's (S,) own index, for each move the (m, S) index
    into the (4, n, n) run lengths of the direction it goes, its (m, 1) magnitude in cells and its
    (m, S) state-index change per cell; S = n * n * 4, m the moves."""
    ix, iy, h = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), np.arange(4), indexing="ij"))
    state = (ix * n + iy) * 4
    rotations = np.stack([state + (h - 1) % 4, state + (h + 1) % 4])
    kinds = [kind for kind in ("strafe_right", "strafe_left", "forward") for _ in range((len(steps) - 2) // 3)]
    mh = np.stack([np.array([move_heading(k, kind) for k in range(4)])[h] for kind in kinds])
    run_index = (mh * n + ix) * n + iy
    offset = np.array(HEADING_STEP)[mh]  # (m, S, 2)
    delta = (offset[..., 0] * n + offset[..., 1]) * 4
    i32 = lambda a: a.astype(np.int32)  # noqa: E731  (half the memory: 15 x 921,600 entries on the paper preset)
    return (i32(rotations), i32(state + h), i32(run_index), np.array(steps[2:], np.int32)[:, None], i32(delta))

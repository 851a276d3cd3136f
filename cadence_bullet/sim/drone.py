"""The kinematic drone of the paper: grid positions, four headings, discrete moves with avoidance.

The drone sits on a cell centre of the flight grid at the world's flight altitude, facing one of
the headings 0, 90, 180, 270 degrees (0 faces +x, counter-clockwise positive). Actions, in index
order: rotate clockwise 90, rotate counter-clockwise 90, then strafe right, strafe left and
forward with each configured magnitude (20 actions for {1, 2, 4, 8, 16, 32} m). A move runs in
steps of one cell; a step is free (:meth:`KinematicDrone.free_steps`, the one definition) when the
next cell is on the map and free in the flight grid and the distance sensor, looking along the
step from the cell centre, reads at least one cell plus ``collision_threshold_m``; the move stops
at the first step that is not. Collisions never happen and never end anything. The same model
without PyBullet is :class:`cadence_bullet.world.motion.GridMotion` over the table of every free
step that :func:`cadence_bullet.sim.free_steps.world_motion` computes with this drone (cache mode), so
the two agree on every move by construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from cadence_bullet.config import DroneConfig
from cadence_bullet.errors import PoseError
from cadence_bullet.sim.range_sensor import RangeSensor
from cadence_bullet.sim.scene import Scene
from cadence_bullet.world.motion import HEADING_STEP, HEADINGS_DEG, Action, action_set, move_heading

_STEP = np.array(HEADING_STEP)


@dataclass(frozen=True)
class StepResult:
    """What one action did."""

    action: Action
    ix: int
    iy: int
    heading: int
    distance_m: float
    """Distance actually travelled, metres."""
    avoidance_triggered: bool
    """True when the move stopped short of its magnitude."""
    stopped_by: Literal["obstacle", "edge"] | None


class KinematicDrone:
    """A drone flying on a scene's grid with live (ray-tested) collision avoidance.

    Args:
        scene: the loaded world (its occupancy grid validates placements).
        cfg: drone configuration (moves, collision threshold, sensor range and width).
    """

    def __init__(self, scene: Scene, cfg: DroneConfig):
        self.scene = scene
        self.cfg = cfg
        self.grid = scene.grid
        self.res, self.alt, self.n = scene.grid.res_m, scene.grid.alt_m, scene.grid.n
        self.actions = action_set(cfg.move_magnitudes_m)
        if cfg.range_max_m < self.res + cfg.collision_threshold_m:
            raise PoseError(f"drone.range_max_m {cfg.range_max_m} must reach one step plus the collision threshold "
                            f"({self.res + cfg.collision_threshold_m} m)")
        self.sensor = RangeSensor.from_config(scene.client, cfg, scene.cfg)
        self.ix = self.iy = self.heading = -1

    # -- placement ----------------------------------------------------------------------
    def cell_centre(self, ix: int, iy: int) -> tuple[float, float]:
        return self.grid.centre(ix, iy)

    def place(self, ix: int, iy: int, heading: int) -> None:
        """Put the drone on cell (ix, iy) facing heading index 0..3.

        Raises:
            PoseError: the cell is outside the map or occupied, or the heading is not 0..3.
        """
        if not self.grid.on_grid(ix, iy):
            raise PoseError(f"cell ({ix}, {iy}) is outside the {self.n} x {self.n} grid")
        if heading not in (0, 1, 2, 3):
            raise PoseError(f"heading index {heading} is not one of 0, 1, 2, 3 (0, 90, 180, 270 degrees)")
        if self.scene.grids["occupied"][ix, iy]:
            x, y = self.cell_centre(ix, iy)
            raise PoseError(f"cell ({ix}, {iy}) at ({x:g}, {y:g}) m is inside or too close to an obstacle")
        self.ix, self.iy, self.heading = int(ix), int(iy), int(heading)

    @property
    def pose(self) -> tuple[float, float, float, float]:
        """(x, y, z, yaw_deg) of the drone, metres and degrees."""
        x, y = self.cell_centre(self.ix, self.iy)
        return x, y, self.alt, HEADINGS_DEG[self.heading]

    # -- motion ------------------------------------------------------------------------
    def step(self, action: int | Action) -> StepResult:
        """Execute one action (an index into ``self.actions`` or an Action)."""
        if self.heading < 0:
            raise PoseError("place the drone before stepping it")
        a = self.actions[action] if isinstance(action, (int, np.integer)) else action
        if a.kind == "rotate_cw" or a.kind == "rotate_ccw":
            self.heading = (self.heading + (-1 if a.kind == "rotate_cw" else 1)) % 4
            return StepResult(a, self.ix, self.iy, self.heading, 0.0, False, None)
        h = move_heading(self.heading, a.kind)
        dx, dy = HEADING_STEP[h]
        steps = int(round(a.magnitude_m / self.res))
        done, stopped = 0, None
        for _ in range(steps):
            if not self.free_steps(np.array([self.ix]), np.array([self.iy]), np.array([h]))[0]:
                nx, ny = self.ix + dx, self.iy + dy
                stopped = "obstacle" if self.grid.on_grid(nx, ny) else "edge"
                break
            self.ix, self.iy = self.ix + dx, self.iy + dy
            done += 1
        return StepResult(a, self.ix, self.iy, self.heading, done * self.res, stopped is not None, stopped)

    def free_steps(self, ix: np.ndarray, iy: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Whether one step from cells (ix, iy) in headings 0..3 is free: the one definition.

        The next cell is on the map and free in the flight grid, and the distance sensor's forward
        bundle cast from the cell centre along the step reads at least ``grid_res_m +
        collision_threshold_m``. Ray tests are exact and independent of how many are batched, so
        this gives the same answer for one step of a live flight and for the whole table at once.

        Args:
            ix, iy, heading: (M,) int arrays.

        Returns:
            (M,) bool.
        """
        ix, iy, heading = (np.asarray(a, np.int64).ravel() for a in (ix, iy, heading))
        nx, ny = ix + _STEP[heading, 0], iy + _STEP[heading, 1]
        ok = self.grid.on_grid(nx, ny)
        ok[ok] = ~self.scene.grids["occupied"][nx[ok], ny[ok]]
        if ok.any():
            x, y = self.grid.centre(ix[ok], iy[ok])
            poses = np.stack([x, y, np.full(int(ok.sum()), self.alt), np.asarray(HEADINGS_DEG)[heading[ok]]], 1)
            ahead = self.sensor.measure(poses, ("forward",))[:, 0]
            ok[ok] = ahead - self.res >= self.cfg.collision_threshold_m
        return ok

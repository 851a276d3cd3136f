"""The policy's observation vector and the lookups it is read from.

The per-step vector (``nav.vec_per_step`` values, newest first in the env's FIFO) holds the pose
part (distance and bearing to the target, distance to the map edge ahead, heading), the avoidance's
free distance forward, right and left (``nav.range_in_vec``) and the last move (``nav.last_move_in_vec``),
each mapped into [0.1, 1] by :func:`unit` so that 0 means missing. The tables are per world and built
once: the per-step lookup is the env's hot path.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from cadence_bullet.config import NavConfig
from cadence_bullet.sim.pose_sensor import PoseSensor
from cadence_bullet.world.grid import Grid
from cadence_bullet.world.motion import HEADING_STEP, HEADINGS_DEG, move_heading


def unit(v: float) -> float:
    """Map v in [0, 1] into [0.1, 1] (0 is reserved for 'missing')."""
    return 0.1 + 0.9 * min(max(v, 0.0), 1.0)


def range_table(motion) -> list:
    """[heading][ix][iy] -> [forward, right, left]: the avoidance's free distance from each cell of
    ``motion``'s world over the longest move, mapped by :func:`unit` (nested lists: the per-step
    lookup is the hot path)."""
    longest = max(int(s) for s in motion.steps)
    share = np.minimum(motion.run, longest) / longest  # (4, n, n)
    per_heading = [np.stack([share[h], share[(h - 1) % 4], share[(h + 1) % 4]], axis=-1) for h in range(4)]
    return (0.1 + 0.9 * np.clip(np.stack(per_heading), 0.0, 1.0)).tolist()  # unit, on arrays


def movable_table(motion) -> np.ndarray:
    """(4, n, n, n_motion) uint8: 1 where the motion moves the drone from (heading, ix, iy) at all:
    a rotation always, a move where the avoidance's free distance in its direction is at least one
    cell."""
    table = np.ones((4, motion.n, motion.n, len(motion.actions)), np.uint8)
    for a, act in enumerate(motion.actions):
        if motion.steps[a]:
            for h in range(4):
                table[h, :, :, a] = motion.run[move_heading(h, act.kind)] >= 1
    return table


def pose_values(grid: Grid, sensor: PoseSensor, egocentric_bearing: bool, ix: int, iy: int, heading: int,
                tx: int, ty: int) -> list[float]:
    """The 4 pose values of the drone in cell (ix, iy) at heading index ``heading`` flying to cell
    (tx, ty), from the GPS/IMU reading of its pose (exact where the sensor's noise is 0): distance
    and bearing to the target (world frame, or egocentric with straight ahead at 0.55 and the
    wrap-around behind), distance to the map edge ahead, heading."""
    if sensor.noiseless:  # the same values as read() gives without noise, minus its arrays
        (x, y), yaw, h = grid.centre(ix, iy), HEADINGS_DEG[heading], heading
    else:
        x, y, _, yaw = sensor.read(*grid.centre(ix, iy), grid.alt_m, HEADINGS_DEG[heading])
        h = int(round(yaw / 90.0)) % 4  # the heading the reading is nearest
    gx, gy = grid.centre(tx, ty)
    size = grid.size_m
    dist = math.hypot(gx - x, gy - y)
    bearing = math.atan2(gy - y, gx - x)
    if egocentric_bearing:
        # relative to the heading and shifted by half a turn: straight ahead maps to the middle of
        # the range (0.55) and the wrap-around lies behind the drone, not in front of it
        bearing = bearing - math.radians(yaw) + math.pi
    sx, sy = HEADING_STEP[h]
    half = size / 2
    ahead = (half - x if sx > 0 else x + half) if sx else (half - y if sy > 0 else y + half)
    return [unit(dist / (size * math.sqrt(2))), unit((bearing % (2 * math.pi)) / (2 * math.pi)),
            unit(min(max(ahead, 0.0), size) / size), unit(h / 3)]


def observation_space(nav: NavConfig, n_motion: int, map_shape: tuple[int, ...] | None) -> spaces.Dict:
    """The env's Dict observation space (the table in :mod:`cadence_bullet.nav.env`); ``map_shape``
    is the perceived map's (C, S, S) where ``nav.map_in_obs``."""
    t, h, w = nav.tau, nav.policy_height_px, nav.policy_width_px
    parts = {"depth": spaces.Box(0, 255, (t, h, w), np.uint8),
             "vec": spaces.Box(0.0, 1.0, (nav.vec_per_step * t,), np.float32)}
    if nav.map_in_obs:
        parts["map"] = spaces.Box(0, 255, map_shape, np.uint8)
    if nav.map_plan_in_obs:
        parts["plan"] = spaces.Box(0, 1, (n_motion,), np.uint8)
    if nav.mask_blocked_moves:
        parts["movable"] = spaces.Box(0, 1, (n_motion,), np.uint8)
    return spaces.Dict(parts)

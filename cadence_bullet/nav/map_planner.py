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
from cadence_bullet.world.motion import HEADING_STEP, GridMotion, steps_from_free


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

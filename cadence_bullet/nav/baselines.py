"""The baselines every navigation result stands beside, flown on the same paths as the policies.

========== ===================================================================================
name       what it knows
========== ===================================================================================
random     nothing: uniform random actions
greedy     the target and the true motion model: the motion whose end cell is nearest the target
astar      everything: the first optimal motion on the whole map (the oracle)
seen_map   the true occupancy of every cell its own flight has seen (camera field of view and
           range, distance sensor), unseen cells free, replanned (``data.seen_map``): the ceiling
           of a local view with a perfect memory
map_plan   only the depth it perceived: the same planner on the map built from the depth maps
           (``nav.map_planner``; ground truth, or the network's estimate at the env's width)
map_route  the same as map_plan: the first motion of the cell-to-cell route on that map, the
           observation's ``plan`` hint (``nav.map_plan_in_obs``) followed as it is
========== ===================================================================================

Each takes the env and answers ``predict(obs)`` with a motion at the env's first width (the static
width, or the adaptive env's largest).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cadence_bullet.nav.env import CadenceNavEnv
from cadence_bullet.nav.evaluate import GreedyPolicy, RandomPolicy, evaluate_policy
from cadence_bullet.nav.map_planner import PerceivedMapPlannerPolicy

BASELINES = ("random", "greedy", "astar", "seen_map", "map_plan", "map_route")
MAP_BASELINES = ("map_plan", "map_route")
"""The baselines that fly on the perceived map (the env gets ``nav.map_in_obs``, and the route)."""


class AStarPolicy:
    """The oracle: the lowest-index motion that starts a shortest path on the whole map."""

    def __init__(self, env: CadenceNavEnv):
        self.env = env

    def predict(self, obs, deterministic: bool = True):
        optimal = self.env.optimal_actions()[:self.env.n_motion]
        return (int(np.flatnonzero(optimal)[0]) if optimal.any() else 0), None


class SeenMapPolicy:
    """The seen-map expert flown as a policy: the lowest-index optimal motion of its flight's plan."""

    def __init__(self, env: CadenceNavEnv):
        self.env = env
        self._flights: dict[int, tuple] = {}  # id(episode) -> (the episode, its flight), the latest few

    def predict(self, obs, deterministic: bool = True):
        e = self.env.episode
        flight = self._flights.get(id(e), (None, None))[1]
        if flight is None:
            flight = self.env.seen_map.flight((e.tx, e.ty))
            self._flights[id(e)] = (e, flight)  # the episode is held: its id stays its own
            if len(self._flights) > 64:
                self._flights.pop(next(iter(self._flights)))
        flight.observe(e.ix, e.iy, e.heading)
        motions = flight.optimal_motions(e.ix, e.iy, e.heading)
        return (int(np.flatnonzero(motions)[0]) if motions.any() else 0), None


class RoutePolicy:
    """The observation's route hint flown as it is: its lowest-index motion (a rotation where the
    route starts behind), a motion that moves nothing where the map knows no route."""

    def __init__(self, env: CadenceNavEnv):
        if not env.nav.map_plan_in_obs:
            raise ValueError("the route baseline needs nav.map_plan_in_obs")

    def predict(self, obs, deterministic: bool = True):
        plan = np.asarray(obs["plan"])
        return (int(np.flatnonzero(plan)[0]) if plan.any() else 0), None


def baseline_policy(name: str, env: CadenceNavEnv):
    """The baseline ``name`` (one of :data:`BASELINES`) on ``env``."""
    if name == "random":
        return RandomPolicy(env, seed=0)
    if name == "greedy":
        return GreedyPolicy(env)
    if name == "astar":
        return AStarPolicy(env)
    if name == "seen_map":
        return SeenMapPolicy(env)
    if name == "map_plan":
        return PerceivedMapPlannerPolicy(env)
    if name == "map_route":
        return RoutePolicy(env)
    raise ValueError(f"baseline {name!r} is not one of {', '.join(BASELINES)}")


def evaluate_baselines(env: CadenceNavEnv, split: str = "test", names=BASELINES, n_paths: int | None = None
                       ) -> dict[str, dict]:
    """Each baseline's summary (``evaluate_policy``'s) on ``split``'s paths of every world of ``env``.
    The map baselines fly with the map and the route on (turned on where ``env`` has them off),
    the others on ``env`` as it is."""
    out = {}
    for name in names:
        flown = env
        if name in MAP_BASELINES and not (env.nav.map_in_obs and env.nav.map_plan_in_obs):
            nav = dataclasses.replace(env.nav, map_in_obs=True, map_plan_in_obs=True)
            cfg = dataclasses.replace(env.cfg, nav=nav)
            flown = CadenceNavEnv([None] * len(env.worlds), [w.paths_dir for w in env.worlds], cfg, mode=env.mode,
                                  static_rho=env.rhos[0], backend=env.backends)
        out[name] = evaluate_policy(baseline_policy(name, flown), flown, split, n_paths, batch=1)[0]
    return out

"""CadenceNavEnv: the paper's navigation-and-adaptation task over the observation cache.

Each step the policy picks a motion action and (in ``adaptive`` mode) the depth network's width
for the next observation. Action index decoding (adaptive): ``rho = rhos[a // n_motion]``,
``motion = a % n_motion``; in ``static`` and ``ground_truth`` modes the action is the motion alone.

Observation (Dict):

====== ======================= =====================================================================
key    shape, dtype            meaning
====== ======================= =====================================================================
depth  (tau, H, W) uint8       depth maps in metres clipped to [1, 255] (``nav.depth_codec``), newest
                               first; all zero where the FIFO is not yet full or the width was 0 (no image)
map    (C, S, S) uint8         with ``nav.map_in_obs``: the map the flight has built from the depth it
                               perceived, two egocentric crops (``nav.perceived_map``)
plan   (n_motion,) uint8       with ``nav.map_plan_in_obs``: 1 for each motion that starts the shortest
                               route to the goal on the optimistic perceived map (``nav.map_planner``)
movable (n_motion,) uint8       with ``nav.mask_blocked_moves``: 1 for each motion the avoidance's free
                               distance lets move the drone (rotations always), 0 for a blocked one
vec    (v * tau,) float32      per step, newest first: distance to the target, bearing to the target
                               (world frame, or egocentric with straight ahead at 0.55 and the
                               wrap-around behind), distance to the map edge ahead, heading (these two with
                               ``nav.absolute_pose_in_vec``); with
                               ``nav.range_in_vec`` the avoidance's free distance forward, right,
                               left (over the longest move); with ``nav.last_move_in_vec`` whether
                               the last move was stopped and the share of it that was flown; each
                               mapped into [0.1, 1] so that 0 means missing (v = nav.vec_per_step)
====== ======================= =====================================================================

Reward (``nav.reward``): +goal_reward at the goal (2D distance <= goal radius, terminates);
-timeout_penalty when the time limit ceil(k x A* length) is hit (truncates); otherwise -d x
distance_scale - E(rho) x energy_scale - step_penalty, with E from the configured energy profile for
the width that the action chose (the width of the next perception, the paper's G(t+1)). With
``nav.shaping_per_action`` > 0, the training envs' training episodes add potential-based shaping
(``nav.reward.TrainingShaping``; validation and test see the plain reward). Collisions are avoided by
the motion model and never end an episode.

The parts: ``nav.backends`` (motion and depth), ``nav.worlds`` (each world's path sets, lookups
and experts), ``nav.observation`` (the vector and the space), ``nav.reward``; the env keeps the
episode (its FIFO, its map), where episodes come from, and the step.

Several worlds (``cache_dir`` and ``paths_dir`` lists of the same length, worlds of one preset):
training episodes come from the training paths of every world (the curriculum's levels pool
them), an episode flies in its own world (``Episode.world``), and a val / test path is an index
into the split of the current world (``use_world``; ``reset(options={"world": k, ...})``).

Backends (nav.backends): ``cache`` (the default: observations and the network's predictions
looked up, no PyBullet, no network) and ``live`` (the ray-tested drone in PyBullet, the camera
rendered and the network run at every step); the same episode and actions give the same
observations in both. Episodes come from a curriculum sampler (train) or, by ``reset(options={"split": "val",
"index": i})``, from a fixed path list, so that an evaluation covers every path exactly once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

from cadence_bullet import seeds
from cadence_bullet.config import MODES, Preset
from cadence_bullet.data.curriculum import CurriculumSampler
from cadence_bullet.errors import ConfigError
from cadence_bullet.folders import OneOrMore, as_list
from cadence_bullet.nav import observation, reward
from cadence_bullet.nav.backends import CacheBackend, open_backends
from cadence_bullet.nav.map_planner import PerceivedRoute
from cadence_bullet.nav.perceived_map import PerceivedMap
from cadence_bullet.nav.worlds import check_one_preset, load_world
from cadence_bullet.sim.pose_sensor import PoseSensor
from cadence_bullet.world.grid import in_goal_disk
from cadence_bullet.world.motion import HEADING_STEP, move_heading


@dataclass
class Episode:
    """The episode in progress: where the drone is, where it goes, what it has perceived."""

    ix: int
    iy: int
    heading: int
    """Heading index 0..3 (0, 90, 180, 270 degrees)."""
    tx: int
    ty: int
    """The target cell."""
    steps: int
    split: str
    index: int
    """The path's index in its split."""
    level: int
    max_steps: int
    """The time limit, actions."""
    depth: np.ndarray
    """(tau, H, W) uint8 FIFO of depth maps, newest first."""
    vec: np.ndarray
    """(nav.vec_per_step * tau,) float32 FIFO of the per-step vectors, newest first."""
    cost_to_go: np.ndarray | None = None
    """(n * n * 4,) the planner's actions-to-goal from every state, once ``optimal_actions`` asked."""
    last_stopped: bool = False
    """The avoidance stopped the last move short."""
    last_share: float = 1.0
    """The share of the last move's magnitude flown (1 for rotations and at the start)."""
    world: int = 0
    """Which of the env's worlds the episode flies in."""
    map: PerceivedMap | None = None
    """The map built from the depth perceived so far (``nav.map_in_obs``)."""
    route: PerceivedRoute | None = None
    """The route planned on that map (``nav.map_plan_in_obs``)."""


class CadenceNavEnv(gym.Env):
    """Args:
        cache_dir: observation cache with the model's predictions (``cadence mde predict``), or a
            list of them, one per world.
        paths_dir: episode sets (``make_paths``), or a list of them, in the caches' order.
        cfg: the preset (nav, paths, drone, energy sections are read).
        mode: 'adaptive', 'static' or 'ground_truth'.
        static_rho: the width a static pipeline runs at (static mode).
        split: default episode source: 'train' (curriculum) or 'val' / 'test' (in order).
        seed: seed of the curriculum sampler.
        model: which model's predictions to use (its 16-hex sha in the cache manifest); default the
            latest added.
        backend: 'cache' or 'live', or a CacheBackend (a list of them, one per world) to share (it
            holds no episode state).
        world_dir, model_dir: the live backend's world and depth network; default the ones the
            cache was built from (cache_dir may then be None).
    """

    metadata = {"render_modes": []}

    def __init__(self, cache_dir: OneOrMore | None, paths_dir: OneOrMore, cfg: Preset, mode: str = "adaptive",
                 static_rho: float = 1.0, split: str = "train", seed: int = 0, curriculum: dict | None = None,
                 model: str | None = None, backend: str | CacheBackend = "cache", world_dir: str | Path | None = None,
                 model_dir: str | Path | None = None):
        super().__init__()
        if mode not in MODES:
            raise ConfigError(f"mode {mode!r} is not one of {', '.join(MODES)}")
        self.cfg, self.nav, self.mode, self.split = cfg, cfg.nav, mode, split
        caches, paths_dirs = as_list(cache_dir), as_list(paths_dir)
        if len(caches) != len(paths_dirs):
            raise ConfigError(f"{len(caches)} caches for {len(paths_dirs)} path sets: give one of each per world")
        backends = open_backends(caches, len(paths_dirs), cfg, mode == "ground_truth", model, backend, world_dir,
                                 model_dir)
        self.worlds = [load_world(b, p, cfg) for b, p in zip(backends, paths_dirs, strict=True)]
        check_one_preset(self.worlds)
        self.use_world(0)
        self.n_motion = len(self.motion.actions)
        self.alpha = self.backend.alpha
        if mode == "adaptive":
            self.rhos = tuple(float(r) for r in self.nav.rhos)
            self.action_space = spaces.Discrete(len(self.rhos) * self.n_motion)
        else:
            self.rhos = (float(static_rho),) if mode == "static" else (1.0,)
            self.action_space = spaces.Discrete(self.n_motion)
        self.observation_space = observation.observation_space(
            self.nav, self.n_motion, self.world.map_geometry.shape if self.nav.map_in_obs else None)
        self._move_cells = [int(s) for s in self.motion.steps]  # cells each motion action asks for
        # the curriculum's levels pool every world's training paths: a path's id is its index after
        # the training paths of the worlds before its own (one world: the id is the index)
        self._train_offsets = np.cumsum([0] + [len(w.paths["train"]) for w in self.worlds])[:-1]
        self.by_level = [np.concatenate([off + np.flatnonzero(w.paths["train"].level == lv)
                                         for off, w in zip(self._train_offsets, self.worlds, strict=True)])
                         for lv in range(cfg.paths.n_levels)]
        self.sampler = CurriculumSampler([len(b) for b in self.by_level], seed=seed, **(curriculum or {}))
        self.pose_sensor = PoseSensor.from_config(cfg.drone, seed)
        self._cursor = {"val": 0, "test": 0}
        self._episode: Episode | None = None

    def use_world(self, k: int) -> None:
        """Make world ``k`` the current one: its backend, grid, motion and path sets."""
        w = self.worlds[k]
        self.world_index, self.world = k, w
        self.backend, self.paths, self.paths_dir, self.paths_request = w.backend, w.paths, w.paths_dir, w.paths_request
        self.grid, self.motion, self._range_values = w.backend.grid, w.backend.motion, w.range_values
        self.res, self.size_m, self.n = self.grid.res_m, self.grid.size_m, self.grid.n

    @property
    def backends(self) -> list:
        """Every world's backend, in order (to share with envs stepped side by side)."""
        return [w.backend for w in self.worlds]

    @property
    def episode(self) -> Episode | None:
        return self._episode

    @episode.setter
    def episode(self, e: Episode | None) -> None:
        """Episodes flown side by side are swapped in (``fly_paths``); each brings its world."""
        if e is not None and e.world != self.world_index:
            self.use_world(e.world)
        self._episode = e

    def _vec(self, e: Episode) -> np.ndarray:
        """(nav.vec_per_step,) float32 of the module docstring (:mod:`cadence_bullet.nav.observation`):
        the pose part from the GPS/IMU reading of the drone's pose, the ranges and the last move from
        the drone's own avoidance."""
        pose = observation.pose_values(self.grid, self.pose_sensor, self.nav.egocentric_bearing, e.ix, e.iy,
                                       e.heading, e.tx, e.ty)
        values = pose if self.nav.absolute_pose_in_vec else pose[:2]
        if self.nav.range_in_vec:
            values += self._range_values[e.heading][e.ix][e.iy]
        if self.nav.last_move_in_vec:
            values += [observation.unit(float(e.last_stopped)), observation.unit(e.last_share)]
        return np.array(values, np.float32)

    # -- gym API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:  # a seeded reset draws the same episode (and sensor noise) again
            self.sampler.rng = np.random.default_rng(seed)
            self.pose_sensor = PoseSensor.from_config(self.cfg.drone, seed)
        options = options or {}
        split = options.get("split", self.split)
        if "world" in options:
            self.use_world(int(options["world"]))
        if split == "train" and "index" not in options:
            level, j = self.sampler.sample()
            path_id = int(self.by_level[level][j])
            k = int(np.searchsorted(self._train_offsets, path_id, side="right")) - 1
            if k != self.world_index:
                self.use_world(k)
            index = path_id - int(self._train_offsets[k])
        else:
            index = int(options.get("index", self._cursor.get(split, 0)))
            if split in self._cursor:
                self._cursor[split] = (index + 1) % len(self.paths[split])
        ps = self.paths[split]
        ix, iy, h = (int(v) for v in ps.start[index])
        tx, ty = (int(v) for v in ps.target[index])
        k = self.nav.time_limit_factor_train if split == "train" else self.nav.time_limit_factor_eval
        rho = float(self.nav.initial_rho) if self.mode == "adaptive" else self.rhos[0]
        t = self.nav.tau
        self.episode = Episode(ix, iy, h, tx, ty, 0, split, index, int(ps.level[index]),
                               math.ceil(k * int(ps.length[index])),
                               np.zeros((t, self.nav.policy_height_px, self.nav.policy_width_px), np.uint8),
                               np.zeros(self.nav.vec_per_step * t, np.float32), world=self.world_index)
        if self.nav.map_in_obs:
            self.episode.map = PerceivedMap(self.world.map_geometry, (tx, ty), self.cfg.paths.goal_radius_m / self.res)
            if self.nav.map_plan_in_obs:
                self.episode.route = PerceivedRoute(self.episode.map, tuple(a.kind for a in self.motion.actions),
                                                    self._move_cells, self.cfg.paths.goal_radius_m / self.res)
        self._push(rho)
        return self._obs(), self._info(rho, *self.backend.cost(rho), False)

    def _push(self, rho: float) -> None:
        e = self.episode
        e.depth[1:] = e.depth[:-1].copy()
        e.depth[0] = self.backend.perceive(e.ix, e.iy, e.heading, rho)
        if e.map is not None:
            if self.nav.map_range_sensor:
                self._map_ranges(e)
            e.map.observe(e.ix, e.iy, e.heading, e.depth[0])
            e.map.visit(e.ix, e.iy)
        v = self.nav.vec_per_step
        e.vec[v:] = e.vec[:-v].copy()
        e.vec[:v] = self._vec(e)

    def _map_ranges(self, e: Episode) -> None:
        """``nav.map_range_sensor``: the cell each move direction's free distance ends before (the
        avoidance's reading, up to the longest move), occupied on the episode's map; with
        ``nav.map_range_free`` the cells before it free for good."""
        longest = max(self._move_cells)
        for kind in ("forward", "strafe_right", "strafe_left"):
            h = move_heading(e.heading, kind)
            k = int(self.motion.run[h, e.ix, e.iy])
            dx, dy = HEADING_STEP[h]
            if self.nav.map_range_free and k > 0:
                steps = np.arange(1, min(k, longest) + 1)
                e.map.clear(e.ix + steps * dx, e.iy + steps * dy)
            if k < longest:
                x, y = e.ix + (k + 1) * dx, e.iy + (k + 1) * dy
                if 0 <= x < self.motion.n and 0 <= y < self.motion.n:  # beyond the edge: the border, occupied
                    e.map.occupy(x, y)

    def _obs(self) -> dict:
        e = self.episode
        obs = {"depth": e.depth.copy(), "vec": e.vec.copy()}
        if e.map is not None:
            obs["map"] = e.map.crops(e.ix, e.iy, e.heading)
        if e.route is not None:
            obs["plan"] = e.route.first_motions(e.ix, e.iy, e.heading).astype(np.uint8)
        if self.world.movable is not None:
            obs["movable"] = self.world.movable[e.heading, e.ix, e.iy].copy()
        return obs

    def optimal_actions(self) -> np.ndarray:
        """(n_actions,) bool: the actions that start a shortest path (fewest actions, the planner's
        motion model) from the current state to the goal; every width of an optimal motion counts.
        All False at the goal or where the goal cannot be reached."""
        e = self.episode
        ctg = self._cost_to_go(e)
        state = int(self.motion.state_index(e.ix, e.iy, e.heading))
        motions = (ctg[self.planner.table[:, state]] == ctg[state] - 1) if ctg[state] > 0 else np.zeros(
            self.n_motion, bool)
        return np.tile(motions, len(self.rhos) if self.mode == "adaptive" else 1)

    def potential(self) -> float:
        """The shaping potential of the drone's state in the current episode
        (:func:`cadence_bullet.nav.reward.potential`)."""
        e = self.episode
        return reward.potential(self.nav, self._cost_to_go(e), int(self.motion.state_index(e.ix, e.iy, e.heading)))

    def _cost_to_go(self, e: Episode) -> np.ndarray:
        """The planner's actions to ``e``'s goal from every state, looked up once per episode
        (episodes flown side by side keep their own)."""
        if e.cost_to_go is None:
            e.cost_to_go = self.planner.goal_cost_to_go((e.tx, e.ty))
        return e.cost_to_go

    @property
    def planner(self):
        """The planner on the current world's motion model (``NavWorld.planner``)."""
        return self.world.planner

    @property
    def seen_map(self):
        """The seen-map expert on the current world (``NavWorld.seen_map``)."""
        return self.world.seen_map

    def cell_centre(self, ix: int, iy: int) -> tuple[float, float]:
        """World (x, y) metres of a cell centre."""
        return self.grid.centre(ix, iy)

    def _info(self, rho, energy, latency, acquired, avoided, reason=None) -> dict:
        e = self.episode
        done = reason == "goal"
        return {"is_success": done, "steps": e.steps, "rho": rho, "energy_mJ": energy, "latency_ms": latency,
                "acquired": acquired, "avoidance_triggered": avoided, "heading": e.heading, "level": e.level,
                "position": self.cell_centre(e.ix, e.iy),
                "path_id": (e.split, e.index), "termination_reason": reason}

    def decode(self, action: int) -> tuple[int, float]:
        """(motion action index, width of the next perception) of an action index."""
        a = int(action)
        if self.mode == "adaptive":
            return a % self.n_motion, self.rhos[a // self.n_motion]
        return a, self.rhos[0]

    def step(self, action):
        e = self.episode
        motion, rho = self.decode(action)
        start = (e.ix, e.iy)
        heading = e.heading
        e.ix, e.iy, e.heading, stopped = self.backend.move(e.ix, e.iy, e.heading, motion)
        if stopped is not None and e.map is not None and self.nav.map_bumps:
            dx, dy = HEADING_STEP[move_heading(heading, self.motion.actions[motion].kind)]
            e.map.occupy(e.ix + dx, e.iy + dy)  # off the map: the border, occupied already
        if self.nav.last_move_in_vec:
            want = self._move_cells[motion]
            e.last_stopped = stopped is not None
            e.last_share = (abs(e.ix - start[0]) + abs(e.iy - start[1])) / want if want else 1.0
        e.steps += 1
        energy, latency, acquired = self.backend.cost(rho)
        self._push(rho)
        dx, dy = (e.tx - e.ix) * self.res, (e.ty - e.iy) * self.res
        terminated = bool(in_goal_disk(dx, dy, self.cfg.paths.goal_radius_m))
        truncated = not terminated and e.steps >= e.max_steps
        r, reason = reward.step_reward(self.nav, math.hypot(dx, dy), energy, terminated, truncated)
        info = self._info(rho, energy, latency, acquired, stopped is not None, reason)
        return self._obs(), float(r), bool(terminated), bool(truncated), info

    # -- curriculum, driven by a trainer through env_method --------------------------------
    def set_curriculum_unlocked(self, unlocked: int) -> None:
        """Let a trainer own the schedule: set the highest unlocked level (an index into the
        non-empty levels); the env's own sampler then only draws 70 / 30 or uniform."""
        self.sampler.drive(unlocked)


def fly_paths(env: CadenceNavEnv, policy, split: str, indices: list[int], batch: int = 1):
    """Fly the paths ``indices`` of ``split`` with ``policy`` (``predict(obs, deterministic=True)``),
    up to ``batch`` at once on the one env: each episode keeps its own state (``env.episode`` is
    swapped in per path) and ``policy`` is asked once per step for every live episode (a batch of
    stacked observations). With ``batch`` 1 this is the plain loop (reset, then predict and step).

    Yields, while ``env.episode`` is that path's:
        ("start", i, obs, info) after the reset; ("act", i, obs, None) before each action;
        ("step", i, obs, info, action, done, reward) after each step.
    """
    pending, active = list(indices), []
    while pending or active:
        while pending and len(active) < batch:
            i = pending.pop(0)
            obs, info = env.reset(options={"split": split, "index": i})
            active.append((i, env.episode, obs))
            yield "start", i, obs, info
        for i, episode, obs in active:
            env.episode = episode
            yield "act", i, obs, None
        stacked = {k: np.stack([o[k] for _, _, o in active]) for k in active[0][2]}
        actions, _ = policy.predict(stacked if batch > 1 else active[0][2], deterministic=True)
        still = []
        for (i, episode, _), action in zip(active, np.asarray(actions).reshape(-1), strict=True):
            env.episode = episode
            obs, reward, terminated, truncated, info = env.step(int(action))
            done = bool(terminated or truncated)
            yield "step", i, obs, info, int(action), done, reward
            if not done:
                still.append((i, episode, obs))
        active = still


def training_envs(cache_dir: OneOrMore, paths_dir: OneOrMore, cfg: Preset, mode: str = "adaptive",
                  static_rho: float = 1.0, seed: int = 0, model: str | None = None) -> DummyVecEnv:
    """``cfg.dqn.n_envs`` cache envs in one process (SB3's DummyVecEnv), sharing one backend (the
    policy-resolution maps are built once, not once per env). Env 0 is seeded with ``seed`` (it is the
    one the warm start flies), env k's curriculum sampler with ``seeds.derive(seed, "training env",
    k)`` (SB3 reseeds env k with its seed + k when it seeds the model). With ``nav.shaping_per_action``
    > 0 each is wrapped in ``reward.TrainingShaping``."""

    def shaped(env: CadenceNavEnv):
        return reward.TrainingShaping(env, cfg.dqn.gamma) if cfg.nav.shaping_per_action > 0 else env

    first = shaped(CadenceNavEnv(cache_dir, paths_dir, cfg, mode=mode, static_rho=static_rho, seed=seed, model=model))

    def make(k: int):
        if k == 0:
            return lambda: first
        return lambda: shaped(CadenceNavEnv(cache_dir, paths_dir, cfg, mode=mode, static_rho=static_rho,
                                            seed=seeds.derive(seed, "training env", k), model=model,
                                            backend=first.backends))

    return DummyVecEnv([make(k) for k in range(cfg.dqn.n_envs)])

"""CadenceNavEnv: the paper's navigation-and-adaptation task over the observation cache.

Each step the policy picks a motion action and (in ``adaptive`` mode) the depth network's width
for the next observation. Action index decoding (adaptive): ``rho = rhos[a // n_motion]``,
``motion = a % n_motion``; in ``static`` and ``ground_truth`` modes the action is the motion alone.

Observation (Dict):

====== ======================= =====================================================================
key    shape, dtype            meaning
====== ======================= =====================================================================
depth  (tau, H, W) uint8       depth maps in metres clipped to [1, 255], newest first; all zero where
                               the FIFO is not yet full or the width was 0 (no image)
vec    (4 * tau,) float32      per step, newest first: distance to the target, bearing to the target
                               (egocentric or world frame), distance to the map edge ahead, heading;
                               each mapped into [0.1, 1] so that 0 means missing
====== ======================= =====================================================================

Reward: +goal_reward at the goal (2D distance <= goal radius, terminates); -timeout_penalty when
the time limit ceil(k x A* length) is hit (truncates); otherwise -d x distance_scale - E(rho) x
energy_scale - step_penalty, with E from the configured energy profile for the width that the
action chose (the width of the next perception, the paper's G(t+1)). Collisions are avoided by the
motion model and never end an episode.

Backends: ``cache`` (observations and the network's predictions looked up, no PyBullet, no
network). Episodes come from a curriculum sampler (train) or, by ``reset(options={"split": "val",
"index": i})``, from a fixed path list, so that an evaluation covers every path exactly once.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cadence_bullet.config import Preset
from cadence_bullet.data.cache import Cache
from cadence_bullet.data.curriculum import CurriculumSampler
from cadence_bullet.data.paths import PathSet
from cadence_bullet.energy.profile import load_profile
from cadence_bullet.errors import ConfigError
from cadence_bullet.perception.predict import pred_array
from cadence_bullet.world.motion import HEADING_STEP, HEADINGS_DEG, GridMotion

MODES = ("adaptive", "static", "ground_truth")


def _unit(v: float) -> float:
    """Map v in [0, 1] into [0.1, 1] (0 is reserved for 'missing')."""
    return 0.1 + 0.9 * min(max(v, 0.0), 1.0)


class CadenceNavEnv(gym.Env):
    """Args:
        cache_dir: observation cache with the model's predictions (``cadence mde predict``).
        paths_dir: episode sets (``make_paths``).
        cfg: the preset (nav, paths, drone, energy sections are read).
        mode: 'adaptive', 'static' or 'ground_truth'.
        static_rho: the width a static pipeline runs at (static mode).
        split: default episode source: 'train' (curriculum) or 'val' / 'test' (in order).
        seed: seed of the curriculum sampler.
        model: which model's predictions to use (its 16-hex sha in the cache manifest); default the
            latest added.
    """

    metadata = {"render_modes": []}

    def __init__(self, cache_dir: str | Path, paths_dir: str | Path, cfg: Preset, mode: str = "adaptive",
                 static_rho: float = 1.0, split: str = "train", seed: int = 0, curriculum: dict | None = None,
                 model: str | None = None):
        super().__init__()
        if mode not in MODES:
            raise ConfigError(f"mode {mode!r} is not one of {', '.join(MODES)}")
        self.cfg, self.nav, self.mode, self.split = cfg, cfg.nav, mode, split
        self.cache = Cache(cache_dir)
        grid = self.cache.manifest["grid"]
        self.res, self.size_m, self.n = grid["grid_res_m"], grid["size_m"], grid["cells"]
        with np.load(Path(self.cache.manifest["world_dir"]) / "occupancy.npz") as z:
            occupied = z["occupied"]
        self.motion = GridMotion(occupied, self.res, cfg.drone.move_magnitudes_m)
        self.n_motion = len(self.motion.actions)
        self.paths = {s: PathSet.load(Path(paths_dir) / f"{s}.npz") for s in ("train", "val", "test")}
        self.profile = load_profile(cfg.energy.profile)
        preds = self.cache.manifest.get("predictions", {})
        self.model_sha = model or self.cache.manifest.get("latest_predictions")
        if mode != "ground_truth":
            if self.model_sha not in preds:
                raise ConfigError(f"{cache_dir}: no depth-network predictions {self.model_sha or ''} in the cache "
                                  "(run cadence mde predict first)")
            self.alpha = preds[self.model_sha]["alpha"]
        else:
            self.alpha = cfg.mde.alpha
        if mode == "adaptive":
            self.rhos = tuple(float(r) for r in self.nav.rhos)
            self.action_space = spaces.Discrete(len(self.rhos) * self.n_motion)
        else:
            self.rhos = (float(static_rho),) if mode == "static" else (1.0,)
            self.action_space = spaces.Discrete(self.n_motion)
        t, h, w = self.nav.tau, self.nav.policy_height_px, self.nav.policy_width_px
        self.observation_space = spaces.Dict({
            "depth": spaces.Box(0, 255, (t, h, w), np.uint8),
            "vec": spaces.Box(0.0, 1.0, (4 * t,), np.float32),
        })
        sizes = [len(np.flatnonzero(self.paths["train"].level == lv)) for lv in range(cfg.paths.n_levels)]
        self.by_level = [np.flatnonzero(self.paths["train"].level == lv) for lv in range(cfg.paths.n_levels)]
        self.sampler = CurriculumSampler(sizes, seed=seed, **(curriculum or {}))
        self._cursor = {"val": 0, "test": 0}
        self._state = None
        self._maps: dict[tuple[str, int], np.ndarray] = {}
        self._costs: dict[float, tuple[float, float, bool]] = {}

    # -- perception -----------------------------------------------------------------------
    def _depth_array(self, rho: float) -> str:
        return "depth" if self.mode == "ground_truth" else pred_array(self.model_sha, rho)

    def _policy_chunk(self, name: str, k: int) -> np.ndarray:
        """(count, H, W) uint8 metres at the policy resolution for one cache chunk, built once."""
        key = (name, k)
        if key not in self._maps:
            cm = np.asarray(self.cache.array(name)[k], np.float32)
            ph, pw = self.nav.policy_height_px, self.nav.policy_width_px
            n, H, W = cm.shape
            if (H, W) != (ph, pw):  # block means (the camera's resolution is a multiple of the policy's)
                cm = cm.reshape(n, ph, H // ph, pw, W // pw).mean(axis=(2, 4))
            self._maps[key] = np.clip(cm / 100.0, 1.0, 255.0).astype(np.uint8)
        return self._maps[key]

    def _perceive(self, ix: int, iy: int, h: int, rho: float) -> np.ndarray:
        """(H, W) uint8 metres at the policy resolution; zeros at rho = 0 (no image)."""
        if rho == 0:
            return np.zeros((self.nav.policy_height_px, self.nav.policy_width_px), np.uint8)
        k, r = self.cache.locate(ix, iy, h)
        return self._policy_chunk(self._depth_array(rho), k)[r]

    def _energy(self, rho: float) -> tuple[float, float, bool]:
        """(energy mJ, latency ms, image acquired) of perceiving at width rho (looked up once)."""
        if rho not in self._costs:
            if self.mode == "ground_truth":
                self._costs[rho] = (0.0, 0.0, True)  # the rendered depth: no network runs
            else:
                c = self.profile.cost(self.alpha, rho)
                self._costs[rho] = ((c.energy_mJ or 0.0), c.latency_ms, c.acquired)
        return self._costs[rho]

    def _vec(self, ix: int, iy: int, h: int, tx: int, ty: int) -> np.ndarray:
        dx, dy = (tx - ix) * self.res, (ty - iy) * self.res
        dist = math.hypot(dx, dy)
        bearing = math.atan2(dy, dx)
        if self.nav.egocentric_bearing:
            bearing -= math.radians(HEADINGS_DEG[h])
        sx, sy = HEADING_STEP[h]
        cells_ahead = (self.n - 1 - ix if sx > 0 else ix) if sx else (self.n - 1 - iy if sy > 0 else iy)
        return np.array([_unit(dist / (self.size_m * math.sqrt(2))), _unit((bearing % (2 * math.pi)) / (2 * math.pi)),
                         _unit((cells_ahead + 0.5) * self.res / self.size_m), _unit(h / 3)], np.float32)

    # -- gym API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:  # a seeded reset draws the same episode again (gymnasium's contract)
            self.sampler.rng = np.random.default_rng(seed)
        options = options or {}
        split = options.get("split", self.split)
        if split == "train" and "index" not in options:
            level, j = self.sampler.sample()
            index = int(self.by_level[level][j])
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
        self._state = {"ix": ix, "iy": iy, "h": h, "tx": tx, "ty": ty, "steps": 0, "split": split, "index": index,
                       "level": int(ps.level[index]), "max_steps": math.ceil(k * int(ps.length[index])),
                       "depth": np.zeros((t, self.nav.policy_height_px, self.nav.policy_width_px), np.uint8),
                       "vec": np.zeros(4 * t, np.float32)}
        self._push(rho)
        return self._obs(), self._info(rho, *self._energy(rho), False)

    def _push(self, rho: float) -> None:
        s = self._state
        s["depth"][1:] = s["depth"][:-1].copy()
        s["depth"][0] = self._perceive(s["ix"], s["iy"], s["h"], rho)
        s["vec"][4:] = s["vec"][:-4].copy()
        s["vec"][:4] = self._vec(s["ix"], s["iy"], s["h"], s["tx"], s["ty"])

    def _obs(self) -> dict:
        return {"depth": self._state["depth"].copy(), "vec": self._state["vec"].copy()}

    def _info(self, rho, energy, latency, acquired, avoided, reason=None) -> dict:
        s = self._state
        x0 = -self.size_m / 2
        done = reason == "goal"
        return {"is_success": done, "steps": s["steps"], "rho": rho, "energy_mJ": energy, "latency_ms": latency,
                "acquired": acquired, "avoidance_triggered": avoided, "heading": s["h"], "level": s["level"],
                "position": (x0 + (s["ix"] + 0.5) * self.res, x0 + (s["iy"] + 0.5) * self.res),
                "path_id": (s["split"], s["index"]), "termination_reason": reason}

    def decode(self, action: int) -> tuple[int, float]:
        """(motion action index, width of the next perception) of an action index."""
        a = int(action)
        if self.mode == "adaptive":
            return a % self.n_motion, self.rhos[a // self.n_motion]
        return a, self.rhos[0]

    def step(self, action):
        s = self._state
        motion, rho = self.decode(action)
        s["ix"], s["iy"], s["h"], _, stopped = self.motion.step(s["ix"], s["iy"], s["h"], motion)
        s["steps"] += 1
        energy, latency, acquired = self._energy(rho)
        self._push(rho)
        d = math.hypot((s["tx"] - s["ix"]) * self.res, (s["ty"] - s["iy"]) * self.res)
        nav = self.nav
        terminated = d <= self.cfg.paths.goal_radius_m + 1e-9
        truncated = not terminated and s["steps"] >= s["max_steps"]
        if terminated:
            reward, reason = nav.goal_reward, "goal"
        elif truncated:
            reward, reason = -nav.timeout_penalty, "time_limit"
        else:
            reward = -d * nav.distance_scale_per_m - energy * nav.energy_scale_per_mj - nav.step_penalty
            reason = None
        info = self._info(rho, energy, latency, acquired, stopped is not None, reason)
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    # -- curriculum, driven by a trainer through env_method --------------------------------
    def curriculum_state(self) -> dict:
        return self.sampler.state_dict()

    def set_curriculum_state(self, state: dict) -> None:
        self.sampler.load_state_dict(state)

    def set_curriculum_unlocked(self, unlocked: int) -> None:
        """Let a trainer drive the schedule: set the highest unlocked level (an index into the
        non-empty levels); the env's own sampler then only draws 70 / 30 or uniform."""
        self.sampler.level_up_episodes = 1 << 62  # the trainer's schedule rules
        self.sampler.burn_in_episodes = 1 << 62
        self.sampler.unlocked = int(unlocked)

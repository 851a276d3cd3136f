"""Evaluate a policy on a fixed path list: every path exactly once, deterministic actions."""

from __future__ import annotations

import numpy as np

from cadence_bullet.nav.env import CadenceNavEnv, fly_paths


def fifo_depth(obs: dict) -> float | None:
    """Mean depth (m) over the observation's non-empty depth maps (the paper's obstacle-density
    measure: the mean of the FIFO of recent depth maps); None when every map is empty."""
    d = obs["depth"]
    full = d.reshape(len(d), -1).any(axis=1)
    return round(float(d[full].mean()), 2) if full.any() else None


def _new_record(env: CadenceNavEnv, paths, i: int, obs: dict, info: dict) -> dict:
    return {"path": i, "world": env.world.name, "level": int(paths.level[i]), "astar_length": int(paths.length[i]),
            "actions": [],
            "target": env.cell_centre(*(int(v) for v in paths.target[i])),
            "rhos": [info["rho"]], "trajectory": [info["position"]], "fifo_depth_m": [fifo_depth(obs)],
            "energy_mJ": info["energy_mJ"], "latency_ms": info["latency_ms"], "acquisitions": int(info["acquired"]),
            "avoided": [], "return": 0.0}


def _add_step(rec: dict, action: int, obs: dict, info: dict, reward: float) -> None:
    rec["actions"].append(int(action))
    rec["avoided"].append(bool(info["avoidance_triggered"]))
    rec["return"] += reward
    rec["rhos"].append(info["rho"])
    rec["trajectory"].append(info["position"])
    rec["fifo_depth_m"].append(fifo_depth(obs))
    rec["energy_mJ"] += info["energy_mJ"]
    rec["latency_ms"] += info["latency_ms"]
    rec["acquisitions"] += int(info["acquired"])


def _finish(rec: dict, info: dict) -> None:
    rec.update(success=bool(info["is_success"]), steps=info["steps"], reason=info["termination_reason"])


STUCK_STEPS = 10
"""A failure 'repeats a blocked move' when its last this-many actions are one translation that
left the drone where it was."""


def repeats_blocked_move(env: CadenceNavEnv, rec: dict) -> bool:
    """The path failed with the same move asked for its last STUCK_STEPS steps, none of which
    moved the drone (the avoidance stopped each: the observation did not change either)."""
    acts, where = rec["actions"][-STUCK_STEPS:], rec["trajectory"][-STUCK_STEPS - 1:]
    if rec["success"] or len(acts) < STUCK_STEPS or len(set(acts)) > 1:
        return False
    motion = env.motion.actions[env.decode(acts[0])[0]]
    return not motion.kind.startswith("rotate") and all(p == where[0] for p in where)


def evaluate_policy(model, env: CadenceNavEnv, split: str = "val", n_paths: int | None = None,
                    batch: int = 64) -> tuple[dict, list]:
    """Run ``model`` (anything with ``predict(obs, deterministic=True)``) on the split's paths.

    An SB3 model flies ``batch`` paths at once (one batched forward pass per step; the same actions
    as one path at a time up to float ties between batch sizes) where the pose sensor is noiseless;
    other policies (the baselines) and noisy sensors fly one path at a time.

    Returns:
        summary (success rate, per level, mean energy / steps / return / acquisitions / latency)
        and one record per path (success, steps, energy, the return (undiscounted sum of the env's
        rewards: success, path length and energy in the units the RL optimises), the rho and
        action sequences, whether the avoidance stopped each move (``avoided``), the trajectory
        (x, y) m and the FIFO's mean depth at every observation, the target (x, y) m, the world's
        folder name). An env of several worlds flies each world's paths of the split in turn
        (``n_paths`` shared out by their sizes) and adds ``success_per_world``.
    """
    sizes = [len(w.paths[split]) for w in env.worlds]
    total = sum(sizes)
    n = total if n_paths is None else min(n_paths, total)
    # baselines read the env or draw from a generator, and a noisy sensor draws per step: one at a time
    side_by_side = batch if hasattr(model, "policy") and env.pose_sensor.noiseless else 1
    records = []
    for world, size in enumerate(sizes):
        env.use_world(world)
        paths = env.paths[split]
        # a subset is shared out over the worlds by their sizes; path sets are stored level by level,
        # so each world's share is spread evenly over its paths to keep every level
        m = size if n == total else int(round(n * sum(sizes[:world + 1]) / total)) - int(
            round(n * sum(sizes[:world]) / total))
        chosen = np.linspace(0, size - 1, m).round().astype(int) if m < size else np.arange(size)
        chosen = [int(k) for k in chosen]
        in_world: dict[int, dict] = {}
        for event, i, obs, info, *step in fly_paths(env, model, split, chosen, side_by_side):
            if event == "start":
                in_world[i] = _new_record(env, paths, i, obs, info)
            elif event == "step":
                action, done, reward = step
                _add_step(in_world[i], action, obs, info, reward)
                if done:
                    _finish(in_world[i], info)
        records += [in_world[i] for i in chosen]
    levels = sorted({r["level"] for r in records})
    summary = {"split": split, "paths": n, "success_rate": float(np.mean([r["success"] for r in records])),
               "success_per_level": {lv: float(np.mean([r["success"] for r in records if r["level"] == lv]))
                                     for lv in levels},
               "mean_energy_mJ": float(np.mean([r["energy_mJ"] for r in records])),
               "mean_steps": float(np.mean([r["steps"] for r in records])),
               "mean_return": float(np.mean([r["return"] for r in records])),
               "mean_acquisitions": float(np.mean([r["acquisitions"] for r in records])),
               "mean_latency_ms": float(np.mean([r["latency_ms"] for r in records]))}
    if len(env.worlds) > 1:
        summary["success_per_world"] = {w.name: float(np.mean([r["success"] for r in records if r["world"] == w.name]))
                                        for w in env.worlds}
    failures = [r for r in records if not r["success"]]
    summary["failures_repeating_a_blocked_move"] = (
        float(np.mean([repeats_blocked_move(env, r) for r in failures])) if failures else 0.0)
    return summary, records


class RandomPolicy:
    """Uniform random actions (a baseline)."""

    def __init__(self, env: CadenceNavEnv, seed: int = 0):
        self.space = env.action_space
        self.space.seed(seed)

    def predict(self, obs, deterministic: bool = True):
        return self.space.sample(), None


class GreedyPolicy:
    """'Move towards the goal': the motion action whose end cell is nearest the target (ties: the
    lower action index), perceiving at the largest width. Reads the env's state, not the
    observation: a privileged baseline, as in the reference calibration."""

    def __init__(self, env: CadenceNavEnv):
        self.env = env

    def predict(self, obs, deterministic: bool = True):
        env, e = self.env, self.env.episode
        best, best_d = 0, float("inf")
        for a in range(env.n_motion):
            ix, iy, _, _, _ = env.motion.step(e.ix, e.iy, e.heading, a)
            d = (ix - e.tx) ** 2 + (iy - e.ty) ** 2
            if d < best_d:
                best, best_d = a, d
        return best, None  # in adaptive mode index `best` pairs the motion with rhos[0], the largest

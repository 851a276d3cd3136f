"""The task's reward: the paper's per-step reward and the training-only shaping.

Per step: +goal_reward at the goal (terminates); -timeout_penalty at the time limit (truncates);
otherwise -d x distance_scale - E(rho) x energy_scale - step_penalty, d the 2D distance to the
target (metres), E the energy (mJ) of the width the action chose. The shaping, with
``nav.shaping_per_action`` > 0 and on training episodes only, adds gamma Phi(s') - Phi(s) with
Phi = -shaping_per_action x the planner's actions to the goal, and Phi = 0 at the goal: potential-
based, so it leaves the optimal policy unchanged (Ng, Harada and Russell 1999). It is a wrapper,
:class:`TrainingShaping`, that ``nav.env.training_envs`` puts around the training envs only.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from cadence_bullet.config import NavConfig


def step_reward(nav: NavConfig, distance_m: float, energy_mJ: float, terminated: bool,
                truncated: bool) -> tuple[float, str | None]:
    """(reward, termination reason: "goal", "time_limit" or None) of one step."""
    if terminated:
        return nav.goal_reward, "goal"
    if truncated:
        return -nav.timeout_penalty, "time_limit"
    return -distance_m * nav.distance_scale_per_m - energy_mJ * nav.energy_scale_per_mj - nav.step_penalty, None


def potential(nav: NavConfig, cost_to_go: np.ndarray, state: int) -> float:
    """Phi of ``state`` from the planner's actions-to-goal ``cost_to_go`` ((n_states,), -1 where the
    goal cannot be reached: such a state counts one action more than the farthest)."""
    actions = int(cost_to_go[state])
    if actions < 0:
        actions = int(cost_to_go.max()) + 1
    return -nav.shaping_per_action * actions


def shaping(gamma: float, potential_before: float, potential_after: float, terminated: bool) -> float:
    """F = gamma Phi(s') - Phi(s), with Phi(s') = 0 where s' is the goal."""
    return gamma * (0.0 if terminated else potential_after) - potential_before


class TrainingShaping(gym.Wrapper):
    """A CadenceNavEnv whose training episodes' rewards add :func:`shaping` (``nav.shaping_per_action``,
    the trainer's ``dqn.gamma``); validation and test episodes keep the paper's reward.

    Its readers (the warm start, the trainer) read the env's state through it: every attribute
    it does not have is the env's."""

    def __init__(self, env, gamma: float):
        super().__init__(env)
        self.gamma = gamma

    def __getattr__(self, name: str):
        if name.startswith("_") or name == "env":  # not forwarded: gymnasium's own, and during __init__
            raise AttributeError(name)
        return getattr(self.env, name)

    def step(self, action):
        env = self.env.unwrapped
        shaped = env.episode.split == "train"
        before = env.potential() if shaped else 0.0
        obs, r, terminated, truncated, info = self.env.step(action)
        if shaped:
            r = float(r + shaping(self.gamma, before, env.potential(), terminated))
        return obs, r, terminated, truncated, info

"""n-step returns for Dict observations (``dqn.n_steps``).

Stable-Baselines3 (2.7+) computes n-step returns at sampling time in ``NStepReplayBuffer``, but
only for Box observations; the navigation env's are a Dict (depth stack and vector). This buffer
stores what ``DictReplayBuffer`` stores and, per sampled transition t of env e, returns

    R = sum_{k < m} gamma^k r_{t+k},   discount gamma^m,   next_obs = s'_{t+m-1},

where m <= n stops at the first step that ends an episode (goal or time limit) or at the newest
transition (its successor is not written yet). ``dones`` is 1 only where that last step reached
the goal: a time limit bootstraps, as SB3's timeout handling does. ``DoubleDQN.target_q_values``
uses the returned discounts.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples


class DictNStepReplayBuffer(DictReplayBuffer):
    """A DictReplayBuffer whose samples carry ``n_steps``-step returns (module docstring)."""

    def __init__(self, *args, n_steps: int = 3, gamma: float = 0.99, **kwargs):
        super().__init__(*args, **kwargs)
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        self.n_steps, self.gamma = int(n_steps), float(gamma)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> DictReplayBufferSamples:
        n, rows = self.n_steps, np.arange(len(batch_inds))
        envs = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        seq = (batch_inds[:, None] + np.arange(n)[None]) % self.buffer_size  # (batch, n) buffer rows
        ends = (self.dones[seq, envs[:, None]] > 0) | (self.timeouts[seq, envs[:, None]] > 0)
        ends |= seq == (self.pos - 1) % self.buffer_size  # the newest transition: nothing after it yet
        last_k = np.where(ends.any(axis=1), ends.argmax(axis=1), n - 1)  # (batch,) steps used - 1
        used = np.arange(n)[None] <= last_k[:, None]
        rewards = self._normalize_reward(self.rewards[seq, envs[:, None]], env)
        returns = (rewards * self.gamma ** np.arange(n, dtype=np.float32)[None] * used).sum(axis=1)
        last = seq[rows, last_k]
        obs = self._normalize_obs({k: v[batch_inds, envs] for k, v in self.observations.items()}, env)
        next_obs = self._normalize_obs({k: v[last, envs] for k, v in self.next_observations.items()}, env)
        goal = self.dones[last, envs] * (1 - self.timeouts[last, envs])
        return DictReplayBufferSamples(
            observations={k: self.to_torch(v) for k, v in obs.items()},
            actions=self.to_torch(self.actions[batch_inds, envs]),
            next_observations={k: self.to_torch(v) for k, v in next_obs.items()},
            dones=self.to_torch(goal.reshape(-1, 1)),
            rewards=self.to_torch(returns.reshape(-1, 1).astype(np.float32)),
            discounts=self.to_torch((self.gamma ** (last_k + 1)).reshape(-1, 1).astype(np.float32)))

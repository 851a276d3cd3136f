"""Double DQN (van Hasselt et al. 2016) as a subclass of stable-baselines3's DQN, and the features
extractor for the env's Dict observation.

SB3's DQN bootstraps with max_a Q_target(s', a); double DQN selects the next action with the
online network and evaluates it with the target network: Q_target(s', argmax_a Q_online(s', a)).
Only the target computation differs, so ``train`` is SB3's with that one line changed.
"""

from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class DepthStackExtractor(BaseFeaturesExtractor):
    """NatureCNN (32-64-64 filters, 8/4, 4/2, 3/1) over the tau depth maps -> cnn_dim, concatenated
    with the pose vector. The flatten size comes from one trial forward pass.

    SB3 scales uint8 image boxes to [0, 1] before the extractor (``normalize_images=True``, its
    default); pass ``scale_depth=True`` when the policy is built with ``normalize_images=False``.
    """

    def __init__(self, observation_space: spaces.Dict, cnn_dim: int = 256, scale_depth: bool = False):
        depth, vec = observation_space["depth"], observation_space["vec"]
        super().__init__(observation_space, features_dim=cnn_dim + int(np.prod(vec.shape)))
        c, h, w = depth.shape
        k1, k2 = (8, 4) if min(h, w) >= 36 else (4, 2)  # small maps: smaller first kernel and stride
        self.cnn = th.nn.Sequential(
            th.nn.Conv2d(c, 32, k1, k2), th.nn.ReLU(), th.nn.Conv2d(32, 64, 4, 2), th.nn.ReLU(),
            th.nn.Conv2d(64, 64, 3, 1), th.nn.ReLU(), th.nn.Flatten())
        with th.no_grad():
            n = self.cnn(th.zeros(1, c, h, w)).shape[1]
        self.linear = th.nn.Sequential(th.nn.Linear(n, cnn_dim), th.nn.ReLU())
        self.scale = 1.0 / 255.0 if scale_depth else 1.0

    def forward(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        depth = obs["depth"].float() * self.scale
        return th.cat([self.linear(self.cnn(depth)), obs["vec"].float()], dim=1)


class DoubleDQN(DQN):
    """DQN with the double-DQN target; everything else (and ``load``) is SB3's."""

    def target_q_values(self, replay_data) -> th.Tensor:
        """(batch, 1) TD targets: r + (1 - done) * gamma * Q_target(s', argmax_a Q_online(s', a))."""
        discounts = replay_data.discounts if getattr(replay_data, "discounts", None) is not None else self.gamma
        with th.no_grad():
            next_actions = self.q_net(replay_data.next_observations).argmax(dim=1, keepdim=True)
            next_q = th.gather(self.q_net_target(replay_data.next_observations), 1, next_actions)
            return replay_data.rewards + (1 - replay_data.dones) * discounts * next_q

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            target = self.target_q_values(replay_data)
            current = th.gather(self.q_net(replay_data.observations), 1, replay_data.actions.long())
            loss = F.smooth_l1_loss(current, target)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))

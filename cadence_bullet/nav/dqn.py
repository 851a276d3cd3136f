"""Double DQN (van Hasselt et al. 2016) as a subclass of stable-baselines3's DQN, and the features
extractor for the env's Dict observation.

SB3's DQN bootstraps with max_a Q_target(s', a); double DQN selects the next action with the
online network and evaluates it with the target network: Q_target(s', argmax_a Q_online(s', a)).
Only the target computation differs, so ``train`` is SB3's with that one line changed, plus the
optional DQfD terms (Hester et al. 2018): with demonstrations attached (``set_demonstrations``), a
fraction of every batch comes from that permanent set, and those samples add a large-margin loss
that keeps the expert actions ahead of the others.
"""

from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from cadence_bullet.nav.demos import large_margin_loss, learning_rate_of


class DepthStackExtractor(BaseFeaturesExtractor):
    """NatureCNN (32-64-64 filters, 8/4, 4/2, 3/1) over the tau depth maps -> cnn_dim, concatenated
    with the pose vector. The flatten size comes from one trial forward pass.

    SB3 scales uint8 image boxes to [0, 1] before the extractor (``normalize_images=True``, its
    default); pass ``scale_depth=True`` when the policy is built with ``normalize_images=False``.

    ``depth_encoding``: ``linear`` feeds metres / 255 (the near obstacles that matter then span
    only the first few hundredths of the range); ``inverse`` feeds 1 / metres (near 1, the sky
    1/255, a missing map 0), which spreads the near range out.
    """

    def __init__(self, observation_space: spaces.Dict, cnn_dim: int = 256, scale_depth: bool = False,
                 depth_encoding: str = "linear"):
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
        if depth_encoding not in ("linear", "inverse"):
            raise ValueError(f"depth_encoding {depth_encoding!r} is not 'linear' or 'inverse'")
        self.inverse = depth_encoding == "inverse"

    def encode(self, depth: th.Tensor) -> th.Tensor:
        """The CNN's input from the depth maps as SB3 passes them (metres / 255, 0 where missing)."""
        depth = depth.float() * self.scale
        if not self.inverse:
            return depth
        metres = depth * 255.0
        return th.where(metres > 0.5, 1.0 / metres.clamp(min=1.0), th.zeros_like(metres))

    def forward(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        return th.cat([self.linear(self.cnn(self.encode(obs["depth"]))), obs["vec"].float()], dim=1)


def _cat(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> dict[str, th.Tensor]:
    """Two Dict-observation batches as one (b cast to a's dtypes)."""
    return {k: th.cat([a[k], b[k].to(a[k].dtype)]) for k in a}


class DoubleDQN(DQN):
    """DQN with the double-DQN target; everything else (and ``load``) is SB3's.

    Extra args (saved with the model): demo_fraction, the share of each batch drawn from the
    demonstrations; demo_margin, the margin l of the large-margin loss; demo_weight, its weight.
    The demonstrations themselves are not saved: attach them again after ``load``.
    """

    def __init__(self, *args, demo_fraction: float = 0.25, demo_margin: float = 0.8, demo_weight: float = 1.0,
                 **kwargs):
        self.demo_fraction, self.demo_margin, self.demo_weight = demo_fraction, demo_margin, demo_weight
        self.demonstrations = None
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "demonstrations", "_demo_gen"]

    def set_demonstrations(self, demos, seed: int = 0) -> None:
        """Attach a ``Demonstrations`` set (nav.demos) that every batch draws from from now on."""
        self.demonstrations = demos
        self._demo_gen = np.random.default_rng(seed)

    def _demo_batch(self, k: int):
        d = self.demonstrations
        i = self._demo_gen.integers(len(d), size=k)
        dev = self.device

        def obs(o):
            return {key: th.as_tensor(v[i], device=dev) for key, v in o.items()}

        return (obs(d.obs), th.as_tensor(d.actions[i, None], device=dev), th.as_tensor(d.rewards[i, None], device=dev),
                obs(d.next_obs), th.as_tensor(d.dones[i, None], device=dev), th.as_tensor(d.expert[i], device=dev))

    def target_q_values(self, replay_data) -> th.Tensor:
        """(batch, 1) TD targets: r + (1 - done) * gamma * Q_target(s', argmax_a Q_online(s', a))."""
        discounts = replay_data.discounts if getattr(replay_data, "discounts", None) is not None else self.gamma
        return self._double_target(replay_data.next_observations, replay_data.rewards, replay_data.dones, discounts)

    def _double_target(self, next_obs, rewards, dones, discounts) -> th.Tensor:
        with th.no_grad():
            next_actions = self.q_net(next_obs).argmax(dim=1, keepdim=True)
            next_q = th.gather(self.q_net_target(next_obs), 1, next_actions)
            return rewards + (1 - dones) * discounts * next_q

    def _gradient_step(self, loss: th.Tensor) -> None:
        self.policy.optimizer.zero_grad()
        loss.backward()
        th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
        self.policy.optimizer.step()

    def pretrain_on_demonstrations(self, gradient_steps: int, learning_rate: float | None = None) -> float:
        """DQfD's pre-training phase: double-DQN TD plus the large-margin loss on batches of the
        attached demonstrations only, the target network synced every target_update_interval
        steps and at the end. Calibrates a classifier's outputs into Q-values before online RL.
        Returns the mean loss over the last 100 steps."""
        self.policy.set_training_mode(True)
        losses = []
        with learning_rate_of(self.policy.optimizer, learning_rate):
            for i in range(gradient_steps):
                obs, actions, rewards, next_obs, dones, expert = self._demo_batch(self.batch_size)
                target = self._double_target(next_obs, rewards, dones, self.gamma)
                q = self.q_net(obs)
                loss = F.smooth_l1_loss(th.gather(q, 1, actions), target)
                loss = loss + self.demo_weight * large_margin_loss(q, expert, self.demo_margin)
                losses.append(loss.item())
                self._gradient_step(loss)
                if (i + 1) % self.target_update_interval == 0:
                    self.q_net_target.load_state_dict(self.q_net.state_dict())
        self.q_net_target.load_state_dict(self.q_net.state_dict())
        self.policy.set_training_mode(False)
        return float(np.mean(losses[-100:])) if losses else 0.0

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses, margins = [], []
        n_demo = round(batch_size * self.demo_fraction) if self.demonstrations is not None else 0
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size - n_demo, env=self._vec_normalize_env)
            if not n_demo:
                target = self.target_q_values(replay_data)
                obs, actions = replay_data.observations, replay_data.actions.long()
            else:  # one batch: replay samples first, then demonstrations; one target pass for both
                d_obs, d_act, d_rew, d_next, d_done, expert = self._demo_batch(n_demo)
                discounts = getattr(replay_data, "discounts", None)
                if discounts is None:
                    discounts = th.full_like(replay_data.rewards, self.gamma)
                target = self._double_target(
                    _cat(replay_data.next_observations, d_next), th.cat([replay_data.rewards, d_rew]),
                    th.cat([replay_data.dones, d_done]), th.cat([discounts, th.full_like(d_rew, self.gamma)]))
                obs, actions = _cat(replay_data.observations, d_obs), th.cat([replay_data.actions.long(), d_act])
            q = self.q_net(obs)
            loss = F.smooth_l1_loss(th.gather(q, 1, actions), target)
            if n_demo:
                margin = large_margin_loss(q[-n_demo:], expert, self.demo_margin)
                margins.append(margin.item())
                loss = loss + self.demo_weight * margin
            losses.append(loss.item())
            self._gradient_step(loss)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
        if margins:
            self.logger.record("train/margin_loss", np.mean(margins))

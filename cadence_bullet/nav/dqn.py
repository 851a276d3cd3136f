"""Double DQN (van Hasselt et al. 2016) as a subclass of stable-baselines3's DQN, and the features
extractor for the env's Dict observation.

SB3's DQN bootstraps with max_a Q_target(s', a); double DQN selects the next action with the
online network and evaluates it with the target network: Q_target(s', argmax_a Q_online(s', a)).
Only the target computation differs, so ``train`` is SB3's with that one line changed. It samples
its batch and adds an auxiliary loss through two hooks (``_sample``, ``_auxiliary_loss``), which
is how :class:`cadence_bullet.nav.dqfd.DQfD` adds its demonstrations on top.

:class:`FactorisedQPolicy` is SB3's ``MultiInputPolicy`` with a factorised Q head (``dqn.q_head``):
the value of a (motion, width) pair is a state value plus a motion advantage plus a width
advantage, so that every transition teaches the width's value whatever the motion, and a loss on
the motions alone (the warm start's) leaves the widths untouched.
"""

from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.dqn.policies import MultiInputPolicy, QNetwork

from cadence_bullet.nav import depth_codec


class DepthStackExtractor(BaseFeaturesExtractor):
    """NatureCNN's layout (kernels and strides 8/4, 4/2, 3/1; ``channels`` filters, NatureCNN's
    32-64-64 by default) over the tau depth maps -> cnn_dim, concatenated with the pose vector. The
    flatten size comes from one trial forward pass.

    SB3 scales uint8 image boxes to [0, 1] before the extractor (``normalize_images=True``, its
    default); pass ``scale_depth=True`` when the policy is built with ``normalize_images=False``.

    ``depth_encoding`` (:func:`cadence_bullet.nav.depth_codec.network_input`): ``linear`` feeds
    metres / 255 (the near obstacles that matter then span only the first few hundredths of the
    range); ``inverse`` feeds 1 / metres, which spreads the near range out.

    Where the observation holds the perceived map (``map``, (C, S, S) uint8, scaled to [0, 1] like
    the depth), a second CNN reads it (``map_channels`` filters: 4 x 4 stride 2, 4 x 4 stride 2,
    3 x 3 stride 1) -> map_dim, concatenated after the depth features; the route's first motions
    (``plan``, (n_motion,) 0 or 1) come last as they are.
    """

    def __init__(self, observation_space: spaces.Dict, cnn_dim: int = 256, scale_depth: bool = False,
                 depth_encoding: str = "linear", channels: tuple[int, int, int] = (32, 64, 64),
                 map_channels: tuple[int, int, int] = (8, 16, 16), map_dim: int = 128):
        depth, vec = observation_space["depth"], observation_space["vec"]
        has_map = "map" in observation_space.spaces
        n_plan = int(np.prod(observation_space["plan"].shape)) if "plan" in observation_space.spaces else 0
        super().__init__(observation_space,
                         features_dim=cnn_dim + int(np.prod(vec.shape)) + (map_dim if has_map else 0) + n_plan)
        c, h, w = depth.shape
        k1, k2 = (8, 4) if min(h, w) >= 36 else (4, 2)  # small maps: smaller first kernel and stride
        c1, c2, c3 = channels
        self.cnn = th.nn.Sequential(
            th.nn.Conv2d(c, c1, k1, k2), th.nn.ReLU(), th.nn.Conv2d(c1, c2, 4, 2), th.nn.ReLU(),
            th.nn.Conv2d(c2, c3, 3, 1), th.nn.ReLU(), th.nn.Flatten())
        with th.no_grad():
            n = self.cnn(th.zeros(1, c, h, w)).shape[1]
        self.linear = th.nn.Sequential(th.nn.Linear(n, cnn_dim), th.nn.ReLU())
        self.map_cnn = None
        if has_map:
            mc, mh, mw = observation_space["map"].shape
            m1, m2, m3 = map_channels
            self.map_cnn = th.nn.Sequential(
                th.nn.Conv2d(mc, m1, 4, 2, 1), th.nn.ReLU(), th.nn.Conv2d(m1, m2, 4, 2, 1), th.nn.ReLU(),
                th.nn.Conv2d(m2, m3, 3, 1, 1), th.nn.ReLU(), th.nn.Flatten())
            with th.no_grad():
                n_map = self.map_cnn(th.zeros(1, mc, mh, mw)).shape[1]
            self.map_linear = th.nn.Sequential(th.nn.Linear(n_map, map_dim), th.nn.ReLU())
        self.scale = 1.0 / 255.0 if scale_depth else 1.0  # SB3's own uint8 scaling, where it is off
        depth_codec.network_input(th.zeros(1), depth_encoding)  # refuses an unknown encoding here
        self.depth_encoding = depth_encoding

    def _scaled(self, image: th.Tensor) -> th.Tensor:
        """A uint8 image box as SB3 passes it, in [0, 1]: as it is where SB3 has scaled it already
        (no copy of the batch), else scaled here."""
        return image.float() if self.scale == 1.0 else image.float() * self.scale

    def encode(self, depth: th.Tensor) -> th.Tensor:
        """The CNN's input from the depth maps as SB3 passes them (metres / 255, 0 where missing)."""
        return depth_codec.network_input(self._scaled(depth), self.depth_encoding)

    def forward(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        parts = [self.linear(self.cnn(self.encode(obs["depth"]))), obs["vec"].float()]
        if self.map_cnn is not None:
            parts.append(self.map_linear(self.map_cnn(self._scaled(obs["map"]))))
        if "plan" in obs:
            parts.append(obs["plan"].float())
        return th.cat(parts, dim=1)


class FactorisedQHead(th.nn.Module):
    """Q(s, m, w) = V(s) + A_m(s) - mean_m A_m(s) + A_w(s) - mean_w A_w(s), laid out as the env's
    joint action index a = m + n_motions * w: (batch, features) -> (batch, n_motions * n_widths).

    The hidden layers (``net_arch``) are shared; three linear outputs give V, the n_motions motion
    advantages and the n_widths width advantages (a dueling head, Wang et al. 2016, with the
    action split into its two parts as in action branching, Tavakoli et al. 2018). The width
    output starts at zero, so every width ties until TD updates (rewards that price the width's
    energy, next observations that show its depth) tell them apart. With one width it is a
    dueling head over the motions.
    """

    def __init__(self, features_dim: int, net_arch: list[int], n_motions: int, n_widths: int,
                 activation_fn: type[th.nn.Module] = th.nn.ReLU):
        super().__init__()
        self.n_motions, self.n_widths = n_motions, n_widths
        self.trunk = th.nn.Sequential(*create_mlp(features_dim, -1, net_arch, activation_fn))
        hidden = net_arch[-1] if net_arch else features_dim
        self.value = th.nn.Linear(hidden, 1)
        self.motion = th.nn.Linear(hidden, n_motions)
        self.width = th.nn.Linear(hidden, n_widths)
        th.nn.init.zeros_(self.width.weight)
        th.nn.init.zeros_(self.width.bias)

    def motion_values(self, features: th.Tensor) -> th.Tensor:
        """(batch, n_motions) V + centred motion advantages: the joint Q-values without the width's
        part (a constant over the motions), what a loss on the motions alone compares."""
        h = self.trunk(features)
        a = self.motion(h)
        return self.value(h) + a - a.mean(1, keepdim=True)

    def forward(self, features: th.Tensor) -> th.Tensor:
        h = self.trunk(features)
        a, b = self.motion(h), self.width(h)
        q = (self.value(h) + a - a.mean(1, keepdim=True))[:, None, :] + (b - b.mean(1, keepdim=True))[:, :, None]
        return q.reshape(len(features), self.n_widths * self.n_motions)


def masked_q(q: th.Tensor, obs: dict[str, th.Tensor]) -> th.Tensor:
    """(batch, n_actions) Q-values with the actions whose motion cannot move the drone set to -inf,
    where the observation says which can (``movable``, ``nav.mask_blocked_moves``; every width of a
    motion alike); the Q-values themselves where it does not. For choosing actions only: the TD
    loss reads the unmasked values."""
    movable = obs.get("movable") if isinstance(obs, dict) else None
    if movable is None:
        return q
    ok = movable.bool().repeat(1, q.shape[1] // movable.shape[1])  # a = motion + n_motions * width
    return q.masked_fill(~ok, float("-inf"))


class MaskedQPolicy(MultiInputPolicy):
    """SB3's MultiInputPolicy that chooses only among the motions the observation calls movable
    (:func:`masked_q`)."""

    def _predict(self, observation, deterministic: bool = True) -> th.Tensor:
        return masked_q(self.q_net(observation), observation).argmax(dim=1).reshape(-1)


class FactorisedQPolicy(MaskedQPolicy):
    """SB3's MultiInputPolicy whose Q-networks end in a :class:`FactorisedQHead`; ``n_widths``: the
    widths the action space holds (its size is n_motions x n_widths), 1 outside adaptive mode."""

    def __init__(self, *args, n_widths: int = 1, **kwargs):
        self.n_widths = n_widths
        super().__init__(*args, **kwargs)

    def make_q_net(self) -> QNetwork:
        net = super().make_q_net()
        n = int(self.action_space.n)
        if n % self.n_widths:
            raise ValueError(f"{n} actions are not n_motions x {self.n_widths} widths")
        net.q_net = FactorisedQHead(net.features_dim, list(self.net_arch), n // self.n_widths, self.n_widths,
                                    self.activation_fn).to(self.device)
        return net

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "n_widths": self.n_widths}


def supervised_logits(q_net: QNetwork, obs: dict[str, th.Tensor], expert: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """What a supervised loss on expert sets compares: the (batch, n_actions) Q-values and the
    (batch, n_actions) bool expert mask, or, for a factorised head, the (batch, n_motions) motion
    values and the motions expert at some width, so that the width output gets no gradient."""
    head = q_net.q_net
    if not isinstance(head, FactorisedQHead):
        return q_net(obs), expert
    motions = expert.reshape(len(expert), head.n_widths, head.n_motions).any(1)
    return head.motion_values(q_net.extract_features(obs, q_net.features_extractor)), motions


class DoubleDQN(DQN):
    """DQN with the double-DQN target; everything else (and ``load``) is SB3's."""

    auxiliary_loss_name = "auxiliary_loss"
    """The logger key of ``_auxiliary_loss`` (a subclass names its own)."""

    def target_q_values(self, replay_data) -> th.Tensor:
        """(batch, 1) TD targets: r + (1 - done) * gamma * Q_target(s', argmax_a Q_online(s', a))."""
        discounts = replay_data.discounts if getattr(replay_data, "discounts", None) is not None else self.gamma
        return self._double_target(replay_data.next_observations, replay_data.rewards, replay_data.dones, discounts)

    def _double_target(self, next_obs, rewards, dones, discounts) -> th.Tensor:
        with th.no_grad():
            next_actions = masked_q(self.q_net(next_obs), next_obs).argmax(dim=1, keepdim=True)
            next_q = th.gather(self.q_net_target(next_obs), 1, next_actions)
            return rewards + (1 - dones) * discounts * next_q

    def _gradient_step(self, loss: th.Tensor) -> None:
        self.policy.optimizer.zero_grad()
        loss.backward()
        th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
        self.policy.optimizer.step()

    def _sample(self, batch_size: int):
        """(observations, (batch, 1) actions, (batch, 1) TD targets, anything the auxiliary loss needs)."""
        replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
        return replay_data.observations, replay_data.actions.long(), self.target_q_values(replay_data), None

    def _auxiliary_loss(self, q: th.Tensor, aux) -> th.Tensor | None:
        """An extra loss on the batch's (batch, n_actions) Q-values, or None (plain double DQN)."""
        return None

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses, extras = [], []
        for _ in range(gradient_steps):
            obs, actions, target, aux = self._sample(batch_size)
            q = self.q_net(obs)
            loss = F.smooth_l1_loss(th.gather(q, 1, actions), target)
            extra = self._auxiliary_loss(q, aux)
            if extra is not None:
                extras.append(extra.item())
                loss = loss + extra
            losses.append(loss.item())
            self._gradient_step(loss)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
        if extras:
            self.logger.record(f"train/{self.auxiliary_loss_name}", np.mean(extras))

"""DQfD (Hester et al. 2018) over the double DQN: a permanent set of demonstrations, a share of
every batch drawn from it, and a large-margin loss on those samples that keeps the expert actions
ahead of the others; plus DQfD's pre-training phase on the demonstrations alone.
"""

from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F

from cadence_bullet.nav.dqn import DoubleDQN
from cadence_bullet.nav.warm_start import learning_rate_of


def large_margin_loss(q: th.Tensor, expert: th.Tensor, margin: float) -> th.Tensor:
    """DQfD's supervised loss max_a [Q(s, a) + l(a)] - max_{a expert} Q(s, a), l = margin for
    non-expert actions and 0 for expert ones; the mean over the batch (0 once every expert action
    leads every other by the margin)."""
    best_any = (q + margin * (~expert).float()).max(1).values
    best_expert = q.masked_fill(~expert, float("-inf")).max(1).values
    return (best_any - best_expert).mean()


def _cat(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> dict[str, th.Tensor]:
    """Two Dict-observation batches as one (b cast to a's dtypes)."""
    return {k: th.cat([a[k], b[k].to(a[k].dtype)]) for k in a}


class DQfD(DoubleDQN):
    """Double DQN with DQfD's demonstrations.

    Extra args (saved with the model): demo_fraction, the share of each batch drawn from the
    demonstrations; demo_margin, the margin l of the large-margin loss; demo_weight, its weight
    (the logged ``train/margin_loss`` is the weighted term). The demonstrations themselves are not
    saved: attach them again after ``load``. Without them it trains as the plain double DQN.
    """

    auxiliary_loss_name = "margin_loss"

    def __init__(self, *args, demo_fraction: float = 0.25, demo_margin: float = 0.8, demo_weight: float = 1.0,
                 **kwargs):
        self.demo_fraction, self.demo_margin, self.demo_weight = demo_fraction, demo_margin, demo_weight
        self.demonstrations = None
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "demonstrations", "_demo_gen"]

    def set_demonstrations(self, demos, seed: int = 0) -> None:
        """Attach a ``Demonstrations`` set (nav.warm_start) that every batch draws from from now on."""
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

    def _sample(self, batch_size: int):
        """Replay samples first, then ``demo_fraction`` of the batch from the demonstrations; one
        target pass for both."""
        n_demo = round(batch_size * self.demo_fraction) if self.demonstrations is not None else 0
        if not n_demo:
            return super()._sample(batch_size)
        replay_data = self.replay_buffer.sample(batch_size - n_demo, env=self._vec_normalize_env)
        d_obs, d_act, d_rew, d_next, d_done, expert = self._demo_batch(n_demo)
        discounts = getattr(replay_data, "discounts", None)
        if discounts is None:
            discounts = th.full_like(replay_data.rewards, self.gamma)
        target = self._double_target(
            _cat(replay_data.next_observations, d_next), th.cat([replay_data.rewards, d_rew]),
            th.cat([replay_data.dones, d_done]), th.cat([discounts, th.full_like(d_rew, self.gamma)]))
        obs, actions = _cat(replay_data.observations, d_obs), th.cat([replay_data.actions.long(), d_act])
        return obs, actions, target, expert

    def _auxiliary_loss(self, q: th.Tensor, expert) -> th.Tensor | None:
        if expert is None:
            return None
        return self.demo_weight * large_margin_loss(q[-len(expert):], expert, self.demo_margin)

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

"""Which off-policy algorithm trains the policy (``dqn.algorithm``), built and loaded in one place.

``make_model(env, cfg)`` is what the trainer, the benchmark and the tests build a model with;
``load_policy`` reads a saved one back with the class it was saved from. A new variant is one more
entry in ``ALGORITHMS`` (and the config's ``Algorithm`` literal).
"""

from __future__ import annotations

from pathlib import Path

from stable_baselines3 import DQN

from cadence_bullet.config import Preset
from cadence_bullet.nav.dqfd import DQfD
from cadence_bullet.nav.dqn import DepthStackExtractor, DoubleDQN, FactorisedQPolicy, MaskedQPolicy

ALGORITHMS = {"double_dqn": DoubleDQN, "dqn": DQN}
CLASSES = {c.__name__: c for c in (DoubleDQN, DQfD, DQN)}


def model_class(cfg: Preset) -> type:
    """The class ``make_model`` builds: DQfD over the double DQN where the warm start's
    demonstrations are used by DQfD."""
    if cfg.dqn.algorithm == "double_dqn" and cfg.warm_start.demo_paths > 0 and cfg.dqfd.used:
        return DQfD
    return ALGORITHMS[cfg.dqn.algorithm]


def make_model(env, cfg: Preset, seed: int = 0, tensorboard_log: str | Path | None = None):
    """The model of ``cfg`` (its ``dqn`` and ``dqfd`` sections) on ``env`` (a CadenceNavEnv or a
    VecEnv of them, :func:`cadence_bullet.nav.env.training_envs`): the depth-stack CNN features
    extractor, SB3's MultiInputPolicy (its factorised-head variant for ``dqn.q_head``
    factorised), exploration over ``dqn.exploration_steps`` transitions, n-step returns for
    ``dqn.n_steps`` > 1."""
    cls, d, q = model_class(cfg), cfg.dqn, cfg.dqfd
    extra = ({"demo_fraction": q.demo_in_batch, "demo_margin": q.demo_margin, "demo_weight": q.demo_margin_weight}
             if cls is DQfD else {})
    policy, head = (MaskedQPolicy if cfg.nav.mask_blocked_moves else "MultiInputPolicy"), {}
    if d.q_head == "factorised":
        nav_env = (env.envs[0] if hasattr(env, "envs") else env).unwrapped
        policy, head = FactorisedQPolicy, {"n_widths": int(nav_env.action_space.n) // nav_env.n_motion}
    if d.n_steps > 1:
        from cadence_bullet.nav.replay import DictNStepReplayBuffer

        extra.update(replay_buffer_class=DictNStepReplayBuffer,
                     replay_buffer_kwargs={"n_steps": d.n_steps, "gamma": d.gamma})
    return cls(policy, env, learning_rate=d.learning_rate, buffer_size=d.buffer_size,
               learning_starts=d.learning_starts, batch_size=d.batch_size, gamma=d.gamma, train_freq=d.train_freq,
               gradient_steps=d.gradient_steps, target_update_interval=d.target_update_interval,
               exploration_fraction=min(1.0, d.exploration_steps / d.total_timesteps),
               exploration_initial_eps=d.exploration_initial_eps, exploration_final_eps=d.exploration_final_eps,
               seed=seed, verbose=0, tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
               policy_kwargs={"features_extractor_class": DepthStackExtractor, "net_arch": list(d.net_arch),
                              "features_extractor_kwargs": {"depth_encoding": d.depth_encoding,
                                                            "channels": tuple(d.cnn_channels),
                                                            "cnn_dim": d.cnn_features,
                                                            "map_channels": tuple(d.map_cnn_channels),
                                                            "map_dim": d.map_features}, **head}, **extra)


def load_policy(path: str | Path, class_name: str = "DQfD", env=None):
    """A saved model, loaded with its class (a run folder's ``model_class``)."""
    return CLASSES[class_name].load(path, env=env)

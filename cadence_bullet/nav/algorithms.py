"""Which off-policy algorithm trains the policy (``dqn.algorithm``), built and loaded in one place.

``make_model(env, cfg)`` is what the trainer, the benchmark and the tests build a model with;
``load_model`` reads a saved one back with the class it was saved from. A new variant is one more
entry in ``ALGORITHMS`` (and the config's ``Algorithm`` literal).
"""

from __future__ import annotations

from pathlib import Path

from stable_baselines3 import DQN

from cadence_bullet.config import DQNConfig
from cadence_bullet.nav.dqfd import DQfD
from cadence_bullet.nav.dqn import DepthStackExtractor, DoubleDQN

ALGORITHMS = {"double_dqn": DoubleDQN, "dqn": DQN}
CLASSES = {c.__name__: c for c in (DoubleDQN, DQfD, DQN)}


def model_class(d: DQNConfig) -> type:
    """The class ``make_model`` builds: DQfD over the double DQN where demonstrations are used."""
    if d.algorithm == "double_dqn" and d.demo_paths > 0 and (d.demo_in_batch > 0 or d.dqfd_pretrain_steps > 0):
        return DQfD
    return ALGORITHMS[d.algorithm]


def make_model(env, d: DQNConfig, seed: int = 0, tensorboard_log: str | Path | None = None):
    """The model of ``d`` on ``env`` (a CadenceNavEnv or a VecEnv of them): the depth-stack CNN
    features extractor, SB3's MultiInputPolicy, exploration over ``exploration_steps``."""
    cls = model_class(d)
    extra = ({"demo_fraction": d.demo_in_batch, "demo_margin": d.demo_margin, "demo_weight": d.demo_margin_weight}
             if cls is DQfD else {})
    return cls("MultiInputPolicy", env, learning_rate=d.learning_rate, buffer_size=d.buffer_size,
               learning_starts=d.learning_starts, batch_size=d.batch_size, gamma=d.gamma, train_freq=d.train_freq,
               target_update_interval=d.target_update_interval,
               exploration_fraction=min(1.0, d.exploration_steps / d.total_timesteps),
               exploration_initial_eps=d.exploration_initial_eps, exploration_final_eps=d.exploration_final_eps,
               seed=seed, verbose=0, tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
               policy_kwargs={"features_extractor_class": DepthStackExtractor, "net_arch": list(d.net_arch),
                              "features_extractor_kwargs": {"depth_encoding": d.depth_encoding}}, **extra)


def load_model(path: str | Path, class_name: str = "DQfD", env=None):
    """A saved model, loaded with its class (a run folder's ``model_class``)."""
    return CLASSES[class_name].load(path, env=env)

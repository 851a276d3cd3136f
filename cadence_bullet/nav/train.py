"""Train a navigation (static, ground_truth) or navigation-and-adaptation (adaptive) policy with
double DQN, the curriculum and validation; resumable after a kill.

With ``dqn.demo_paths`` > 0 the Q-network is first pre-trained as a classifier on A* demonstrations
(``pretrained.zip``). Output folder: ``config.json``; ``checkpoint.zip``, ``replay_buffer.pkl`` and
``state.json`` (the resume point: model, replay buffer, curriculum, counters; the buffer is this
run's own local file); ``best_model.zip`` (best validation success); ``validation.json``;
``test.json`` (the best model on the test paths); ``tb/`` (rollout/, train/, eval/, curriculum/).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from cadence_bullet.config import Preset
from cadence_bullet.data.curriculum import CurriculumSampler
from cadence_bullet.fsutil import atomic_write_json
from cadence_bullet.nav.callbacks import CurriculumCallback, ValidationCallback
from cadence_bullet.nav.demos import collect_demonstrations, pretrain_q_network
from cadence_bullet.nav.dqn import DepthStackExtractor, DoubleDQN
from cadence_bullet.nav.env import CadenceNavEnv
from cadence_bullet.nav.evaluate import evaluate_policy


class _Checkpoint(BaseCallback):
    def __init__(self, out: Path, every: int, schedule: CurriculumSampler, validation: ValidationCallback):
        super().__init__()
        self.out, self.every, self.schedule, self.validation = out, every, schedule, validation

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            save_checkpoint(self.out, self.model, self.schedule, self.validation)
        return True


def save_checkpoint(out: Path, model, schedule: CurriculumSampler, validation: ValidationCallback) -> None:
    """Model, replay buffer and state, each written to a temp name and renamed (a kill mid-save
    leaves the previous checkpoint)."""
    model.save(out / "checkpoint.tmp.zip")
    (out / "checkpoint.tmp.zip").replace(out / "checkpoint.zip")
    model.save_replay_buffer(out / "replay_buffer.tmp.pkl")
    (out / "replay_buffer.tmp.pkl").replace(out / "replay_buffer.pkl")
    atomic_write_json(out / "state.json", {"timesteps": model.num_timesteps, "curriculum": schedule.state_dict(),
                                           "validation": {"episodes": validation.episodes, "best": validation.best,
                                                          "bad": validation.bad, "history": validation.history}})


def train_policy(cache_dir: str | Path, paths_dir: str | Path, out: str | Path, cfg: Preset, mode: str,
                 static_rho: float = 1.0, seed: int = 0, progress: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    d = cfg.dqn
    config = {"mode": mode, "static_rho": static_rho, "seed": seed, "cache": str(cache_dir), "paths": str(paths_dir),
              "nav": dataclasses.asdict(cfg.nav), "dqn": dataclasses.asdict(d), "energy": cfg.energy.profile}
    atomic_write_json(out / "config.json", config)
    env = CadenceNavEnv(cache_dir, paths_dir, cfg, mode=mode, static_rho=static_rho, seed=seed)
    eval_env = CadenceNavEnv(cache_dir, paths_dir, cfg, mode=mode, static_rho=static_rho, seed=seed + 1)
    schedule = CurriculumSampler([len(b) for b in env.by_level], d.burn_in_episodes, d.level_up_episodes,
                                 success_threshold=d.level_up_success or None, seed=seed)
    validation = ValidationCallback(eval_env, out, d.val_every_episodes, d.val_paths, d.patience)
    if (out / "checkpoint.zip").is_file():  # resume
        model = DoubleDQN.load(out / "checkpoint.zip", env=env)
        model.load_replay_buffer(out / "replay_buffer.pkl")
        state = json.loads((out / "state.json").read_text())
        schedule.load_state_dict(state["curriculum"])
        v = state["validation"]
        validation.episodes, validation.best, validation.bad, validation.history = (
            v["episodes"], v["best"], v["bad"], v["history"])
        reset = False
    else:
        model = DoubleDQN(
            "MultiInputPolicy", env, learning_rate=d.learning_rate, buffer_size=d.buffer_size,
            learning_starts=d.learning_starts, batch_size=d.batch_size, gamma=d.gamma, train_freq=d.train_freq,
            target_update_interval=d.target_update_interval,
            exploration_fraction=min(1.0, d.exploration_steps / d.total_timesteps),
            exploration_final_eps=d.exploration_final_eps, seed=seed, verbose=0, tensorboard_log=str(out / "tb"),
            policy_kwargs={"features_extractor_class": DepthStackExtractor, "net_arch": list(d.net_arch)})
        reset = True
        if d.demo_paths > 0:  # warm start on A* demonstrations before any RL
            obs, actions = collect_demonstrations(env, d.demo_paths, seed)
            acc = pretrain_q_network(model, obs, actions, d.pretrain_epochs, seed=seed)
            config["pretrain"] = {"transitions": int(len(actions)), "accuracy": acc}
            atomic_write_json(out / "config.json", config)
            model.save(out / "pretrained.zip")
    remaining = d.total_timesteps - model.num_timesteps
    if remaining > 0:
        callbacks = CallbackList([CurriculumCallback(schedule), validation,
                                  _Checkpoint(out, d.checkpoint_steps, schedule, validation)])
        model.learn(remaining, callback=callbacks, reset_num_timesteps=reset, progress_bar=progress,
                    tb_log_name="dqn")
        save_checkpoint(out, model, schedule, validation)
    atomic_write_json(out / "validation.json", validation.history)
    best = DoubleDQN.load(out / "best_model.zip", env=env) if (out / "best_model.zip").is_file() else model
    test_summary, records = evaluate_policy(best, eval_env, "test")
    atomic_write_json(out / "test.json", {"summary": test_summary, "paths": records})
    return {"timesteps": model.num_timesteps, "validations": len(validation.history),
            "best_val_success": validation.best, "test": test_summary}

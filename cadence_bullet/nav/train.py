"""Train a navigation (static, ground_truth) or navigation-and-adaptation (adaptive) policy with
double DQN, the curriculum and validation; resumable after a kill.

Warm start (``warm_start.demo_paths`` > 0, :mod:`cadence_bullet.nav.warm_start`): the Q-network is
first pre-trained as a classifier on A* demonstrations, then for ``warm_start.dagger_rounds`` DAgger
rounds on the states it visits itself, labelled by the planner, then for ``dqfd.dqfd_pretrain_steps``
steps of DQfD's pre-training phase on the demonstrations, which turns the classifier's outputs into
Q-values (``pretrained.zip``); with ``dqfd.demo_in_batch`` > 0 the demonstrations then stay as
DQfD's permanent set (a share of every batch, with the large-margin loss). The model is built by
:func:`cadence_bullet.nav.algorithms.make_model` from ``dqn.algorithm``.

Output folder: ``config.json``; ``checkpoint-*.zip``, ``replay_buffer-*.pkl`` and ``state.json``
(the resume point, one unit: model, replay buffer, curriculum, counters; :mod:`.checkpoints`);
``pretrained.zip`` (the warm start: a kill before the first checkpoint resumes from it);
``best_model.zip`` (the best on validation by ``validation.select``, the warm start included);
``files.json`` (the checksums of both); ``validation.json``; ``test.json`` (the best model on the
test paths, or the last where validation never saved one, named with its checksum under
``scored``; its summary's ``warm_start`` is the warm start's on the same paths); ``timing.json``
(wall seconds: pre-training and its phases, RL summed over resumes, test; the peak resident
memory, GB); ``tb/`` (rollout/, train/, eval/, curriculum/).

RL steps ``dqn.n_envs`` envs side by side (:func:`cadence_bullet.nav.env.training_envs`), with
``dqn.gradient_steps`` of batch ``dqn.batch_size`` every ``dqn.train_freq`` steps of each env.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from cadence_bullet import seeds
from cadence_bullet.config import Preset, validation_select
from cadence_bullet.data.curriculum import CurriculumSampler
from cadence_bullet.errors import CadenceError
from cadence_bullet.folders import OneOrMore
from cadence_bullet.fsutil import atomic_write_json
from cadence_bullet.nav import checkpoints
from cadence_bullet.nav.algorithms import load_policy, make_model
from cadence_bullet.nav.callbacks import CurriculumCallback, ValidationCallback
from cadence_bullet.nav.env import CadenceNavEnv, training_envs
from cadence_bullet.nav.evaluate import evaluate_policy
from cadence_bullet.nav.run import check_resumable, run_record
from cadence_bullet.nav.warm_start import collect_demonstrations, warm_start
from cadence_bullet.outputs import owns_output


class _Checkpoint(BaseCallback):
    """A resumable checkpoint every ``every`` transitions (n_envs arrive per step)."""

    def __init__(self, out: Path, every: int, schedule: CurriculumSampler, validation: ValidationCallback):
        super().__init__()
        self.out, self.every, self.schedule, self.validation = out, every, schedule, validation

    def _on_step(self) -> bool:
        if self.num_timesteps // self.every > (self.num_timesteps - self.training_env.num_envs) // self.every:
            save_checkpoint(self.out, self.model, self.schedule, self.validation)
        return True


def peak_rss_gb() -> float:
    """This process's peak resident memory so far, GB (Linux reports KiB)."""
    import resource

    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2)


def save_checkpoint(out: Path, model, schedule: CurriculumSampler, validation: ValidationCallback) -> None:
    """The resume point (model, replay buffer, curriculum, counters) as one unit
    (:func:`cadence_bullet.nav.checkpoints.save_checkpoint`)."""
    checkpoints.save_checkpoint(out, model, {
        "timesteps": model.num_timesteps, "curriculum": schedule.state_dict(),
        "validation": {"episodes": validation.episodes, "best": validation.best, "bad": validation.bad,
                       "history": validation.history}})


def rl_done(state: dict, cfg: Preset) -> bool:
    """Whether a run's RL is over, from its state.json: the step budget is spent, or validation
    stopped it early (``validation.patience`` evaluations without a better score)."""
    return state["timesteps"] >= cfg.dqn.total_timesteps or state["validation"]["bad"] >= cfg.validation.patience


def run_finished(out: str | Path, cfg: Preset) -> bool:
    """The run folder holds a finished run: its RL is over (:func:`rl_done`) and it was tested."""
    out = Path(out)
    try:
        state = checkpoints.read_state(out)
    except CadenceError:
        return False
    return state is not None and (out / "test.json").is_file() and rl_done(state, cfg)


@owns_output("run")
def train_policy(cache_dir: OneOrMore, paths_dir: OneOrMore, out: str | Path, cfg: Preset, mode: str,
                 static_rho: float = 1.0, seed: int = 0, progress: bool = False, predictions: str | None = None
                 ) -> dict:
    """``cache_dir`` and ``paths_dir``: one world's, or lists of several worlds' (training episodes
    from every world, validation and test on every world's hold-out paths); ``predictions``: which
    depth network's predictions in the caches the policy sees (its 16-hex name; None: the latest)."""
    out = Path(out)
    d = cfg.dqn
    # the envs check the inputs (cache, paths, one world) before anything is written to the run folder
    vec = training_envs(cache_dir, paths_dir, cfg, mode=mode, static_rho=static_rho, seed=seed, model=predictions)
    env = vec.envs[0]  # the warm start's
    eval_env = CadenceNavEnv(cache_dir, paths_dir, cfg, mode=mode, static_rho=static_rho,
                             seed=seeds.derive(seed, "validation env"),
                             backend=env.backends)
    config = run_record(cfg, mode, static_rho, seed, env)
    check_resumable(out, config)
    out.mkdir(parents=True, exist_ok=True)
    if (out / "config.json").is_file():  # a resumed run keeps what its pre-training measured
        config["pretrain"] = json.loads((out / "config.json").read_text()).get("pretrain")
    atomic_write_json(out / "config.json", config)
    timing = json.loads((out / "timing.json").read_text()) if (out / "timing.json").is_file() else {}
    if config.get("pretrain"):
        timing.setdefault("pretrain_s", config["pretrain"]["seconds"])
    c, w = cfg.curriculum, cfg.warm_start
    schedule = CurriculumSampler([len(b) for b in env.by_level], c.burn_in_episodes, c.level_up_episodes,
                                 success_threshold=c.level_up_success or None, success_window=c.level_up_window,
                                 seed=seed)
    v = cfg.validation
    validation = ValidationCallback(eval_env, out, v.val_every_episodes, v.val_paths, v.patience,
                                    select=validation_select(v.select, mode))
    stopped = False
    checkpoints.remove_unnamed(out)  # a killed save's files
    state = checkpoints.read_state(out)
    if (state and "checkpoint" in state) or (out / "pretrained.zip").is_file():  # resume
        resume_rl = bool(state and "checkpoint" in state)
        model = load_policy(checkpoints.model_file(out, "last" if resume_rl else "warm_start"), config["model_class"],
                           vec)
        reset = not resume_rl
        if resume_rl:
            # a run stopped early by validation is over too: it is tested again, not trained on
            stopped = rl_done(state, cfg)
            if not stopped:  # a finished run needs no buffer to be tested again
                model.load_replay_buffer(checkpoints.replay_buffer_file(out, state))
            schedule.load_state_dict(state["curriculum"])
            v = state["validation"]
            validation.restore(v["episodes"], v["best"], v["bad"], v["history"])
    else:
        model = make_model(vec, cfg, seed, tensorboard_log=out / "tb")
        reset = True
        if w.demo_paths > 0:  # warm start on A* demonstrations before any RL
            pre = warm_start(model, env, cfg, seed)
            timing["pretrain_s"] = pre["seconds"]
            timing["pretrain_phases_s"] = pre["phases_s"]
            config["pretrain"] = pre
            atomic_write_json(out / "config.json", config)
            checkpoints.save_model(out, "pretrained.zip", model)
    remaining = 0 if stopped else d.total_timesteps - model.num_timesteps
    resumed_without_demos = getattr(model, "demonstrations", False) is None
    if remaining > 0 and resumed_without_demos and w.demo_paths > 0 and cfg.dqfd.demo_in_batch > 0:
        # resumed: the demonstrations are rebuilt (deterministic from the seed), not saved
        model.set_demonstrations(collect_demonstrations(env, w.demo_paths, seed, w.demo_all_optimal,
                                                         expert=w.expert), seed)
    if remaining > 0:
        callbacks = CallbackList([CurriculumCallback(schedule), validation,
                                  _Checkpoint(out, d.checkpoint_steps, schedule, validation)])
        started = time.perf_counter()
        model.learn(remaining, callback=callbacks, reset_num_timesteps=reset, progress_bar=progress,
                    tb_log_name="dqn")
        save_checkpoint(out, model, schedule, validation)
        timing["rl_s"] = round(timing.get("rl_s", 0.0) + time.perf_counter() - started, 1)  # over every resume
    atomic_write_json(out / "validation.json", validation.history)
    scored = "best" if (out / checkpoints.CHECKPOINTS["best"]).is_file() else "last"
    best_file = checkpoints.model_file(out, scored)
    best = load_policy(best_file, config["model_class"], vec)
    started = time.perf_counter()
    test_summary, records = evaluate_policy(best, eval_env, "test")
    test_summary["scored"] = checkpoints.checkpoint_record(out, scored, best_file)
    timing["test_s"] = round(time.perf_counter() - started, 1)
    if (out / "pretrained.zip").is_file():  # what RL bought over its warm start, on the same paths
        warm = load_policy(checkpoints.model_file(out, "warm_start"), config["model_class"], vec)
        test_summary["warm_start"] = {k: v for k, v in evaluate_policy(warm, eval_env, "test")[0].items()
                                      if k != "success_per_level"}
    timing["peak_rss_gb"] = max(timing.get("peak_rss_gb", 0.0), peak_rss_gb())  # over every resume
    atomic_write_json(out / "timing.json", timing)
    atomic_write_json(out / "test.json", {"summary": test_summary, "paths": records})
    return {"timesteps": model.num_timesteps, "validations": len(validation.history),
            "best_val_score": validation.best, "selected_by": validation.select, "test": test_summary}

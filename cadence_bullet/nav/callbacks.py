"""SB3 callbacks: the curriculum across vectorised envs, and periodic validation with early
stopping and the best checkpoint."""

from __future__ import annotations

from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback, EventCallback, StopTrainingOnNoModelImprovement

from cadence_bullet.data.curriculum import CurriculumSampler
from cadence_bullet.nav.checkpoints import save_model
from cadence_bullet.nav.env import CadenceNavEnv
from cadence_bullet.nav.evaluate import evaluate_policy


class CurriculumCallback(BaseCallback):
    """Owns the schedule (burn-in, level-up every N episodes or on success, counted over all envs)
    and pushes the highest unlocked level to every env through ``env_method``, so that it works
    with SubprocVecEnv; each env keeps drawing 70 / 30 from its own seeded sampler."""

    def __init__(self, schedule: CurriculumSampler, verbose: int = 0):
        super().__init__(verbose)
        self.schedule = schedule
        self._pushed = -1

    def _on_training_start(self) -> None:
        self._push()

    def _push(self) -> None:
        if self.schedule.unlocked != self._pushed:
            self.training_env.env_method("set_curriculum_unlocked", self.schedule.unlocked)
            self._pushed = self.schedule.unlocked
            self.logger.record("curriculum/level", self.schedule.level)

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self.schedule.sample()  # counts the episode and applies the fixed schedule
                self.schedule.report(self.schedule.level if info.get("level") is None else info["level"],
                                     bool(info.get("is_success")))
        self._push()
        return True


SELECT_KEYS = {"success": "success_rate", "return": "mean_return"}
"""validation.select -> the key of the validation summary that the best model maximises."""


class ValidationCallback(EventCallback):
    """At the start and every ``every_episodes`` training episodes: evaluate on the validation paths, log
    eval/success_rate, eval/mean_energy_mJ, eval/mean_steps, eval/mean_return, keep the best model by
    ``select`` (SELECT_KEYS); SB3's ``StopTrainingOnNoModelImprovement`` stops training after
    ``patience`` evaluations without a better score (it reads ``best_mean_reward``, here the best
    validation score)."""

    def __init__(self, eval_env: CadenceNavEnv, out: Path, every_episodes: int, n_paths: int | None = None,
                 patience: int = 10, verbose: int = 0, select: str = "success"):
        # SB3's stopper allows max_no_improvement_evals evaluations without improvement, then stops
        self.stopper = StopTrainingOnNoModelImprovement(max_no_improvement_evals=patience - 1)
        super().__init__(self.stopper, verbose)
        self.eval_env, self.out = eval_env, Path(out)
        self.every, self.n_paths, self.patience = every_episodes, n_paths, patience
        self.select, self.key = select, SELECT_KEYS[select]
        self.episodes = 0
        self.best = -float("inf")
        self.bad = 0
        self.history: list[dict] = []
        self.best_mean_reward = -float("inf")

    def restore(self, episodes: int, best: float, bad: int, history: list[dict]) -> None:
        """Resume the counters of a killed run (its state.json), the stopper's included."""
        self.episodes, self.best, self.bad, self.history = episodes, best, bad, history
        if history:
            self.best_mean_reward = self.stopper.last_best_mean_reward = best
            self.stopper.no_improvement_evals, self.stopper.n_calls = bad, len(history)

    def _on_training_start(self) -> None:
        if not self.history:  # the starting point (a warm-started network) is a candidate too
            self._validate()

    def _on_step(self) -> bool:
        self.episodes += int(sum(self.locals["dones"]))
        if self.episodes < len(self.history) * self.every:
            return True
        return self._validate()

    def _validate(self) -> bool:
        summary, _ = evaluate_policy(self.model, self.eval_env, "val", self.n_paths)
        summary.update(timesteps=self.num_timesteps, episodes=self.episodes)
        self.history.append(summary)
        for k in ("success_rate", "mean_energy_mJ", "mean_steps", "mean_return"):
            self.logger.record(f"eval/{k}", summary[k])
        if summary[self.key] > self.best:
            self.best, self.bad = summary[self.key], 0
            save_model(self.out, "best_model.zip", self.model)
        else:
            self.bad += 1
        self.best_mean_reward = self.best
        return self._on_event()

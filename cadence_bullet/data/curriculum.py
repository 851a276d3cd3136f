"""The paper's curriculum over difficulty levels, as a seeded, stateful, serialisable sampler.

Burn-in on the first level; then the highest unlocked level rises by one every
``level_up_episodes`` episodes (the paper: 10,000) or, with ``success_threshold`` set, when the
training success rate over the last ``success_window`` episodes of that level reaches it. Each
episode comes with probability ``p_highest`` (0.7) from the highest unlocked level and otherwise
uniformly from a lower one; once the last level is unlocked, uniformly from all levels. Levels
with no paths are skipped. Pure Python and numpy: the state is a JSON-able dict, so a trainer can
read it and set it in env workers of another process (``state_dict`` / ``load_state_dict``).
"""

from __future__ import annotations

from collections import deque

import numpy as np


class CurriculumSampler:
    """Args:
        level_sizes: number of paths per level (of the training split).
        burn_in_episodes: episodes on the first level before any level-up.
        level_up_episodes: episodes between level-ups (fixed schedule).
        p_highest: probability of drawing from the highest unlocked level.
        success_threshold: if set, level up on success instead of on the fixed schedule.
        success_window: episodes of the current level the success rate is taken over.
        seed: seed of the sampler's generator.
    """

    def __init__(self, level_sizes: list[int], burn_in_episodes: int = 10000, level_up_episodes: int = 10000,
                 p_highest: float = 0.7, success_threshold: float | None = None, success_window: int = 200,
                 seed: int = 0):
        if not any(level_sizes):
            raise ValueError("the curriculum needs at least one level with paths")
        if not 0.0 <= p_highest <= 1.0:
            raise ValueError(f"p_highest {p_highest} is not in [0, 1]")
        self.level_sizes = [int(s) for s in level_sizes]
        self.levels = [i for i, s in enumerate(self.level_sizes) if s > 0]
        self.burn_in_episodes = int(burn_in_episodes)
        self.level_up_episodes = int(level_up_episodes)
        self.p_highest = float(p_highest)
        self.success_threshold = success_threshold
        self.success_window = int(success_window)
        self.rng = np.random.default_rng(seed)
        self.unlocked = 0  # index into self.levels of the highest unlocked level
        self.episodes = 0
        self.episodes_at_unlock = 0
        self._recent: deque[bool] = deque(maxlen=self.success_window)
        self.driven = False
        """True when another sampler owns the schedule (``drive``): this one then only draws."""

    def drive(self, unlocked: int) -> None:
        """Hand the schedule to its owner (a trainer's sampler): set the highest unlocked level
        (an index into the non-empty levels); from now on this sampler never levels up itself."""
        self.driven = True
        self.unlocked = min(max(int(unlocked), 0), len(self.levels) - 1)

    @property
    def level(self) -> int:
        """The highest unlocked level."""
        return self.levels[self.unlocked]

    @property
    def finished(self) -> bool:
        """True once the last level is unlocked (sampling is then uniform over all levels)."""
        return self.unlocked == len(self.levels) - 1

    def sample(self) -> tuple[int, int]:
        """Draw the next episode: (level, index of a path within that level)."""
        if self.finished:
            level = self.levels[int(self.rng.integers(len(self.levels)))]
        elif self.unlocked == 0 or self.rng.random() < self.p_highest:
            level = self.level
        else:
            level = self.levels[int(self.rng.integers(self.unlocked))]
        self.episodes += 1
        if self.success_threshold is None and not self.finished and not self.driven:
            since = self.episodes - self.burn_in_episodes
            if since >= 0 and since // max(1, self.level_up_episodes) + 1 > self.unlocked:
                self._unlock()
        return level, int(self.rng.integers(self.level_sizes[level]))

    def report(self, level: int, success: bool) -> None:
        """Tell the sampler how an episode of ``level`` ended (drives the success-gated schedule)."""
        if self.success_threshold is None or self.finished or self.driven or level != self.level:
            return
        self._recent.append(bool(success))
        if (self.episodes >= self.burn_in_episodes and len(self._recent) == self.success_window
                and np.mean(self._recent) >= self.success_threshold):
            self._unlock()

    def _unlock(self) -> None:
        self.unlocked = min(self.unlocked + 1, len(self.levels) - 1)
        self.episodes_at_unlock = self.episodes
        self._recent.clear()

    def state_dict(self) -> dict:
        """Everything needed to resume: counters, the window and the generator's state."""
        return {"unlocked": self.unlocked, "episodes": self.episodes, "episodes_at_unlock": self.episodes_at_unlock,
                "recent": list(self._recent), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict) -> None:
        self.unlocked = int(state["unlocked"])
        self.episodes = int(state["episodes"])
        self.episodes_at_unlock = int(state["episodes_at_unlock"])
        self._recent = deque((bool(x) for x in state["recent"]), maxlen=self.success_window)
        self.rng.bit_generator.state = state["rng"]

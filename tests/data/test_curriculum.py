import json
from collections import Counter

import pytest

from cadence_bullet.data.curriculum import CurriculumSampler


def test_burn_in_then_level_up_every_n_episodes():
    s = CurriculumSampler([5] * 11, burn_in_episodes=100, level_up_episodes=50, seed=0)
    levels = [s.sample()[0] for _ in range(100)]
    assert set(levels) == {0} and s.level == 1
    for _ in range(50):
        s.sample()
    assert s.level == 2
    for _ in range(50 * 8):
        s.sample()
    assert s.level == 10 and s.finished


def test_seventy_thirty_then_uniform():
    s = CurriculumSampler([5] * 11, burn_in_episodes=0, level_up_episodes=10**9, seed=1)
    s.unlocked = 4
    c = Counter(s.sample()[0] for _ in range(20000))
    assert abs(c[4] / 20000 - 0.7) < 0.02 and set(c) == {0, 1, 2, 3, 4}
    assert all(abs(c[k] / 20000 - 0.075) < 0.01 for k in range(4))
    s.unlocked = 10
    c = Counter(s.sample()[0] for _ in range(22000))
    assert all(abs(c[k] / 22000 - 1 / 11) < 0.01 for k in range(11))


def test_empty_levels_are_skipped_and_indices_in_range():
    s = CurriculumSampler([3, 0, 4, 0, 2], burn_in_episodes=0, level_up_episodes=1, seed=0)
    for _ in range(200):
        level, i = s.sample()
        assert level in (0, 2, 4) and 0 <= i < [3, 0, 4, 0, 2][level]
    with pytest.raises(ValueError, match="at least one level"):
        CurriculumSampler([0, 0])


def test_success_gated_level_up():
    s = CurriculumSampler([5] * 3, burn_in_episodes=10, success_threshold=0.8, success_window=20, seed=0)
    for i in range(40):
        level, _ = s.sample()
        s.report(level, success=i % 2 == 0)  # 50%: stays
    assert s.level == 0
    for _ in range(20):
        level, _ = s.sample()
        s.report(level, success=True)
    assert s.level == 1


def test_state_round_trip_resumes_identically():
    a = CurriculumSampler([5] * 11, burn_in_episodes=20, level_up_episodes=15, seed=3)
    for _ in range(57):
        a.sample()
    state = json.loads(json.dumps(a.state_dict()))  # JSON-able: can cross a process boundary
    b = CurriculumSampler([5] * 11, burn_in_episodes=20, level_up_episodes=15, seed=99)
    b.load_state_dict(state)
    assert [a.sample() for _ in range(100)] == [b.sample() for _ in range(100)]


def test_a_driven_sampler_never_levels_up_itself():
    s = CurriculumSampler([5, 5, 5], burn_in_episodes=2, level_up_episodes=2, seed=0)
    s.drive(1)
    for _ in range(50):
        s.sample()
        s.report(s.level, True)
    assert s.unlocked == 1 and s.driven
    s.drive(2)
    assert s.finished

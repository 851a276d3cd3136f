"""The reward's parts (cadence_bullet/nav/reward.py), on their own."""

import numpy as np
import pytest

from cadence_bullet.config import apply_overrides, get_preset
from cadence_bullet.nav import reward


def test_a_step_pays_distance_energy_and_time_and_the_ends_pay_their_own():
    nav = get_preset("tiny").nav
    r, reason = reward.step_reward(nav, 10.0, 2.0, False, False)
    assert reason is None
    assert r == pytest.approx(-10.0 * nav.distance_scale_per_m - 2.0 * nav.energy_scale_per_mj - nav.step_penalty)
    assert reward.step_reward(nav, 0.5, 2.0, True, False) == (nav.goal_reward, "goal")
    assert reward.step_reward(nav, 10.0, 2.0, False, True) == (-nav.timeout_penalty, "time_limit")


def test_an_unreachable_state_counts_one_action_more_than_the_farthest():
    nav = apply_overrides(get_preset("tiny"), {"nav": {"shaping_per_action": 0.25}}).nav
    ctg = np.array([0, 3, 7, -1])
    assert reward.potential(nav, ctg, 2) == pytest.approx(-7 * 0.25)
    assert reward.potential(nav, ctg, 3) == pytest.approx(-8 * 0.25)


def test_the_shaping_telescopes_along_a_flight_to_minus_the_start_potential():
    # with gamma 1 the shaping of a whole flight ending at the goal sums to -Phi(start): whatever
    # route is flown, so it cannot change which policy is best (Ng et al. 1999)
    rng = np.random.default_rng(0)
    for _ in range(20):
        phis = list(-rng.integers(1, 30, rng.integers(2, 12)).astype(float))
        steps = zip(phis[:-1], phis[1:], strict=True)
        total = sum(reward.shaping(1.0, before, after, False) for before, after in steps)
        total += reward.shaping(1.0, phis[-1], -99.0, True)  # the goal's potential is 0, whatever is passed
        assert total == pytest.approx(-phis[0])

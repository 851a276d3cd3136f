"""n-step returns over Dict observations (nav.replay)."""

import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer

from cadence_bullet.nav.replay import DictNStepReplayBuffer

SPACE = spaces.Dict({"depth": spaces.Box(0, 255, (2, 3), np.uint8), "vec": spaces.Box(0.0, 1.0, (2,), np.float32)})
GAMMA = 0.9


def _fill(buffer, n_envs: int, steps: int, rng) -> dict:
    """Add ``steps`` transitions per env (episodes ending by goal or time limit at random) and
    return what was written, per buffer row: rewards, dones, timeouts, next 'vec' values."""
    rows = buffer.buffer_size
    log = {k: np.zeros((rows, n_envs)) for k in ("r", "done", "timeout", "next")}
    for t in range(steps):
        r = rng.normal(size=n_envs).astype(np.float32)
        done = rng.random(n_envs) < 0.25
        timeout = done & (rng.random(n_envs) < 0.5)
        obs = {"depth": np.full((n_envs, 2, 3), t % 255, np.uint8), "vec": np.full((n_envs, 2), t, np.float32)}
        nxt = {"depth": obs["depth"], "vec": obs["vec"] + 0.5 + np.arange(n_envs)[:, None] * 1000}
        infos = [{"TimeLimit.truncated": bool(x)} for x in timeout]
        buffer.add(obs, nxt, np.zeros((n_envs, 1)), r, done.astype(np.float32), infos)
        i = t % rows
        log["r"][i], log["done"][i], log["timeout"][i], log["next"][i] = r, done, timeout, nxt["vec"][:, 0]
    return log


def _reference(log, row: int, env: int, n: int, newest: int):
    """Return, discount, goal flag and next 'vec' of one transition by a plain loop."""
    total, k, j = 0.0, 0, row
    while True:
        total += GAMMA ** k * log["r"][j, env]
        if log["done"][j, env] or log["timeout"][j, env] or j == newest or k == n - 1:
            break
        k, j = k + 1, (j + 1) % len(log["r"])
    goal = bool(log["done"][j, env]) and not log["timeout"][j, env]
    return total, GAMMA ** (k + 1), goal, log["next"][j, env]


@pytest.mark.parametrize("n_envs, steps", [(1, 5), (1, 19), (2, 13)])
def test_n_step_samples_match_a_plain_loop_across_episode_ends_and_the_write_pointer(n_envs, steps):
    """Partly filled and wrapped-around buffers: every row's n-step return, bootstrap discount,
    goal flag and next observation are those a plain loop computes, episodes never crossed."""
    rng = np.random.default_rng(n_envs * 100 + steps)
    buffer = DictNStepReplayBuffer(8 * n_envs, SPACE, spaces.Discrete(3), n_envs=n_envs, n_steps=3, gamma=GAMMA)
    log = _fill(buffer, n_envs, steps, rng)
    valid = np.arange(buffer.buffer_size if buffer.full else buffer.pos)
    np.random.seed(0)
    s = buffer._get_samples(valid)
    got_next = s.next_observations["vec"][:, 0].numpy()
    envs = (got_next // 1000).astype(int)  # the env a row was drawn from, tagged in its next 'vec'
    for b, row in enumerate(valid):
        want = _reference(log, row, envs[b], 3, (buffer.pos - 1) % buffer.buffer_size)
        # float32 storage against a float64 loop: 1e-5 covers the rounding of three terms
        assert float(s.rewards[b, 0]) == pytest.approx(want[0], abs=1e-5)
        assert float(s.discounts[b, 0]) == pytest.approx(want[1], rel=1e-6)
        assert bool(s.dones[b, 0]) == want[2] and got_next[b] == pytest.approx(want[3])


def test_one_step_samples_are_the_plain_dict_buffer_s():
    rng = np.random.default_rng(3)
    one = DictNStepReplayBuffer(8, SPACE, spaces.Discrete(3), n_steps=1, gamma=GAMMA)
    plain = DictReplayBuffer(8, SPACE, spaces.Discrete(3))
    _fill(one, 1, 11, rng)
    _fill(plain, 1, 11, np.random.default_rng(3))
    rows = np.arange(8)
    a, b = one._get_samples(rows), plain._get_samples(rows)
    for field in ("rewards", "dones", "actions"):
        assert np.array_equal(getattr(a, field).numpy(), getattr(b, field).numpy())
    for k in SPACE.spaces:
        assert np.array_equal(a.next_observations[k].numpy(), b.next_observations[k].numpy())
    assert np.allclose(a.discounts.numpy(), GAMMA)


def test_the_n_step_switch_trains_a_model_with_the_n_step_buffer(nav_data):
    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.env import CadenceNavEnv

    cache, paths, cfg = nav_data
    cfg = apply_overrides(cfg, {"dqn": {"n_steps": 3, "learning_starts": 50, "buffer_size": 2000}})
    model = make_model(CadenceNavEnv(cache, paths, cfg, mode="adaptive"), cfg)
    assert isinstance(model.replay_buffer, DictNStepReplayBuffer) and model.replay_buffer.n_steps == 3
    model.learn(200)
    assert model._n_updates > 0

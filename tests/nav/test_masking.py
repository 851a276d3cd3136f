"""nav.mask_blocked_moves: the motions the avoidance's free distance lets move the drone, in the
observation, and a policy that chooses among them only."""

import numpy as np
import torch as th

from cadence_bullet.config import apply_overrides
from cadence_bullet.nav.dqn import masked_q
from cadence_bullet.nav.env import CadenceNavEnv


def _env(nav_data, mode="adaptive"):
    cache, paths, cfg = nav_data
    return CadenceNavEnv(cache, paths, apply_overrides(cfg, {"nav": {"mask_blocked_moves": True}}), mode=mode)


def test_movable_says_which_motions_move_the_drone(nav_data):
    env = _env(nav_data, mode="ground_truth")
    gen = np.random.default_rng(0)
    blocked = moved = 0
    for index in range(6):
        obs, _ = env.reset(options={"split": "val", "index": index})
        for _ in range(15):
            e = env.episode
            for a in range(env.n_motion):  # what each motion would do from here, on the motion model
                ix, iy, h, _, _ = env.motion.step(e.ix, e.iy, e.heading, a)
                moves = (ix, iy, h) != (e.ix, e.iy, e.heading)
                assert bool(obs["movable"][a]) == moves, (index, a)
                blocked += not moves
                moved += moves
            obs, _, te, tr, _ = env.step(int(gen.integers(env.n_motion)))
            if te or tr:
                break
    assert blocked > 10 and moved > 100


def test_a_masked_policy_never_chooses_a_blocked_motion_and_the_target_skips_them(nav_data):
    from cadence_bullet.nav.algorithms import make_model

    env = _env(nav_data)
    model = make_model(env, env.cfg, seed=0)
    obs, _ = env.reset(options={"split": "val", "index": 0})
    n_motion, n = env.n_motion, env.action_space.n
    movable = np.zeros(n_motion, np.uint8)
    movable[3] = 1  # one movable motion only
    obs = dict(obs, movable=movable)
    for _ in range(5):
        action, _ = model.predict(obs, deterministic=True)
        assert int(action) % n_motion == 3
    q = th.arange(n, dtype=th.float32)[None].repeat(2, 1)
    both = th.as_tensor(np.stack([movable, np.ones(n_motion, np.uint8)]))
    masked = masked_q(q, {"movable": both})
    assert masked[0].argmax() % n_motion == 3 and masked[1].argmax() == n - 1
    assert th.isinf(masked[0]).sum() == n - n // n_motion
    assert masked_q(q, {"depth": q}) is q  # without the key: unmasked


def test_the_env_with_movable_passes_the_checkers(nav_data):
    import warnings

    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(_env(nav_data), skip_render_check=True)

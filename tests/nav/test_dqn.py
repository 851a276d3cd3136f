from types import SimpleNamespace

import numpy as np
import pytest
import torch as th

from cadence_bullet.nav.dqn import DepthStackExtractor, DoubleDQN
from cadence_bullet.nav.env import CadenceNavEnv


def _model(env, **kw):
    return DoubleDQN("MultiInputPolicy", env, learning_starts=50, buffer_size=2000, batch_size=16,
                     policy_kwargs=dict(features_extractor_class=DepthStackExtractor, net_arch=[64, 64]),
                     seed=0, verbose=0, **kw)


def test_double_dqn_target_uses_the_online_argmax(nav_data):
    cache, paths, cfg = nav_data
    model = _model(CadenceNavEnv(cache, paths, cfg, mode="static"))
    n = model.action_space.n
    online = th.zeros(2, n)
    online[:, 3] = 5.0  # the online network prefers action 3
    target = th.zeros(2, n)
    target[:, 3] = 1.0
    target[:, 7] = 10.0  # the target network would pick 7 (vanilla DQN's max)
    model.q_net = lambda obs: online  # noqa: E731
    model.q_net_target = lambda obs: target  # noqa: E731
    batch = SimpleNamespace(next_observations=None, rewards=th.tensor([[1.0], [2.0]]), dones=th.tensor([[0.0], [1.0]]),
                            discounts=None)
    y = model.target_q_values(batch)
    assert th.allclose(y, th.tensor([[1.0 + model.gamma * 1.0], [2.0]]))  # not 1 + gamma * 10


def test_smoke_train_save_load_round_trip(nav_data, tmp_path):
    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    model = _model(env, train_freq=4, target_update_interval=100)
    model.learn(total_timesteps=600)
    model.save(tmp_path / "m.zip")
    loaded = DoubleDQN.load(tmp_path / "m.zip", env=env)
    obs, _ = env.reset(seed=1)
    batch = {k: th.as_tensor(v[None]) for k, v in obs.items()}
    with th.no_grad():
        assert th.allclose(model.q_net(batch), loaded.q_net(batch))
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = loaded.predict(obs, deterministic=True)
    assert int(a1) == int(a2) and 0 <= int(a1) < env.action_space.n
    assert np.isfinite(model.logger.name_to_value.get("train/loss", 0.0))


@pytest.mark.slow
def test_train_policy_smoke_and_resume(nav_data, tmp_path):
    """The pieces work together on the tiny preset (not that it learns): curriculum pushed to the
    env, validation, checkpoints, best model, test evaluation; a rerun resumes at the end."""
    import json

    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.train import train_policy

    cache, paths, cfg = nav_data
    r = train_policy(cache, paths, tmp_path / "run", cfg, "adaptive", seed=0)
    assert r["timesteps"] >= cfg.dqn.total_timesteps and r["validations"] >= 1
    for f in ("checkpoint.zip", "replay_buffer.pkl", "state.json", "best_model.zip", "test.json", "validation.json"):
        assert (tmp_path / "run" / f).is_file(), f
    test = json.loads((tmp_path / "run" / "test.json").read_text())
    assert test["summary"]["paths"] == 40 and 0.0 <= test["summary"]["success_rate"] <= 1.0
    rec = test["paths"][0]
    assert len(rec["rhos"]) == len(rec["actions"]) + 1 == len(rec["trajectory"])
    state = json.loads((tmp_path / "run" / "state.json").read_text())
    assert state["curriculum"]["episodes"] > 0
    longer = apply_overrides(cfg, {"dqn": {"total_timesteps": 800}})
    r2 = train_policy(cache, paths, tmp_path / "run", longer, "adaptive", seed=0)  # resumes from 600
    assert 800 <= r2["timesteps"] < 1200


def test_pretraining_on_astar_demonstrations_learns_the_expert_actions(nav_data):
    from cadence_bullet.nav.demos import collect_demonstrations, pretrain_q_network

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    obs, actions = collect_demonstrations(env, 100)
    assert len(actions) == len(obs["depth"]) == len(obs["vec"]) and actions.max() < env.n_motion
    model = _model(env, learning_rate=1e-3)
    first = pretrain_q_network(model, obs, actions, epochs=1)
    last = pretrain_q_network(model, obs, actions, epochs=20, seed=1)
    assert last > max(first, 2.0 / env.n_motion)  # well above chance, and rising
    o = {k: th.as_tensor(v[:8]) for k, v in obs.items()}
    with th.no_grad():
        assert th.equal(model.q_net(o), model.q_net_target(o))  # the target starts from the classifier

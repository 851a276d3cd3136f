import hashlib
import json
import zipfile
from types import SimpleNamespace

import numpy as np
import pytest
import torch as th

from cadence_bullet.nav.dqfd import DQfD, large_margin_loss
from cadence_bullet.nav.dqn import DepthStackExtractor, DoubleDQN
from cadence_bullet.nav.env import CadenceNavEnv


def _model(env, **kw):
    """DQfD over the double DQN (a plain double DQN until demonstrations are attached)."""
    return DQfD("MultiInputPolicy", env, learning_starts=50, buffer_size=2000, batch_size=16,
                policy_kwargs=dict(features_extractor_class=DepthStackExtractor, net_arch=[64, 64]),
                seed=0, verbose=0, **kw)


@pytest.mark.numerics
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


def test_depth_encodings(nav_data):
    cache, paths, cfg = nav_data
    space = CadenceNavEnv(cache, paths, cfg, mode="static").observation_space
    metres = th.tensor([0.0, 1.0, 2.0, 10.0, 255.0]).reshape(1, 1, 1, 5)
    sb3_scaled = metres / 255.0  # what SB3's preprocessing hands the extractor
    linear = DepthStackExtractor(space)
    inverse = DepthStackExtractor(space, depth_encoding="inverse")
    assert th.allclose(linear.encode(sb3_scaled), sb3_scaled)
    assert th.allclose(inverse.encode(sb3_scaled).flatten(), th.tensor([0.0, 1.0, 0.5, 0.1, 1 / 255]))
    with pytest.raises(ValueError, match="depth_encoding"):
        DepthStackExtractor(space, depth_encoding="log")


def test_smoke_train_save_load_round_trip(nav_data, tmp_path):
    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    model = _model(env, train_freq=4, target_update_interval=100)
    start = [q.detach().clone() for q in model.q_net.parameters()]
    model.learn(total_timesteps=600)
    # it trained: a gradient step every 4 steps after the first 50, and the weights moved
    assert model._n_updates >= (600 - 50) // 4 - 1
    assert any(not th.equal(a, b) for a, b in zip(start, model.q_net.parameters(), strict=True))
    model.save(tmp_path / "m.zip")
    loaded = DQfD.load(tmp_path / "m.zip", env=env)
    obs, _ = env.reset(seed=1)
    batch = {k: th.as_tensor(v[None]) for k, v in obs.items()}
    with th.no_grad():
        assert th.allclose(model.q_net(batch), loaded.q_net(batch))
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = loaded.predict(obs, deterministic=True)
    assert int(a1) == int(a2) and 0 <= int(a1) < env.action_space.n


@pytest.mark.slow
def test_a_run_stopped_early_by_validation_is_finished_and_tested_again_without_its_buffer(nav_data, tmp_path):
    """Before, a rerun took an early-stopped run (fewer steps than the budget) for a killed one and
    failed on its deleted replay buffer (the study deletes finished runs' buffers)."""

    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.checkpoints import drop_replay_buffer
    from cadence_bullet.nav.train import run_finished, train_policy

    cache, paths, cfg = nav_data
    cfg = apply_overrides(cfg, {"dqn": {"total_timesteps": 5000},
                                "validation": {"patience": 1, "val_every_episodes": 2}})
    r = train_policy(cache, paths, tmp_path / "run", cfg, "ground_truth", seed=0)
    assert r["timesteps"] < 5000 and run_finished(tmp_path / "run", cfg)  # stopped at its second validation
    drop_replay_buffer(tmp_path / "run")
    assert not list((tmp_path / "run").glob("replay_buffer-*.pkl"))
    again = train_policy(cache, paths, tmp_path / "run", cfg, "ground_truth", seed=0)
    assert again["timesteps"] == r["timesteps"] and again["test"]["success_rate"] == r["test"]["success_rate"]
    assert json.loads((tmp_path / "run" / "state.json").read_text())["timesteps"] == r["timesteps"]
    assert not run_finished(tmp_path / "run", apply_overrides(cfg, {"validation": {"patience": 5}}))


@pytest.mark.slow
def test_train_policy_smoke_and_resume(nav_data, tmp_path, monkeypatch):
    """The pieces work together on the tiny preset (not that it learns): curriculum pushed to the
    env, validation, checkpoints, best model, test evaluation; a rerun resumes at the end."""

    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.checkpoints import drop_replay_buffer
    from cadence_bullet.nav.train import train_policy

    cache, paths, cfg = nav_data
    r = train_policy(cache, paths, tmp_path / "run", cfg, "adaptive", seed=0)
    assert r["timesteps"] >= cfg.dqn.total_timesteps and r["validations"] >= 1
    for f in ("state.json", "best_model.zip", "files.json", "test.json", "validation.json"):
        assert (tmp_path / "run" / f).is_file(), f
    assert len(list((tmp_path / "run").glob("checkpoint-*.zip"))) == 1  # the superseded ones removed
    assert len(list((tmp_path / "run").glob("replay_buffer-*.pkl"))) == 1
    test = json.loads((tmp_path / "run" / "test.json").read_text())
    assert test["summary"]["paths"] == len(test["paths"]) == 40
    assert test["summary"]["success_rate"] == sum(p["success"] for p in test["paths"]) / 40  # the summary of its paths
    rec = test["paths"][0]
    assert len(rec["rhos"]) == len(rec["actions"]) + 1 == len(rec["trajectory"])
    state = json.loads((tmp_path / "run" / "state.json").read_text())
    assert state["curriculum"]["episodes"] > 0
    longer = apply_overrides(cfg, {"dqn": {"total_timesteps": 800}})
    r2 = train_policy(cache, paths, tmp_path / "run", longer, "adaptive", seed=0)  # resumes from 600
    assert 800 <= r2["timesteps"] < 1200
    drop_replay_buffer(tmp_path / "run")  # a finished run is tested again without its buffer
    assert train_policy(cache, paths, tmp_path / "run", longer, "adaptive", seed=0)["timesteps"] == r2["timesteps"]
    timing = json.loads((tmp_path / "run" / "timing.json").read_text())
    assert timing["pretrain_s"] > 0 and timing["rl_s"] > 0 and timing["test_s"] > 0
    assert 0 < timing["peak_rss_gb"] < 24 and set(timing["pretrain_phases_s"]) == {
        "demonstrations", "classifier", "dagger_flights", "dqfd"}
    from cadence_bullet.nav.evaluate import repeats_blocked_move

    failures = [p for p in test["paths"] if not p["success"]]
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    assert failures and test["summary"]["failures_repeating_a_blocked_move"] == pytest.approx(
        np.mean([repeats_blocked_move(env, p) for p in failures]))  # the share over the failed paths

    # killed after the warm start, before the first checkpoint: resumes from pretrained.zip
    import shutil

    early = tmp_path / "early"
    early.mkdir()
    for f in ("config.json", "pretrained.zip", "files.json"):
        shutil.copy(tmp_path / "run" / f, early / f)
    pre = json.loads((early / "config.json").read_text())["pretrain"]
    assert pre["transitions"] > 0 and len(pre["dagger"]) == cfg.warm_start.dagger_rounds
    r3 = train_policy(cache, paths, early, cfg, "adaptive", seed=0)
    assert r3["timesteps"] >= cfg.dqn.total_timesteps
    assert json.loads((early / "config.json").read_text())["pretrain"] == pre  # not pre-trained again

    # resumed with another observation (the map added): one clear error, nothing written
    from cadence_bullet.errors import ConfigError

    before = {f.name: f.read_bytes() for f in early.iterdir() if f.is_file()}
    with pytest.raises(ConfigError, match=r"another observation \(map absent -> 8x32x32 uint8\)"):
        train_policy(cache, paths, early, apply_overrides(cfg, {"nav": {"map_in_obs": True}}), "adaptive", seed=0)
    assert {f.name: f.read_bytes() for f in early.iterdir() if f.is_file()} == before

    from cadence_bullet.cli import main

    run = str(tmp_path / "run")
    for backend in ("cache", "live"):  # the trained policy with the network in the loop does the same
        assert main(["evaluate", "--preset", "tiny", "--run", run, "--split", "val", "--n-paths", "4",
                     "--backend", backend]) == 0
    on_cache = json.loads((tmp_path / "run" / "eval_val.json").read_text())
    live = json.loads((tmp_path / "run" / "eval_val_live.json").read_text())
    assert live["summary"]["backend"] == "live" and live["summary"]["paths"] == 4
    assert [r["actions"] for r in live["paths"]] == [r["actions"] for r in on_cache["paths"]]
    assert live["summary"]["same_actions_as_cache"] == 1.0
    assert main(["evaluate", "--preset", "tiny", "--run", str(tmp_path / "nothing")]) == 2

    # the paper's figures and table from the run (one adaptive run here)
    assert main(["report", "--preset", "tiny", "--runs", run, "--out", str(tmp_path / "report")]) == 0
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    assert report["runs"]["run"]["test"] == json.loads((tmp_path / "run" / "test.json").read_text())["summary"]
    assert set(report["baselines"]) == {"random", "greedy"}
    for f in ("learning_curves.png", "success_energy.png", "success_per_level.png", "rho_map.png",
              "rho_factors.png", "rho_behaviour.png", "report.md"):
        assert (tmp_path / "report" / f).stat().st_size > 0, f
    assert report["headline"]["adaptive 1/0.5/0.25/0.125/0"]["success"]["seeds"] == 1
    assert sum(v["steps"] for v in report["runs"]["run"]["width_behaviour"]["avoided"].values()) == sum(
        len(p["actions"]) for p in json.loads((tmp_path / "run" / "test.json").read_text())["paths"])
    assert main(["report", "--preset", "tiny", "--runs", str(tmp_path / "nothing"), "--out",
                 str(tmp_path / "r2")]) == 2

    # the baselines are kept as they finish: built again, the report reads them back instead of flying
    # them, and flies anew what other inputs (here fewer paths) change
    import cadence_bullet.nav.baselines as nav_baselines

    flown, real = [], nav_baselines.evaluate_baselines

    def counted(env, split, names, n_paths=None):
        flown.append(list(names))
        return real(env, split, names, n_paths)

    monkeypatch.setattr(nav_baselines, "evaluate_baselines", counted)
    assert main(["report", "--preset", "tiny", "--runs", run, "--out", str(tmp_path / "report")]) == 0
    assert flown == []
    assert json.loads((tmp_path / "report" / "report.json").read_text())["baselines"] == report["baselines"]
    assert main(["report", "--preset", "tiny", "--runs", run, "--baseline-paths", "3", "--out",
                 str(tmp_path / "report")]) == 0
    assert flown == [["random"], ["greedy"]]
    assert json.loads((tmp_path / "report" / "report.json").read_text())["baselines"]["random"]["paths"] == 3
    # stored by a version without a setting, the baselines count it at its default; stored under
    # another value of a setting, they fly again
    store = tmp_path / "report" / "baselines.json"
    stored = json.loads(store.read_text())
    del stored["inputs"]["preset"]["nav"]["map_range_free"]
    store.write_text(json.dumps(stored))
    flown.clear()
    assert main(["report", "--preset", "tiny", "--runs", run, "--baseline-paths", "3", "--out",
                 str(tmp_path / "report")]) == 0
    assert flown == []
    stored["inputs"]["preset"]["dqn"]["gamma"] = 0.5
    store.write_text(json.dumps(stored))
    assert main(["report", "--preset", "tiny", "--runs", run, "--baseline-paths", "3", "--out",
                 str(tmp_path / "report")]) == 0
    assert flown == [["random"], ["greedy"]]


@pytest.mark.numerics
def test_pretraining_on_astar_demonstrations_learns_the_expert_actions(nav_data):
    from cadence_bullet.nav.warm_start import collect_demonstrations, pretrain_q_network

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    demos = collect_demonstrations(env, 100)
    assert len(demos) == len(demos.obs["depth"]) == len(demos.next_obs["vec"]) == len(demos.expert)
    assert demos.expert[np.arange(len(demos)), demos.actions].all()  # the action taken is expert
    assert demos.dones.sum() == 100  # every replay reaches its goal
    model = _model(env, learning_rate=1e-4)
    first = pretrain_q_network(model, demos.obs, demos.expert, epochs=1, learning_rate=3e-3)
    last = pretrain_q_network(model, demos.obs, demos.expert, epochs=60, seed=1, learning_rate=3e-3)
    assert all(g["lr"] == 1e-4 for g in model.policy.optimizer.param_groups)  # the RL's rate is back
    chance = demos.expert.mean()
    assert last > max(first, 2.0 * chance)  # well above chance, and rising
    o = {k: th.as_tensor(v[:8]) for k, v in demos.obs.items()}
    with th.no_grad():
        assert th.equal(model.q_net(o), model.q_net_target(o))  # the target starts from the classifier


def test_pretraining_on_a_data_set_in_parts_equals_the_whole(nav_data):
    """The warm start keeps its growing label set in parts: the same batches, in the same order,
    as the concatenated set, hence the same network."""
    from cadence_bullet.nav.warm_start import collect_demonstrations, pretrain_q_network

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="static")
    demos = collect_demonstrations(env, 30)
    cut = len(demos) // 3
    parts = [{k: v[:cut] for k, v in demos.obs.items()}, {k: v[cut:] for k, v in demos.obs.items()}]
    accuracies, weights = [], []
    for obs, expert in ((demos.obs, demos.expert), (parts, [demos.expert[:cut], demos.expert[cut:]])):
        model = _model(env)
        accuracies.append(pretrain_q_network(model, obs, expert, epochs=2, batch_size=16, seed=3))
        weights.append(th.cat([p.detach().flatten() for p in model.q_net.parameters()]))
    assert accuracies[0] == accuracies[1] and th.equal(weights[0], weights[1])


def test_dagger_labels_the_states_the_policy_visits(nav_data):
    """Every state the policy flies through (goal states aside) gets the optimal motions from
    there as its label: re-derived here from the planner for each labelled observation."""
    from cadence_bullet.data.planning import Planner
    from cadence_bullet.nav.warm_start import label_policy_states

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="static")
    model = _model(env)  # untrained: it wanders off the A* paths
    obs, expert = label_policy_states(env, model, 10, seed=2)
    assert len(expert) == len(obs["depth"]) > 10 and expert.any(axis=1).all()
    planner = Planner(env.motion, env.res, cfg.paths.goal_radius_m)
    ps = env.paths["train"]
    row = 0
    for i in np.random.default_rng(2).permutation(len(ps))[:10]:
        ctg = planner.cost_to_go(tuple(int(v) for v in ps.target[i]))
        o, _ = env.reset(options={"split": "train", "index": int(i)})
        done = False
        while not done:
            e = env.episode
            st = int(env.motion.state_index(e.ix, e.iy, e.heading))
            if ctg[st] > 0:
                assert np.array_equal(obs["vec"][row], o["vec"])
                for m in range(env.n_motion):
                    assert expert[row, m] == (ctg[env.motion.transition_table()[m, st]] == ctg[st] - 1)
                row += 1
            a, _ = model.predict(o, deterministic=True)
            o, _, te, tr, _ = env.step(int(a))
            done = te or tr
    assert row == len(expert)


def test_all_optimal_expert_sets_hold_every_shortest_first_action(nav_data):
    """Each expert action of a demonstration state starts a path as short as A*'s (checked with
    A* itself), every other action a longer one; in adaptive mode every width of an expert motion
    is expert."""
    from cadence_bullet.data.planning import Planner
    from cadence_bullet.nav.warm_start import collect_demonstrations

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    demos = collect_demonstrations(env, 12, seed=3)
    single = collect_demonstrations(env, 12, seed=3, all_optimal=False)
    assert (demos.expert.sum(1) >= single.expert.sum(1)).all() and (single.expert.sum(1) == len(env.rhos)).all()
    assert demos.expert.sum() > single.expert.sum()  # some states have several optimal motions
    planner = Planner(env.motion, env.res, cfg.paths.goal_radius_m)
    ps = env.paths["train"]
    idx = np.random.default_rng(3).permutation(len(ps))[:12]
    row = 0
    for i in idx:
        target = tuple(int(v) for v in ps.target[i])
        state = tuple(int(v) for v in ps.start[i])
        for a in ps.actions_of(int(i)):
            left = len(planner.astar(state, target))
            for m in range(env.n_motion):
                nxt = env.motion.step(*state, m)[:3]
                rest = len(planner.astar(nxt, target)) if not planner.in_goal(nxt[0], nxt[1], *target) else 0
                assert demos.expert[row, m] == (rest == left - 1), (i, m)
                assert (demos.expert[row, m::env.n_motion] == demos.expert[row, m]).all()
            state = env.motion.step(*state, int(a))[:3]
            row += 1
    assert row == len(demos)


def test_large_margin_loss_and_expert_cross_entropy():
    from cadence_bullet.nav.dqfd import large_margin_loss
    from cadence_bullet.nav.warm_start import expert_cross_entropy

    q = th.tensor([[1.0, 0.5, 0.0], [0.0, 2.0, 1.5]])
    expert = th.tensor([[True, False, False], [False, False, True]])
    # row 0: the expert leads by 0.5 < margin 0.8 -> 0.5 + 0.8 - 1 = 0.3; row 1: 2 + 0.8 - 1.5 = 1.3
    assert th.isclose(large_margin_loss(q, expert, 0.8), th.tensor(0.8))
    assert large_margin_loss(th.tensor([[3.0, 1.0, 0.0]]), th.tensor([[True, False, False]]), 0.8) == 0
    both = th.tensor([[True, True, False]])  # two expert actions: the best of them counts
    assert th.isclose(large_margin_loss(th.tensor([[0.0, 2.0, 1.0]]), both, 0.8), th.tensor(0.0))
    p = th.softmax(q[:1], 1)
    assert th.isclose(expert_cross_entropy(q[:1], both), -th.log(p[0, 0] + p[0, 1]))


@pytest.mark.numerics
def test_dqfd_pretraining_phase_fits_the_demonstrations(nav_data):
    """TD + margin on demonstrations only: the greedy action becomes expert far more often than
    any one fixed action is (0.28 on these states), the target network ends synced, the RL's
    learning rate is back. Ground-truth depth keeps the returns small (no energy term of hundreds
    of mJ a step), so the margin term is not drowned by the TD term's climb to the value scale;
    over 400 steps accuracy reaches 0.70-0.73 from 0.22 with ATEN's default and AVX2 kernels."""
    from cadence_bullet.nav.warm_start import collect_demonstrations

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="ground_truth")
    demos = collect_demonstrations(env, 60)
    model = _model(env, demo_margin=0.8, demo_weight=4.0, target_update_interval=50)
    model.set_demonstrations(demos)
    o = {k: th.as_tensor(v) for k, v in demos.obs.items()}
    expert = th.as_tensor(demos.expert)

    def accuracy():
        with th.no_grad():
            return float(expert.gather(1, model.q_net(o).argmax(1, keepdim=True)).float().mean())

    before = accuracy()
    loss = model.pretrain_on_demonstrations(400, learning_rate=1e-3)
    best_fixed = float(expert.float().mean(0).max())
    assert np.isfinite(loss) and before < 0.3 and accuracy() > best_fixed + 0.2
    assert all(g["lr"] == model.learning_rate for g in model.policy.optimizer.param_groups)
    with th.no_grad():
        assert th.equal(model.q_net(o), model.q_net_target(o))


@pytest.mark.numerics
def test_dqfd_batches_mix_demonstrations_and_the_margin_loss_trains(nav_data, tmp_path):
    from cadence_bullet.nav.warm_start import collect_demonstrations

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="static")
    demos = collect_demonstrations(env, 60)
    o = {k: th.as_tensor(v) for k, v in demos.obs.items()}
    expert = th.as_tensor(demos.expert)

    def trained(weight: float, spy: list | None = None) -> DQfD:
        m = _model(env, demo_fraction=0.5, demo_margin=0.8, demo_weight=weight, learning_rate=1e-3, train_freq=1)
        m.set_demonstrations(demos)
        if spy is not None:
            real = m._demo_batch
            m._demo_batch = lambda k: spy.append(k) or real(k)  # noqa: E731
        m.learn(total_timesteps=800)
        return m

    def margin_on_every_demonstration(m: DQfD) -> float:
        with th.no_grad():
            return float(large_margin_loss(m.q_net(o), expert, 0.8))

    seen = []
    model = trained(4.0, seen)
    assert seen and set(seen) == {8}  # half of every batch of 16
    assert "train/margin_loss" in model.logger.name_to_value
    # the same seed and batches without the margin term: TD alone leaves the expert actions unmarked
    with_margin, td_only = margin_on_every_demonstration(model), margin_on_every_demonstration(trained(0.0))
    print("margin loss on the demonstrations, with the term / TD only", with_margin, td_only)
    assert with_margin < td_only - 0.1
    model.save(tmp_path / "m.zip")
    loaded = DQfD.load(tmp_path / "m.zip", env=env)
    assert loaded.demonstrations is None and loaded.demo_fraction == 0.5  # the set is not in the zip


@pytest.mark.parametrize("select", ["success", "return"])
def test_validation_keeps_the_best_including_the_start_and_stops_after_patience(nav_data, tmp_path, monkeypatch,
                                                                                 select):
    """The starting point is validated first; a better later score (``validation.select``: the
    success rate or the mean return, the other one moving against it here) replaces
    best_model.zip, and ``patience`` validations without improvement stop training."""
    from cadence_bullet.nav.callbacks import SELECT_KEYS, ValidationCallback

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="static")
    saved = []
    scores = iter([0.5, 0.2, 0.7, 0.6, 0.6])

    class Policy:  # stands in for the DQN: its "validation score" comes from the list above
        num_timesteps = 0
        logger = SimpleNamespace(record=lambda *a: None)

        def save(self, path):
            saved.append(self.score)

        def get_env(self):
            return None

    key = SELECT_KEYS[select]
    other = ({"success_rate", "mean_return"} - {key}).pop()

    def fake_evaluate(m, e, split, n):
        m.score = next(scores)
        return {key: m.score, other: -m.score, "mean_energy_mJ": 0.0, "mean_steps": 1.0}, []

    monkeypatch.setattr("cadence_bullet.nav.callbacks.evaluate_policy", fake_evaluate)
    val = ValidationCallback(env, tmp_path, every_episodes=2, patience=2, select=select)
    val.init_callback(Policy())
    val.locals = {"dones": [True]}
    val._on_training_start()  # the start: 0.5
    go = [val._on_step() for _ in range(8)]  # episodes 1..8: validations at 2, 4, 6, 8
    assert [h[key] for h in val.history] == [0.5, 0.2, 0.7, 0.6, 0.6]
    assert saved == [0.5, 0.7] and val.best == 0.7
    assert go == [True] * 7 + [False]  # two validations without improvement after 0.7
    # resumed after the fourth validation (best 0.7, one without improvement): the next one stops
    scores = iter([0.65])
    again = ValidationCallback(env, tmp_path, every_episodes=2, patience=2, select=select)
    again.init_callback(Policy())
    again.restore(6, 0.7, 1, val.history[:4])
    again.locals = {"dones": [True, True]}
    assert again._on_step() is False and again.bad == 2


@pytest.mark.slow
def test_a_run_folder_describes_itself(nav_data, tmp_path, capsys):
    """Trained with non-default widths on tiny, the run is evaluated, reported and resumed with no
    --preset: the evaluation reproduces the run's own test results exactly, widths decoded right."""

    from cadence_bullet.cli import main

    cache, paths, cfg = nav_data
    run = tmp_path / "run"
    assert main(["train", "--preset", "tiny", "--world", str(tmp_path), "--cache", str(cache), "--paths",
                 str(paths), "--mode", "adaptive", "--rhos", "1,0.25,0", "--timesteps", "300", "--out", str(run),
                 "--quiet", "--threads", "1"]) == 0
    record = json.loads((run / "config.json").read_text())
    assert record["preset"]["nav"]["rhos"] == [1.0, 0.25, 0.0] and record["algorithm"] == "double_dqn"
    assert record["inputs"]["predictions"] and record["inputs"]["world"]["world_json_sha256"]
    from cadence_bullet.provenance import git_commit

    assert record["code"] == git_commit() and len(record["code"]["commit"]) == 40  # which code trained it
    capsys.readouterr()
    assert main(["evaluate", "--run", str(run), "--split", "test"]) == 0
    own = json.loads((run / "test.json").read_text())
    again = json.loads((run / "eval_test.json").read_text())
    warm = own["summary"].pop("warm_start")  # the warm start's own test score, beside the best model's
    assert again["summary"] == {**own["summary"], "backend": "cache"}
    assert again["paths"] == own["paths"] and {r for p in own["paths"] for r in p["rhos"]} <= {1.0, 0.25, 0.0}
    assert main(["evaluate", "--run", str(run), "--checkpoint", "warm_start"]) == 0
    before_rl = json.loads((run / "eval_test_warm_start.json").read_text())["summary"]
    assert {k: v for k, v in before_rl.items() if k not in ("backend", "success_per_level", "scored")} == warm
    assert before_rl["scored"]["file"] == "pretrained.zip" and again["summary"]["scored"]["checkpoint"] == "best"
    with zipfile.ZipFile(run / "best_model.zip") as z:  # the network it scored, by its weights' checksum
        assert again["summary"]["scored"]["weights_sha256"] == hashlib.sha256(z.read("policy.pth")).hexdigest()
    (run / "pretrained.zip").rename(tmp_path / "kept.zip")  # a run without a warm start: one line, exit 2
    capsys.readouterr()
    assert main(["evaluate", "--run", str(run), "--checkpoint", "warm_start"]) == 2
    assert "no pretrained.zip (the warm_start model)" in capsys.readouterr().err
    (tmp_path / "kept.zip").rename(run / "pretrained.zip")
    assert main(["evaluate", "--run", str(run), "--depth-rho", "0.5"]) == 2  # adaptive: it picks its widths
    assert "chooses its own" in capsys.readouterr().err
    best = (run / "best_model.zip").read_bytes()
    (run / "best_model.zip").write_bytes(best[:-100])  # truncated, or replaced by anyone: a run folder is code
    assert main(["evaluate", "--run", str(run)]) == 2
    assert "best_model.zip: does not match the checksum its run recorded" in capsys.readouterr().err
    (run / "best_model.zip").unlink()  # no best model: the last checkpoint, and the file says so
    assert main(["evaluate", "--run", str(run)]) == 0
    scored = json.loads((run / "eval_test.json").read_text())["summary"]["scored"]
    assert scored["checkpoint"] == "last" and scored["file"].startswith("checkpoint-")
    (run / "best_model.zip").write_bytes(best)
    # a flight to watch: the same flight as the test record of that path, one frame a step, decodable
    import cv2
    from PIL import Image

    steps = len(own["paths"][3]["actions"])
    capsys.readouterr()
    assert main(["replay", "--run", str(run), "--path", "3", "--out", str(tmp_path / "f.gif")]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == steps
    with Image.open(tmp_path / "f.gif") as gif:
        assert gif.n_frames == steps
    assert main(["replay", "--run", str(run), "--path", "3", "--out", str(tmp_path / "f.mp4")]) == 0
    video = cv2.VideoCapture(str(tmp_path / "f.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == steps and video.read()[0]
    video.release()
    assert main(["replay", "--run", str(run), "--path", "3", "--out", str(tmp_path / "f.gif")]) == 2  # no overwrite
    assert main(["replay", "--run", str(run), "--path", "40", "--out", str(tmp_path / "g.gif")]) == 2  # 40 paths
    capsys.readouterr()
    assert main(["report", "--runs", str(run), "--out", str(tmp_path / "report")]) == 0
    assert main(["train", "--resume", str(run), "--timesteps", "400", "--quiet", "--threads", "1"]) == 0
    assert json.loads((run / "state.json").read_text())["timesteps"] >= 400


@pytest.mark.slow
def test_a_policy_sees_the_predictions_it_names_and_keeps_them_on_resume(nav_data, tmp_path, capsys):
    """Two networks' predictions in one cache: --predictions picks the older one over the latest, and
    a resumed run keeps the predictions it was trained on; a name the cache lacks is one clear line."""
    import shutil

    from cadence_bullet.cli import main
    from cadence_bullet.config import apply_overrides
    from cadence_bullet.perception.model_folder import model_checksum
    from cadence_bullet.perception.predict import predict_into_cache
    from cadence_bullet.perception.train import train_mde

    cache, paths, cfg = nav_data
    first = cache.parent / "model"
    own_cache = tmp_path / "cache"
    shutil.copytree(cache, own_cache)
    second = tmp_path / "model-2"
    train_mde(cache.parent / "ds", second, apply_overrides(cfg.mde, {"epochs": 1}), seed=2, progress=False,
              log=lambda *a: None)
    predict_into_cache(own_cache, second, progress=False)
    assert model_checksum(first) != model_checksum(second)
    assert json.loads((own_cache / "manifest.json").read_text())["latest_predictions"] == model_checksum(second)
    run = tmp_path / "run"
    common = ["--preset", "tiny", "--world", str(tmp_path), "--cache", str(own_cache), "--paths", str(paths),
              "--mode", "static", "--static-rho", "0.5", "--quiet", "--threads", "1"]
    assert main(["train", *common, "--predictions", str(first), "--timesteps", "200", "--out", str(run)]) == 0
    assert json.loads((run / "config.json").read_text())["inputs"]["predictions"] == model_checksum(first)
    assert main(["train", "--resume", str(run), "--timesteps", "300", "--quiet", "--threads", "1"]) == 0
    assert json.loads((run / "config.json").read_text())["inputs"]["predictions"] == model_checksum(first)
    capsys.readouterr()
    assert main(["train", *common, "--predictions", "0123456789abcdef", "--out", str(tmp_path / "r2")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "0123456789abcdef" in err and "cadence mde predict" in err
    assert main(["train", *common, "--predictions", "not-a-model", "--out", str(tmp_path / "r3")]) != 0
    assert "neither a model folder nor" in capsys.readouterr().err


def test_the_algorithm_switch_builds_each_variant(nav_data):
    """dqn.algorithm picks the class in one place; 'dqn' is SB3's own (max target), refused with DQfD."""
    from stable_baselines3 import DQN

    from cadence_bullet.config import apply_overrides
    from cadence_bullet.errors import ConfigError
    from cadence_bullet.nav.algorithms import make_model

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="static")
    assert type(make_model(env, cfg)) is DQfD  # tiny: a warm start and DQfD's share of every batch
    assert type(make_model(env, apply_overrides(cfg, {"warm_start": {"demo_paths": 0}}))) is DoubleDQN
    plain = apply_overrides(cfg, {"dqn": {"algorithm": "dqn"},
                                  "dqfd": {"demo_in_batch": 0.0, "dqfd_pretrain_steps": 0}})
    model = make_model(env, plain)
    assert type(model) is DQN and isinstance(model, DQN) and not isinstance(model, DoubleDQN)
    model.learn(150)
    with pytest.raises(ConfigError, match="has no DQfD"):
        apply_overrides(cfg, {"dqn": {"algorithm": "dqn"}})


@pytest.mark.numerics
@pytest.mark.parametrize("mode", ["adaptive", "ground_truth"])
def test_batched_evaluation_equals_path_by_path(nav_data, mode):
    """Flying 16 paths at once (one forward pass per step for every live episode) gives the same
    records as one path at a time, paths of every length finishing at different steps."""
    from cadence_bullet.nav.evaluate import evaluate_policy

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode=mode)
    model = _model(env)
    model.learn(300)  # some training, so that the greedy actions vary from state to state
    one = evaluate_policy(model, env, "test", batch=1)
    many = evaluate_policy(model, env, "test", batch=16)
    assert one == many and len({len(r["actions"]) for r in one[1]}) > 3


@pytest.mark.numerics
def test_dagger_flies_paths_side_by_side_with_the_same_labels(nav_data):
    from cadence_bullet.nav.warm_start import label_policy_states

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    model = _model(env)
    one = label_policy_states(env, model, 12, seed=4, batch=1)
    many = label_policy_states(env, model, 12, seed=4, batch=5)
    assert all(np.array_equal(one[0][k], many[0][k]) for k in ("depth", "vec")) and np.array_equal(one[1], many[1])


def test_training_envs_share_one_backend_and_train_at_the_replay_ratio(nav_data, tmp_path):
    """n_envs envs side by side: one cache backend, each its own curriculum sampler; SB3 takes
    gradient_steps of batch_size every train_freq steps of each env (the config's replay ratio)."""
    import dataclasses

    from cadence_bullet.nav.algorithms import load_policy, make_model
    from cadence_bullet.nav.env import training_envs

    cache, paths, cfg = nav_data
    d = dataclasses.replace(cfg.dqn, n_envs=3, batch_size=24, train_freq=2, gradient_steps=2, learning_starts=30)
    cfg = dataclasses.replace(cfg, dqn=d, warm_start=dataclasses.replace(cfg.warm_start, demo_paths=0))
    assert d.replay_ratio == 24 * 2 / (2 * 3)
    vec = training_envs(cache, paths, cfg, mode="adaptive", seed=5)
    assert vec.num_envs == 3 and len({id(e.backend) for e in vec.envs}) == 1
    assert len({e.sampler.state_dict()["rng"]["state"]["state"] for e in vec.envs}) == 3
    model = make_model(vec, cfg, seed=0)
    model.learn(300)
    assert model.num_timesteps == 300  # 100 steps of 3 envs
    # one round of gradient_steps per train_freq steps after learning_starts transitions
    rounds = len(range(30, 300, 2 * 3))
    assert abs(model._n_updates - rounds * d.gradient_steps) <= d.gradient_steps
    model.save(tmp_path / "m.zip")
    loaded = load_policy(tmp_path / "m.zip", "DoubleDQN", vec)
    obs = vec.reset()
    assert (loaded.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]).all()


def test_checkpoints_fall_every_n_transitions_whatever_the_env_count(tmp_path, monkeypatch):
    from cadence_bullet.nav import train

    saved = []
    monkeypatch.setattr(train, "save_checkpoint", lambda out, model, s, v: saved.append(model.num_timesteps))
    cb = train._Checkpoint(tmp_path, 10, None, None)
    envs = SimpleNamespace(num_envs=3)
    cb.model = SimpleNamespace(num_timesteps=0, get_env=lambda: envs)
    for t in range(3, 40, 3):  # three transitions a step
        cb.model.num_timesteps = t
        cb.on_step()
    assert saved == [12, 21, 30]


def test_a_checkpoint_that_fails_mid_save_leaves_the_previous_one_whole(tmp_path):
    """A full disk while the replay buffer is written (it happened: 1.4 GB a quick buffer) must not
    leave a new model beside the old buffer and state."""
    from cadence_bullet.nav import checkpoints, train

    class Model:
        num_timesteps = 100

        def save(self, f):
            f.write(f"model {self.num_timesteps}".encode())

        def save_replay_buffer(self, f):
            if self.num_timesteps > 100:
                raise OSError(28, "No space left on device")
            f.write(f"buffer {self.num_timesteps}".encode())

    schedule = SimpleNamespace(state_dict=lambda: {})
    validation = SimpleNamespace(episodes=0, best=0.0, bad=0, history=[])
    model = Model()
    train.save_checkpoint(tmp_path, model, schedule, validation)
    model.num_timesteps = 200
    with pytest.raises(OSError):
        train.save_checkpoint(tmp_path, model, schedule, validation)
    state = checkpoints.read_state(tmp_path)
    assert state["timesteps"] == 100
    assert checkpoints.model_file(tmp_path, "last").read_text() == "model 100"
    assert checkpoints.replay_buffer_file(tmp_path, state).read_text() == "buffer 100"
    checkpoints.remove_unnamed(tmp_path)  # the failed save's model, never named by state.json
    assert sorted(f.name for f in tmp_path.iterdir()) == sorted([*state["checkpoint"]["sha256"], "state.json"])


def test_factorised_head_sums_value_motion_and_width_in_the_env_action_order(nav_data, tmp_path):
    """Q[m + n_motions w] = V + A_m - mean A + B_w - mean B; the width output starts at zero (every
    width ties); it saves and loads with its class and width count."""
    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.dqn import FactorisedQHead

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    model = make_model(env, apply_overrides(cfg, {"dqn": {"q_head": "factorised"}}))
    head = model.q_net.q_net
    assert isinstance(head, FactorisedQHead) and isinstance(model.q_net_target.q_net, FactorisedQHead)
    assert (head.n_motions, head.n_widths) == (env.n_motion, len(env.rhos))
    obs, _ = env.reset(seed=1)
    o = {k: th.as_tensor(v[None]) for k, v in obs.items()}
    with th.no_grad():
        q = model.q_net(o)
        assert q.shape == (1, env.action_space.n)
        grid = q.reshape(len(env.rhos), env.n_motion)
        assert th.equal(grid, grid[:1].expand_as(grid))  # zero width output: every width ties
        th.nn.init.normal_(head.width.weight)
        th.nn.init.normal_(head.width.bias)
        features = model.q_net.extract_features(o, model.q_net.features_extractor)
        h = head.trunk(features)
        a, b = head.motion(h), head.width(h)
        expect = [head.value(h)[0, 0] + a[0, m] - a.mean() + b[0, w] - b.mean()
                  for w in range(len(env.rhos)) for m in range(env.n_motion)]
        # float32 sums taken in another order: a few ulps of values of order 1
        assert th.allclose(model.q_net(o)[0], th.stack(expect), atol=1e-5)
    model.save(tmp_path / "m.zip")
    loaded = DQfD.load(tmp_path / "m.zip", env=env)
    with th.no_grad():
        assert isinstance(loaded.q_net.q_net, FactorisedQHead) and th.equal(loaded.q_net(o), model.q_net(o))
    static = make_model(CadenceNavEnv(cache, paths, cfg, mode="static"),
                        apply_overrides(cfg, {"dqn": {"q_head": "factorised"}}))
    assert static.q_net.q_net.n_widths == 1  # one width: a dueling head over the motions


def test_the_warm_start_of_a_factorised_head_teaches_motions_and_leaves_the_widths(nav_data):
    """The classifier and DQfD's large-margin loss see only which motion is expert: the width
    output gets no gradient from them, and TD on rewards that price each width does move it."""
    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.dqfd import large_margin_loss
    from cadence_bullet.nav.warm_start import collect_demonstrations, pretrain_q_network

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    model = make_model(env, apply_overrides(cfg, {"dqn": {"q_head": "factorised"}}))
    demos = collect_demonstrations(env, 40)
    head = model.q_net.q_net
    th.nn.init.normal_(head.width.weight, std=0.1)  # a width output that is not all ties
    before = {k: v.clone() for k, v in head.state_dict().items()}
    accuracy = pretrain_q_network(model, demos.obs, demos.expert, epochs=3, batch_size=32, learning_rate=3e-3)
    after = head.state_dict()
    assert all(th.equal(after[k], before[k]) for k in ("width.weight", "width.bias"))
    assert not th.equal(after["motion.weight"], before["motion.weight"]) and accuracy > 0
    o = {k: th.as_tensor(v[:32]) for k, v in demos.obs.items()}
    model.policy.optimizer.zero_grad()
    large_margin_loss(model.q_net(o), th.as_tensor(demos.expert[:32]), 0.8).backward()
    assert head.width.weight.grad is not None and not head.width.weight.grad.any()
    assert head.motion.weight.grad.abs().sum() > 0
    model.set_demonstrations(demos)
    model.pretrain_on_demonstrations(20, learning_rate=1e-3)  # TD on the demonstrations' random widths
    assert not th.equal(head.state_dict()["width.weight"], before["width.weight"])


@pytest.mark.parametrize("q_head", ["joint", "factorised"])
def test_expert_agreement_is_the_share_of_planner_states_where_the_greedy_action_is_optimal(nav_data, q_head):
    """Counted by hand with predict() on every state along the test split's planner paths, for both
    heads (a factorised head's greedy action carries its greedy motion)."""
    from cadence_bullet.config import apply_overrides
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.warm_start import collect_demonstrations, expert_agreement, pretrain_q_network

    cache, paths, cfg = nav_data
    cfg = apply_overrides(cfg, {"dqn": {"q_head": q_head}})
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    model = make_model(env, cfg)
    demos = collect_demonstrations(env, 60, seed=0)
    pretrain_q_network(model, demos.obs, demos.expert, epochs=2)
    share = expert_agreement(model, env, "test")
    states = collect_demonstrations(env, len(env.paths["test"]), seed=0, split="test")
    actions, _ = model.predict(states.obs, deterministic=True)
    assert share == pytest.approx(float(np.mean(states.expert[np.arange(len(states)), actions])), abs=1e-12)
    assert 0.0 < share < 1.0


def test_calibrated_state_values_track_the_demonstrations_returns_and_leave_the_policy(nav_data):
    """After the classifier, V alone is fitted: Q(s, a) of the demonstrations moves to their
    returns to go (a least-squares fit beats the best constant), and every greedy action, on the
    demonstrations and on test states, stays what it was. A joint head has no V: one clear error."""
    from cadence_bullet.config import apply_overrides
    from cadence_bullet.errors import ConfigError
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.warm_start import calibrate_state_values, collect_demonstrations, pretrain_q_network

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    model = make_model(env, cfg)
    demos = collect_demonstrations(env, 60, seed=0)
    ends = np.flatnonzero(demos.dones)  # A* paths end at the goal: each return is r + gamma x the next one
    inside = np.setdiff1d(np.arange(len(demos) - 1), ends)
    assert np.allclose(demos.returns[ends], demos.rewards[ends], atol=1e-5)
    assert np.allclose(demos.returns[inside], demos.rewards[inside] + cfg.dqn.gamma * demos.returns[inside + 1],
                       atol=1e-4)  # float32 sums of up to ~20 terms of size <= 40
    pretrain_q_network(model, demos.obs, demos.expert, epochs=2)
    test = collect_demonstrations(env, len(env.paths["test"]), seed=0, split="test")
    before = [model.predict(d.obs, deterministic=True)[0] for d in (demos, test)]
    head = model.q_net.q_net
    with th.no_grad():
        o, _ = model.policy.obs_to_tensor(demos.obs)
        features = model.q_net.extract_features(o, model.q_net.features_extractor)
        advantages = (head(features).gather(1, th.as_tensor(demos.actions[:, None]))[:, 0]
                      - head.value(head.trunk(features))[:, 0]).numpy()
    fit = calibrate_state_values(model, demos)
    after = [model.predict(d.obs, deterministic=True)[0] for d in (demos, test)]
    assert all(np.array_equal(b, a) for b, a in zip(before, after, strict=True))
    with th.no_grad():
        o, _ = model.policy.obs_to_tensor(demos.obs)
        q = model.q_net(o).gather(1, th.as_tensor(demos.actions[:, None]))[:, 0].numpy()
        q_target = model.q_net_target(o).gather(1, th.as_tensor(demos.actions[:, None]))[:, 0].numpy()
    assert np.mean((q - demos.returns) ** 2) == pytest.approx(fit["mse_after"], rel=1e-3)
    assert np.array_equal(q, q_target)
    assert fit["mse_after"] < fit["mse_before"] and fit["correlation_after"] > 0.5
    assert fit["mse_after"] < np.var(demos.returns - advantages)  # the best constant V's error
    joint = make_model(env, apply_overrides(cfg, {"dqn": {"q_head": "joint"}}))
    with pytest.raises(ConfigError, match="calibrate_values needs dqn.q_head"):
        calibrate_state_values(joint, demos)


def test_seen_map_demonstrations_and_dagger_labels_follow_the_seen_map_expert(nav_data):
    """Its demonstrations fly its own choices (each taken motion one of its optimal ones) to the
    goal, and not everywhere as A* would; DAgger's seen-map labels are the same whatever the batch
    (interleaved flights keep their own maps); its agreement counts its own flights' states."""
    from cadence_bullet.nav.algorithms import make_model
    from cadence_bullet.nav.warm_start import (
        collect_demonstrations,
        expert_agreement,
        label_policy_states,
        pretrain_q_network,
    )

    cache, paths, cfg = nav_data
    env = CadenceNavEnv(cache, paths, cfg, mode="adaptive")
    seen = collect_demonstrations(env, 40, seed=0, expert="seen_map")
    assert seen.expert[np.arange(len(seen)), seen.actions].all()
    assert seen.dones.sum() == 40  # every flight arrives within the training time limit on tiny
    planner = collect_demonstrations(env, 40, seed=0)
    assert len(seen) >= len(planner) and not np.array_equal(seen.actions % env.n_motion,
                                                             planner.actions[:len(seen)] % env.n_motion)
    model = make_model(env, cfg)
    pretrain_q_network(model, seen.obs, seen.expert, epochs=2)
    one = label_policy_states(env, model, 12, seed=3, batch=1, expert="seen_map")
    eight = label_policy_states(env, model, 12, seed=3, batch=8, expert="seen_map")
    assert np.array_equal(one[1], eight[1]) and np.array_equal(one[0]["depth"], eight[0]["depth"])
    assert not np.array_equal(one[1], label_policy_states(env, model, 12, seed=3, batch=8)[1])
    share = expert_agreement(model, env, "test", expert="seen_map")
    states = collect_demonstrations(env, len(env.paths["test"]), seed=0, split="test", expert="seen_map")
    actions, _ = model.predict(states.obs, deterministic=True)
    assert share == pytest.approx(float(np.mean(states.expert[np.arange(len(states)), actions])), abs=1e-12)


def _train_tiny_map_run(nav_data, tmp_path, mode: str):
    """A 200-step tiny run with the perceived map, trained through the CLI: its folder."""
    from cadence_bullet.cli import main

    cache, paths, _ = nav_data
    run = tmp_path / "run"
    (tmp_path / "map.yaml").write_text("nav:\n  map_in_obs: true\n")
    assert main(["train", "--preset", "tiny", "--config", str(tmp_path / "map.yaml"), "--world", str(tmp_path),
                 "--cache", str(cache), "--paths", str(paths), "--mode", mode, "--timesteps", "200",
                 "--out", str(run), "--quiet", "--threads", "1"]) == 0
    return run


@pytest.mark.slow
def test_a_ground_truth_map_policy_flies_on_the_networks_depth(nav_data, tmp_path, capsys):
    """--depth-rho flies a policy trained on the rendered depth on the network's estimate at one
    width, its map built from that estimate (by its own rule, or by --map-occupancy's); a width the
    cache has no predictions of, and an adaptive run, are one line each, exit 2, nothing written."""

    from cadence_bullet.cli import main

    run = _train_tiny_map_run(nav_data, tmp_path, "ground_truth")
    own = json.loads((run / "test.json").read_text())["paths"]
    assert main(["evaluate", "--run", str(run), "--depth-rho", "0.5"]) == 0
    swapped = json.loads((run / "eval_test_rho-0.5.json").read_text())
    assert swapped["summary"]["depth_rho"] == 0.5 and len(swapped["summary"]["predictions"]) == 16
    assert len(swapped["paths"]) == len(own) and {r for p in swapped["paths"] for r in p["rhos"]} == {0.5}
    assert swapped["summary"]["mean_energy_mJ"] > 0  # the network now runs every step
    assert main(["evaluate", "--run", str(run), "--depth-rho", "0.5", "--map-occupancy", "evidence"]) == 0
    voted = json.loads((run / "eval_test_rho-0.5_map-evidence.json").read_text())
    assert voted["summary"]["map_occupancy"] == "evidence" and len(voted["paths"]) == len(own)
    before = sorted(f.name for f in run.iterdir())
    capsys.readouterr()
    assert main(["evaluate", "--run", str(run), "--depth-rho", "0.3"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "0.3" in err, err
    assert sorted(f.name for f in run.iterdir()) == before


@pytest.mark.slow
def test_width_context_replays_an_adaptive_map_policys_flights(nav_data, tmp_path, capsys):
    """cadence evaluate --width-context replays the evaluated flights and bins every step's width by
    its context; a flight that no longer replays as recorded is one clear error."""

    from cadence_bullet.analysis.width_context import width_context
    from cadence_bullet.cli import main
    from cadence_bullet.errors import DatasetError

    run = _train_tiny_map_run(nav_data, tmp_path, "adaptive")
    capsys.readouterr()
    assert main(["evaluate", "--run", str(run), "--split", "val", "--width-context"]) == 0
    flights = json.loads((run / "eval_val.json").read_text())["paths"]
    context = json.loads((run / "width_context_val.json").read_text())
    assert context["paths"] == len(flights) and context["steps"] == sum(len(f["actions"]) for f in flights)
    for measure, bins in context["bins"].items():
        assert sum(b["steps"] for b in bins) == context["steps"], measure
        assert all(0 <= b["full_width"] <= 1 and 0 <= b["zero_width"] <= 1 for b in bins)
    assert all(0 <= b["from"] <= b["to"] <= 1 for b in context["bins"]["unknown_ahead"])
    rhos = [r for f in flights for r in f["rhos"][1:len(f["actions"]) + 1]]
    assert context["mean_rho"] == pytest.approx(sum(rhos) / len(rhos), abs=1e-3)  # rounded to 3 places
    flights[0]["trajectory"][1] = [-1.0, -1.0]
    (tmp_path / "bad.json").write_text(json.dumps({"paths": flights}))
    with pytest.raises(DatasetError, match="leaves its recorded trajectory at step 0"):
        width_context(run, "val", flights_file=tmp_path / "bad.json")

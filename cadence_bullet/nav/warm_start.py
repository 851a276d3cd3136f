"""The warm start before RL: A* demonstrations (optimal paths replayed in the env as expert
transitions), the Q-network pre-trained as a classifier on them, DAgger rounds labelled by the
planner, and DQfD's pre-training phase; the demonstrations then stay as DQfD's permanent set
(Hester et al. 2018; the warm start of the reference calibration). ``warm_start`` runs it all.

Every optimal motion of a state counts as expert (from a backward search of the target's goal
disk), not only the one A* happened to take. The expert is the planner on the whole map
(``warm_start.expert: planner``) or the seen-map expert (``seen_map``,
:mod:`cadence_bullet.data.seen_map`: the planner on the map as far as the drone has seen it, unseen
cells free), which flies its own demonstrations and labels DAgger's states from what the learner's
own flight has shown, or the route on the perceived map (``route``: the observation's ``plan``
hint, ``nav.map_plan_in_obs``), whose labels every observation carries. In adaptive mode the width of each demonstration
step is drawn at random and every width counts as expert: the motion is taught, the width is
left for the RL to learn from the energy term (with a factorised Q head, ``dqn.q_head``, the
classifier's loss does not reach the width output at all).
"""

from __future__ import annotations

import itertools
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch as th

from cadence_bullet import seeds
from cadence_bullet.config import EXPERTS
from cadence_bullet.data.planning import by_target
from cadence_bullet.errors import ConfigError
from cadence_bullet.nav.dqn import supervised_logits
from cadence_bullet.nav.env import CadenceNavEnv, fly_paths


@dataclass
class Demonstrations:
    """N expert transitions.

    obs, next_obs: dicts of the env's observation parts stacked (``depth`` (N, tau, H, W) uint8,
    ``vec`` (N, v tau) float32, and ``map`` (N, C, S, S) uint8 where the env has one);
    actions: (N,) int64 the action taken; rewards: (N,) float32; dones: (N,) float32, 1 where the
    step reached the goal; expert: (N, n_actions) bool, the actions counted as expert; returns:
    (N,) float32, the discounted return (``dqn.gamma``) from each state to the end of its path.
    """

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: dict[str, np.ndarray]
    dones: np.ndarray
    expert: np.ndarray
    returns: np.ndarray

    def __len__(self) -> int:
        return len(self.actions)


def per_world(env: CadenceNavEnv, n_paths: int, seed: int) -> list[tuple[int, int, int]]:
    """(world, paths, seed) for each of ``env``'s worlds: ``n_paths`` shared out as evenly as it
    goes (the first worlds get the remainder); world 0 keeps ``seed``, so that one world draws
    what it always drew, world w > 0 ``seeds.derive(seed, "warm-start world", w)``."""
    k = len(env.worlds)
    return [(w, n_paths // k + (w < n_paths % k), seed if w == 0 else seeds.derive(seed, "warm-start world", w))
            for w in range(k)]


_FORKED_JOB = None  # (env, collect) of the forked workers of _in_each_world (set before the fork)


def _collect_in_world(share: tuple[int, int, int]):
    env, collect = _FORKED_JOB
    world, n, world_seed = share
    env.use_world(world)
    return collect(n, world_seed)


def _in_each_world(env: CadenceNavEnv, n_paths: int, seed: int, collect, workers: int = 1) -> list:
    """``collect(n, seed)`` in each of ``env``'s worlds, with per_world's shares; the parts in world
    order. With ``workers`` > 1 the worlds are shared out over forked processes (for a ``collect``
    that runs no torch: numpy is safe after a fork, torch's thread pool is not); each world's part
    depends only on its seed, so the parts are the same for any count."""
    global _FORKED_JOB
    shares = per_world(env, n_paths, seed)
    _FORKED_JOB = (env, collect)
    try:
        if workers > 1 and len(shares) > 1:
            import multiprocessing

            with multiprocessing.get_context("fork").Pool(min(workers, len(shares))) as pool:
                return pool.map(_collect_in_world, shares, chunksize=1)
        return [_collect_in_world(share) for share in shares]
    finally:
        _FORKED_JOB = None
        env.use_world(shares[-1][0])  # where the loop in turn would leave it


def _concatenated(parts: list[dict]) -> dict:
    """Dicts of arrays laid end to end, key by key."""
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def collect_demonstrations(env: CadenceNavEnv, n_paths: int, seed: int = 0, all_optimal: bool = True,
                           split: str = "train", expert: str = "planner", workers: int = 1) -> Demonstrations:
    """Replay ``n_paths`` paths of ``split`` (a seeded choice, shared out over the env's worlds) in
    ``env``; with ``all_optimal`` every optimal action of a state is expert, else only the one on
    the stored path. With ``expert`` "seen_map" the seen-map expert flies from each path's start
    to its target (a seeded choice among its optimal motions each step, up to the time limit), and
    its optimal motions are the expert ones (``all_optimal`` is then moot); "route" flies the
    observation's route hint the same way. ``workers``: processes
    the worlds are shared out over (the same demonstrations for any count)."""
    if expert not in EXPERTS:
        raise ValueError(f"expert {expert!r} is not one of {EXPERTS}")
    _check_route(env, expert)
    parts = _in_each_world(env, n_paths, seed,
                           lambda n, s: _demonstrations_in_world(env, n, s, all_optimal, split, expert), workers)
    if len(parts) == 1:
        return parts[0]
    return Demonstrations(**{f: (_concatenated([getattr(p, f) for p in parts]) if f.endswith("obs") else
                                 np.concatenate([getattr(p, f) for p in parts]))
                             for f in ("obs", "actions", "rewards", "next_obs", "dones", "expert", "returns")})


def _check_route(env: CadenceNavEnv, expert: str) -> None:
    if expert == "route" and "plan" not in env.observation_space.spaces:
        raise ConfigError("warm_start.expert: route needs nav.map_plan_in_obs (its labels are the observation's plan)")


def _demonstrations_in_world(env: CadenceNavEnv, n_paths: int, seed: int, all_optimal: bool,
                             split: str, expert: str = "planner") -> Demonstrations:
    """collect_demonstrations in the env's current world."""
    paths = env.paths[split]
    gen = np.random.default_rng(seed)
    idx = [int(k) for k in gen.permutation(len(paths))[:n_paths]]
    planner = env.planner
    table, n_motion, n_rho = planner.table, env.n_motion, len(env.rhos) if env.mode == "adaptive" else 1
    # each path's width draws come from the generator in path order, whatever order they are flown in
    widths = {i: gen.integers(n_rho, size=int(paths.length[i])) for i in idx}
    parts = tuple(env.observation_space.spaces)
    keys = (*parts, "a", "r", *(f"next_{k}" for k in parts), "done", "expert")
    per_path: dict[int, dict[str, list]] = {}
    for i in by_target(idx, paths.target):  # one search per target
        rows = per_path[i] = {k: [] for k in keys}
        obs, _ = env.reset(options={"split": split, "index": i})
        target = tuple(int(v) for v in paths.target[i])
        if expert == "seen_map":
            flight, pick = env.seen_map.flight(target), np.random.default_rng([seed, i])
            moves = itertools.repeat(None)  # the expert decides each step, up to the time limit
        elif expert == "route":
            pick, moves = np.random.default_rng([seed, i]), itertools.repeat(None)
        else:
            ctg = planner.goal_cost_to_go(target) if all_optimal else None
            moves = iter(paths.actions_of(i))
        for step, a in enumerate(moves):
            e = env.episode
            if expert == "seen_map":
                flight.observe(e.ix, e.iy, e.heading)
                motion_ok = flight.optimal_motions(e.ix, e.iy, e.heading)
                if not motion_ok.any():
                    break  # cut off from the goal even on the optimistic map
                a, width = int(pick.choice(np.flatnonzero(motion_ok))), int(pick.integers(n_rho))
            elif expert == "route":
                motion_ok = obs["plan"].astype(bool)
                if not motion_ok.any():
                    break  # the map knows no way to the goal
                a, width = int(pick.choice(np.flatnonzero(motion_ok))), int(pick.integers(n_rho))
            else:
                state = int(env.motion.state_index(e.ix, e.iy, e.heading))
                motion_ok = (np.arange(n_motion) == a) if ctg is None else ctg[table[:, state]] == ctg[state] - 1
                width = int(widths[i][step])
            action = int(a) + n_motion * int(width)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            for k in parts:
                rows[k].append(obs[k])
                rows[f"next_{k}"].append(next_obs[k])
            for k, v in (("a", action), ("r", reward), ("done", float(terminated)),
                         ("expert", np.tile(motion_ok, n_rho))):
                rows[k].append(v)
            obs = next_obs
            if terminated or truncated:
                break
    gamma = env.cfg.dqn.gamma
    for i in idx:  # the return to go along each path, backwards from its last step
        to_go, g = [], 0.0
        for r in reversed(per_path[i]["r"]):
            g = r + gamma * g
            to_go.append(g)
        per_path[i]["ret"] = to_go[::-1]
    rows = {k: [v for i in idx for v in per_path[i][k]] for k in (*keys, "ret")}
    return Demonstrations(
        obs={k: np.stack(rows[k]) for k in parts},
        actions=np.array(rows["a"], np.int64), rewards=np.array(rows["r"], np.float32),
        next_obs={k: np.stack(rows[f"next_{k}"]) for k in parts},
        dones=np.array(rows["done"], np.float32), expert=np.stack(rows["expert"]),
        returns=np.array(rows["ret"], np.float32))


def label_policy_states(env: CadenceNavEnv, model, n_paths: int, seed: int = 0, batch: int = 64,
                        expert: str = "planner", workers: int = 1) -> tuple[dict, np.ndarray]:
    """DAgger (Ross et al. 2011) with the planner as the expert: fly ``model`` (greedy) on
    ``n_paths`` train paths (a seeded choice) and label every state it visits with the optimal
    motions from there, so that pre-training also sees the states a learner drifts into. With
    ``expert`` "seen_map" the labels are the seen-map expert's on the map as far as that flight
    has seen it; with "route" the route hint each observation holds.

    ``batch`` paths fly at once (one forward pass per step for all of them, the env's episode state
    swapped in per path); the result is in path order whatever the batch (tested). The paths are
    shared out over the env's worlds as the demonstrations' are.

    Returns:
        observations (dict of stacked arrays) and (N, n_actions) bool expert masks.
    """
    _check_route(env, expert)
    parts = _in_each_world(env, n_paths, seed, lambda n, s: _label_in_world(env, model, n, s, batch, expert, workers))
    if len(parts) == 1:
        return parts[0]
    return _concatenated([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _label_in_world(env: CadenceNavEnv, model, n_paths: int, seed: int, batch: int,
                    expert: str = "planner", workers: int = 1) -> tuple[dict, np.ndarray]:
    """label_policy_states in the env's current world. The seen-map expert labels each flight
    after it has flown (its labels depend only on the flight's states), over ``workers`` processes."""
    from cadence_bullet.data.seen_map import label_flights

    paths = env.paths["train"]
    gen = np.random.default_rng(seed)
    idx = [int(k) for k in gen.permutation(len(paths))[:n_paths]]
    labelled: dict[int, list] = {i: [] for i in idx}
    states: dict[int, list] = {i: [] for i in idx}
    n_rho = len(env.rhos) if env.mode == "adaptive" else 1
    for event, i, obs, *_ in fly_paths(env, model, "train", by_target(idx, paths.target), batch):
        if event == "act":
            e = env.episode
            if expert == "seen_map":
                states[i].append((e.ix, e.iy, e.heading))
                labelled[i].append(obs)
            elif expert == "route":
                if obs["plan"].any():
                    labelled[i].append((obs, np.tile(obs["plan"].astype(bool), n_rho)))
            else:
                optimal = env.optimal_actions()
                if optimal.any():  # not at the goal (nor cut off from it)
                    labelled[i].append((obs, optimal))
    if expert == "seen_map":
        targets = [tuple(int(v) for v in paths.target[i]) for i in idx]
        labels = label_flights(env.seen_map, list(zip(targets, [states[i] for i in idx], strict=True)), workers)
        for i, motions in zip(idx, labels, strict=True):
            labelled[i] = [(o, np.tile(m, n_rho)) for o, m in zip(labelled[i], motions, strict=True) if m.any()]
    rows = [r for i in idx for r in labelled[i]]
    return {k: np.stack([r[0][k] for r in rows]) for k in env.observation_space.spaces}, np.stack(
        [r[1] for r in rows])


def expert_agreement(model, env: CadenceNavEnv, split: str = "test", batch_size: int = 1024,
                     expert: str = "planner") -> float:
    """The share of the states along the expert's flights over the paths of ``split`` (every path,
    every world) where ``model``'s greedy motion is one of the expert's optimal ones: an
    imitation's step accuracy on states the expert visits (every optimal motion counts; a
    factorised head's motion values decide). ``expert``: "planner" (A*'s paths, shortest on the
    whole map) or "seen_map" (the seen-map expert's own flights and labels)."""
    policy, hits, states = model.policy, 0, 0
    policy.set_training_mode(False)
    for k, w in enumerate(env.worlds):
        env.use_world(k)
        demos = _demonstrations_in_world(env, len(w.paths[split]), 0, True, split, expert)
        states += len(demos)
        with th.no_grad():
            for s in range(0, len(demos), batch_size):
                o, _ = policy.obs_to_tensor({key: v[s:s + batch_size] for key, v in demos.obs.items()})
                expert = th.as_tensor(demos.expert[s:s + batch_size], device=model.device)
                q, mask = supervised_logits(model.q_net, o, expert)
                hits += int(mask.gather(1, q.argmax(1, keepdim=True)).sum())
    return hits / states


def expert_cross_entropy(q: th.Tensor, expert: th.Tensor) -> th.Tensor:
    """-log P(expert set) under softmax(q): (batch, n_actions) Q-values as logits, (batch,
    n_actions) bool expert mask; the mean over the batch."""
    return (th.logsumexp(q, 1) - th.logsumexp(q.masked_fill(~expert, float("-inf")), 1)).mean()


@contextmanager
def learning_rate_of(optimizer, learning_rate: float | None):
    """Run the block at ``learning_rate`` (None: unchanged), then restore each group's own rate."""
    saved = [g["lr"] for g in optimizer.param_groups]
    if learning_rate is not None:
        for g in optimizer.param_groups:
            g["lr"] = learning_rate
    try:
        yield
    finally:
        for g, lr in zip(optimizer.param_groups, saved, strict=True):
            g["lr"] = lr


def _rows(parts: list[dict], offsets: np.ndarray, index: np.ndarray) -> dict:
    """Rows ``index`` (into the parts laid end to end; ``offsets`` their first rows) of a data set
    kept in parts, in the order asked, so that growing it never copies the whole."""
    which = np.searchsorted(offsets, index, side="right") - 1
    out = {k: np.empty((len(index), *v.shape[1:]), v.dtype) for k, v in parts[0].items()}
    for p in np.unique(which):
        sel = which == p
        for k in out:
            out[k][sel] = parts[p][k][index[sel] - offsets[p]]
    return out


def pretrain_q_network(model, obs: dict | list[dict], expert: np.ndarray | list[np.ndarray], epochs: int = 3,
                       batch_size: int = 256, seed: int = 0, learning_rate: float | None = None) -> float:
    """Cross-entropy on the expert sets (``obs`` dict of (N, ...) arrays, ``expert`` (N, n_actions)
    bool; or lists of such parts, used as one data set in that order) with the policy's optimizer,
    at ``learning_rate`` if given (the RL's is restored after); copies the result into the target
    network. A factorised Q head (``dqn.q_head``) is trained on its motion values alone, the widths
    left to the RL. Returns the final epoch's accuracy (the greedy action, or motion, is expert)."""
    expert_parts = expert if isinstance(expert, list) else [expert]
    parts = [{**o, "expert": e} for o, e in zip(obs if isinstance(obs, list) else [obs], expert_parts, strict=True)]
    offsets = np.cumsum([0] + [len(e) for e in expert_parts])[:-1]
    policy = model.policy
    policy.set_training_mode(True)
    gen = np.random.default_rng(seed)
    n = int(offsets[-1]) + len(expert_parts[-1])
    acc = 0.0
    with learning_rate_of(policy.optimizer, learning_rate):
        for _ in range(epochs):
            order = gen.permutation(n)
            correct = 0
            for s in range(0, n, batch_size):
                b = order[s:s + batch_size]
                rows = _rows(parts, offsets, b)
                mask = th.as_tensor(rows.pop("expert"), device=model.device)
                o, _ = policy.obs_to_tensor(rows)
                q, mask = supervised_logits(model.q_net, o, mask)
                loss = expert_cross_entropy(q, mask)
                policy.optimizer.zero_grad()
                loss.backward()
                policy.optimizer.step()
                correct += int(mask.gather(1, q.argmax(1, keepdim=True)).sum())
            acc = correct / n
    model.q_net_target.load_state_dict(model.q_net.state_dict())
    policy.set_training_mode(False)
    return acc


def calibrate_state_values(model, demos: Demonstrations, ridge: float = 1e-3, batch_size: int = 1024) -> dict:
    """Fit a factorised head's state-value output V (its last linear layer alone, by ridge least
    squares on the trunk's features) so that Q(s, a) of each demonstration step equals its
    discounted return to go, and copy the result into the target network. The classifier leaves V
    free (a softmax ignores it), so before this the Q-values do not track returns at all; V adds
    the same to every action of a state, so the greedy policy is unchanged (tested).

    Returns:
        the mean squared error of Q(s, a) against the returns before and after, and the
        correlation after.

    Raises:
        ConfigError: the model has no factorised head (``dqn.q_head``).
    """
    from cadence_bullet.errors import ConfigError
    from cadence_bullet.nav.dqn import FactorisedQHead

    head = model.q_net.q_net
    if not isinstance(head, FactorisedQHead):
        raise ConfigError("warm_start.calibrate_values needs dqn.q_head: factorised (a state value to fit)")
    hidden, rest = [], []
    with th.no_grad():
        for s in range(0, len(demos), batch_size):
            o, _ = model.policy.obs_to_tensor({k: v[s:s + batch_size] for k, v in demos.obs.items()})
            features = model.q_net.extract_features(o, model.q_net.features_extractor)
            h, q = head.trunk(features), head(features)
            taken = th.as_tensor(demos.actions[s:s + batch_size, None], device=model.device)
            hidden.append(h.double())
            rest.append((q.gather(1, taken)[:, 0] - head.value(h)[:, 0]).double())  # Q minus V: the advantages
        h, rest = th.cat(hidden), th.cat(rest)
        g = th.as_tensor(demos.returns, dtype=th.float64, device=model.device)
        before = float(((rest + head.value(h.float())[:, 0].double() - g) ** 2).mean())
    x = th.cat([h, th.ones(len(h), 1, dtype=th.float64, device=h.device)], 1)  # features and a bias
    wb = th.linalg.solve(x.T @ x + ridge * th.eye(x.shape[1], dtype=th.float64, device=h.device), x.T @ (g - rest))
    with th.no_grad():
        head.value.weight.copy_(wb[:-1, None].T.float())
        head.value.bias.copy_(wb[-1:].float())
    q_taken = rest + (x @ wb)
    model.q_net_target.load_state_dict(model.q_net.state_dict())
    return {"mse_before": before, "mse_after": float(((q_taken - g) ** 2).mean()),
            "correlation_after": float(th.corrcoef(th.stack([q_taken, g]))[0, 1])}


def warm_start(model, env: CadenceNavEnv, cfg, seed: int = 0) -> dict:
    """The whole warm start of a preset ``cfg`` on ``model`` before any RL: pre-train as a classifier
    on ``warm_start.demo_paths`` A* demonstrations, then ``warm_start.dagger_rounds`` DAgger rounds,
    then, with ``warm_start.calibrate_values``, the state values fitted to the demonstrations'
    returns (:func:`calibrate_state_values`), then (DQfD) ``dqfd.dqfd_pretrain_steps`` of DQfD's
    pre-training phase; with
    ``dqfd.demo_in_batch`` > 0 the demonstrations stay attached as DQfD's permanent set.

    Returns:
        what it measured: transitions, classifier accuracy, per DAgger round the states and
        accuracy, DQfD's loss, the wall seconds and those of each phase (``phases_s``).
    """
    import time

    w, q = cfg.warm_start, cfg.dqfd
    phases = {"demonstrations": 0.0, "classifier": 0.0, "dagger_flights": 0.0, "dqfd": 0.0}
    clock = [time.perf_counter()]

    def lap(phase: str) -> None:
        now = time.perf_counter()
        phases[phase] = round(phases[phase] + now - clock[0], 1)
        clock[0] = now

    started = clock[0]
    demos = collect_demonstrations(env, w.demo_paths, seed, w.demo_all_optimal, expert=w.expert,
                                   workers=w.label_workers if w.expert == "seen_map" else 1)
    lap("demonstrations")
    acc = pretrain_q_network(model, demos.obs, demos.expert, w.pretrain_epochs, seed=seed,
                             learning_rate=w.pretrain_learning_rate)
    lap("classifier")
    pre = {"transitions": len(demos), "accuracy": acc, "dagger": []}
    obs, expert = [demos.obs], [demos.expert]  # the aggregated labels, in parts (no copy of the whole)
    for r in range(w.dagger_rounds):
        round_seed = seeds.derive(seed, "dagger round", r)
        more_obs, more_expert = label_policy_states(env, model, w.dagger_paths, seed=round_seed, expert=w.expert,
                                                    workers=w.label_workers)
        lap("dagger_flights")
        obs.append(more_obs)
        expert.append(more_expert)
        acc = pretrain_q_network(model, obs, expert, w.dagger_epochs, seed=round_seed,
                                 learning_rate=w.pretrain_learning_rate)
        lap("classifier")
        pre["dagger"].append({"states": len(more_expert), "accuracy": acc})
    if w.calibrate_values:
        pre["value_fit"] = calibrate_state_values(model, demos)
        lap("classifier")
    if q.dqfd_pretrain_steps > 0:
        model.set_demonstrations(demos, seed)
        pre["dqfd_loss"] = model.pretrain_on_demonstrations(q.dqfd_pretrain_steps, w.pretrain_learning_rate)
        lap("dqfd")
    pre["seconds"] = round(time.perf_counter() - started, 1)
    pre["phases_s"] = phases
    if q.demo_in_batch > 0 and hasattr(model, "set_demonstrations"):
        model.set_demonstrations(demos, seed)
    return pre

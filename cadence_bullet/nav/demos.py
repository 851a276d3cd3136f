"""A* demonstrations: replay optimal paths in the env to get (observation, expert action) pairs,
and pre-train the Q-network as a classifier on them (the warm start of the reference calibration).
The motion comes from A*; the width is left at the largest (index 0) for the RL to learn."""

from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F

from cadence_bullet.nav.env import CadenceNavEnv


def collect_demonstrations(env: CadenceNavEnv, n_paths: int, seed: int = 0) -> tuple[dict, np.ndarray]:
    """Observations (dict of stacked arrays) and action indices from ``n_paths`` train paths."""
    paths = env.paths["train"]
    idx = np.random.default_rng(seed).permutation(len(paths))[:n_paths]
    obs_depth, obs_vec, actions = [], [], []
    for i in idx:
        obs, _ = env.reset(options={"split": "train", "index": int(i)})
        for a in paths.actions_of(int(i)):
            obs_depth.append(obs["depth"])
            obs_vec.append(obs["vec"])
            actions.append(int(a))  # in adaptive mode: motion a with rhos[0] (index a + 0 * n_motion)
            obs, _, terminated, truncated, _ = env.step(int(a))
            if terminated or truncated:
                break
    return {"depth": np.stack(obs_depth), "vec": np.stack(obs_vec)}, np.array(actions, np.int64)


def pretrain_q_network(model, obs: dict, actions: np.ndarray, epochs: int = 3, batch_size: int = 256,
                       seed: int = 0) -> float:
    """Cross-entropy on the expert actions with the policy's optimizer; copies the result into the
    target network. Returns the final training accuracy."""
    policy = model.policy
    policy.set_training_mode(True)
    gen = np.random.default_rng(seed)
    n = len(actions)
    acc = 0.0
    for _ in range(epochs):
        order = gen.permutation(n)
        correct = 0
        for s in range(0, n, batch_size):
            b = order[s:s + batch_size]
            o, _ = policy.obs_to_tensor({k: v[b] for k, v in obs.items()})
            q = model.q_net(o)
            target = th.as_tensor(actions[b], device=q.device)
            loss = F.cross_entropy(q, target)
            policy.optimizer.zero_grad()
            loss.backward()
            policy.optimizer.step()
            correct += int((q.argmax(1) == target).sum())
        acc = correct / n
    model.q_net_target.load_state_dict(model.q_net.state_dict())
    policy.set_training_mode(False)
    return acc

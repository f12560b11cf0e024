"""A tiny independent Q-learning (IQL) loop over `VecEnv` with PyTorch.

One Q-network shared by all agents (observation + agent one-hot in, one Q per action out),
epsilon-greedy over available actions, a replay of single transitions, and a target network.
`VecEnv` resets finished envs itself; `info["next_*"]` are the views the step ended in.
"""

import argparse

import numpy as np
import torch
from torch import nn

import iie_envs


def masked_argmax(q: torch.Tensor, avail: torch.Tensor) -> torch.Tensor:
    return q.masked_fill(avail == 0, -1e9).argmax(-1)


def train(steps: int = 3000, n_envs: int = 16, seed: int = 0, map_name: str = "3m") -> float:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    vec = iie_envs.VecEnv("combat", n_envs=n_envs, seed=seed, map=map_name)
    spec = vec.spec
    na, nx = spec.n_agents, spec.n_actions
    eye = torch.eye(na)

    def inputs(obs: np.ndarray) -> torch.Tensor:
        # Parameter sharing: the agent's one-hot tells the shared network who is acting.
        ids = eye.expand(obs.shape[0], na, na)
        return torch.cat([torch.from_numpy(obs), ids], -1)

    q = nn.Sequential(nn.Linear(spec.obs_dim + na, 64), nn.ReLU(), nn.Linear(64, nx))
    target = nn.Sequential(nn.Linear(spec.obs_dim + na, 64), nn.ReLU(), nn.Linear(64, nx))
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=5e-4)
    capacity, size, head = 50_000, 0, 0
    buf = {
        "obs": np.zeros((capacity, na, spec.obs_dim), np.float32),
        "act": np.zeros((capacity, na), np.int64),
        "rew": np.zeros(capacity, np.float32),
        "next_obs": np.zeros((capacity, na, spec.obs_dim), np.float32),
        "next_avail": np.zeros((capacity, na, nx), np.int8),
        "term": np.zeros(capacity, np.float32),
    }
    obs, state, avail = vec.reset()
    returns = []
    for t in range(steps):
        eps = max(0.05, 1.0 - t / (0.5 * steps))
        with torch.no_grad():
            greedy = masked_argmax(q(inputs(obs)), torch.from_numpy(avail)).numpy()
        explore = rng.random((n_envs, na)) < eps
        actions = np.where(explore, vec.sample_actions(), greedy)
        next_obs, next_state, next_avail, reward, term, trunc, info = vec.step(actions)
        idx = (head + np.arange(n_envs)) % capacity
        buf["obs"][idx], buf["act"][idx], buf["rew"][idx] = obs, actions, reward
        buf["next_obs"][idx] = info["next_obs"]
        buf["next_avail"][idx] = info["next_avail_actions"]
        # A truncated episode still bootstraps: only a real ending stops the return.
        buf["term"][idx] = term
        head, size = (head + n_envs) % capacity, min(size + n_envs, capacity)
        returns.extend(info["episode_return"][term | trunc].tolist())
        obs, avail = next_obs, next_avail
        if size >= 256:
            b = rng.integers(0, size, 256)
            with torch.no_grad():
                nq = target(inputs(buf["next_obs"][b]))
                nq = nq.masked_fill(torch.from_numpy(buf["next_avail"][b]) == 0, -1e9).max(-1).values
                y = torch.from_numpy(buf["rew"][b])[:, None] + 0.99 * (
                    1 - torch.from_numpy(buf["term"][b])[:, None]
                ) * nq
            qa = q(inputs(buf["obs"][b])).gather(-1, torch.from_numpy(buf["act"][b])[..., None])
            loss = nn.functional.mse_loss(qa.squeeze(-1), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
        if t % 200 == 0:
            target.load_state_dict(q.state_dict())
    return float(np.mean(returns[-50:])) if returns else 0.0


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--n-envs", type=int, default=16)
    args = parser.parse_args()
    print("mean return of the last 50 episodes:", train(args.steps, args.n_envs))

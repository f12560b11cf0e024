#!/usr/bin/env python3
"""The pymarl-style PyTorch QMIX update that issue 22 compares `iie bench qmix` against.

pymarl's QLearner.train on a batch of 32 full-length random episodes of SMAC 3m / 8m shapes (the
same sizes as `models/src/bench.rs`'s CASES): RNNAgent (fc1 -> ReLU -> GRUCell -> fc2, input =
obs + one-hot last action + one-hot agent id, built per step as pymarl's BasicMAC does), a
per-step loop over the online and target agents, double Q, QMixer with two-layer hypernetworks
(hypernet_embed 64, mixing_embed 32, bmm as pymarl has it), masked TD loss, RMSprop (lr 5e-4,
alpha 0.99, eps 1e-5) and grad-norm clipping at 10. Same matmul shapes as ours, so the ratio of
the two update times is the ratio of the implementations.

Usage: .venv/bin/python scripts/bench_torch_qmix.py [--map 3m|8m] [--iters N] [--threads T] [--json]
Also times the mixed-lengths batch (`update_ms_mixed_lengths`: episodes of 8 to the limit
transitions, padded and masked as pymarl pads them). Prints one row per map and batch (median wall ms of `--iters` updates after two warm-ups), in the format of
`iie bench ... --json` with bench = "torch_qmix". scripts/bench_qmix_vs_torch.sh interleaves it
with `iie bench qmix` over rounds.
"""
import argparse
import json
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

# (map, agents, obs_dim, state_dim, actions, episode_limit), as models/src/bench.rs.
CASES = {"3m": (3, 30, 48, 9, 60), "8m": (8, 80, 168, 14, 120)}


class RNNAgent(nn.Module):
    def __init__(self, input_dim, hidden, n_actions):
        super().__init__()
        self.hidden = hidden
        self.fc1 = nn.Linear(input_dim, hidden)
        self.rnn = nn.GRUCell(hidden, hidden)
        self.fc2 = nn.Linear(hidden, n_actions)

    def forward(self, inputs, h):
        x = F.relu(self.fc1(inputs))
        h = self.rnn(x, h.reshape(-1, self.hidden))
        return self.fc2(h), h


class QMixer(nn.Module):
    def __init__(self, n_agents, state_dim, embed=32, hyper_embed=64):
        super().__init__()
        self.n_agents, self.state_dim, self.embed = n_agents, state_dim, embed
        self.hyper_w_1 = nn.Sequential(
            nn.Linear(state_dim, hyper_embed), nn.ReLU(), nn.Linear(hyper_embed, embed * n_agents)
        )
        self.hyper_w_final = nn.Sequential(
            nn.Linear(state_dim, hyper_embed), nn.ReLU(), nn.Linear(hyper_embed, embed)
        )
        self.hyper_b_1 = nn.Linear(state_dim, embed)
        self.V = nn.Sequential(nn.Linear(state_dim, embed), nn.ReLU(), nn.Linear(embed, 1))

    def forward(self, agent_qs, states):
        bs = agent_qs.size(0)
        states = states.reshape(-1, self.state_dim)
        agent_qs = agent_qs.view(-1, 1, self.n_agents)
        w1 = torch.abs(self.hyper_w_1(states)).view(-1, self.n_agents, self.embed)
        b1 = self.hyper_b_1(states).view(-1, 1, self.embed)
        hidden = F.elu(torch.bmm(agent_qs, w1) + b1)
        w_final = torch.abs(self.hyper_w_final(states)).view(-1, self.embed, 1)
        v = self.V(states).view(-1, 1, 1)
        return (torch.bmm(hidden, w_final) + v).view(bs, -1, 1)


def mixed_lengths(limit):
    """Transitions per episode of the mixed-lengths batch, as models/src/bench.rs::mixed_lengths."""
    return [8 + i * (limit - 8) // 31 for i in range(32)]


def random_batch(n, obs_dim, state_dim, n_actions, limit, batch=32, seed=0, lengths=None):
    g = torch.Generator().manual_seed(seed)
    t = limit + 1
    if lengths is not None:
        # pymarl pads every episode to the batch's longest and masks the rest: the same
        # shapes as the full-length batch, with `filled` and `terminated` per episode.
        filled = torch.zeros(batch, t, 1)
        terminated = torch.zeros(batch, t, 1)
        for b, length in enumerate(lengths):
            filled[b, :length] = 1.0
            terminated[b, length - 1] = 1.0
        full = random_batch(n, obs_dim, state_dim, n_actions, limit, batch, seed)
        return {**full, "filled": filled, "terminated": terminated}
    return {
        "obs": torch.rand(batch, t, n, obs_dim, generator=g),
        "state": torch.rand(batch, t, state_dim, generator=g),
        "actions": torch.randint(0, n_actions, (batch, t, n, 1), generator=g),
        "avail": torch.ones(batch, t, n, n_actions),
        "reward": torch.rand(batch, t, 1, generator=g),
        "terminated": torch.cat([torch.zeros(batch, t - 2, 1), torch.ones(batch, 2, 1)], 1),
        "filled": torch.ones(batch, t, 1),
    }


class QLearner:
    def __init__(self, n, obs_dim, state_dim, n_actions):
        self.n, self.n_actions = n, n_actions
        input_dim = obs_dim + n_actions + n
        self.agent = RNNAgent(input_dim, 64, n_actions)
        self.target_agent = RNNAgent(input_dim, 64, n_actions)
        self.mixer = QMixer(n, state_dim)
        self.target_mixer = QMixer(n, state_dim)
        self.target_agent.load_state_dict(self.agent.state_dict())
        self.target_mixer.load_state_dict(self.mixer.state_dict())
        self.params = list(self.agent.parameters()) + list(self.mixer.parameters())
        self.opt = torch.optim.RMSprop(self.params, lr=5e-4, alpha=0.99, eps=1e-5)

    def build_inputs(self, batch, t):
        # BasicMAC._build_inputs: obs, one-hot last action, one-hot agent id.
        bs = batch["obs"].shape[0]
        inputs = [batch["obs"][:, t]]
        last = torch.zeros(bs, self.n, self.n_actions)
        if t > 0:
            last.scatter_(2, batch["actions"][:, t - 1], 1.0)
        inputs.append(last)
        inputs.append(torch.eye(self.n).unsqueeze(0).expand(bs, -1, -1))
        return torch.cat([x.reshape(bs * self.n, -1) for x in inputs], dim=1)

    def unroll(self, agent, batch):
        bs, t_len = batch["obs"].shape[:2]
        h = torch.zeros(bs * self.n, agent.hidden)
        outs = []
        for t in range(t_len):
            q, h = agent(self.build_inputs(batch, t), h)
            outs.append(q.view(bs, self.n, -1))
        return torch.stack(outs, dim=1)

    def train(self, batch, gamma=0.99):
        rewards = batch["reward"][:, :-1]
        actions = batch["actions"][:, :-1]
        terminated = batch["terminated"][:, :-1]
        mask = batch["filled"][:, :-1].clone()
        mask[:, 1:] = mask[:, 1:] * (1 - terminated[:, :-1])
        avail = batch["avail"]
        mac_out = self.unroll(self.agent, batch)
        chosen = torch.gather(mac_out[:, :-1], dim=3, index=actions).squeeze(3)
        with torch.no_grad():
            target_out = self.unroll(self.target_agent, batch)[:, 1:]
            target_out[avail[:, 1:] == 0] = -9999999
            detached = mac_out.clone().detach()
            detached[avail == 0] = -9999999
            best = detached[:, 1:].max(dim=3, keepdim=True)[1]
            target_max = torch.gather(target_out, 3, best).squeeze(3)
            target_tot = self.target_mixer(target_max, batch["state"][:, 1:])
        chosen_tot = self.mixer(chosen, batch["state"][:, :-1])
        targets = rewards + gamma * (1 - terminated) * target_tot
        td = (chosen_tot - targets.detach()) * mask
        loss = (td**2).sum() / mask.sum()
        self.opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, 10.0)
        self.opt.step()
        return loss.item()


def time_map(name, iters, mixed=False):
    n, obs_dim, state_dim, n_actions, limit = CASES[name]
    torch.manual_seed(0)
    learner = QLearner(n, obs_dim, state_dim, n_actions)
    lengths = mixed_lengths(limit) if mixed else None
    batch = random_batch(n, obs_dim, state_dim, n_actions, limit, lengths=lengths)
    for _ in range(2):
        learner.train(batch)
    ms = []
    for _ in range(iters):
        start = time.perf_counter()
        learner.train(batch)
        ms.append((time.perf_counter() - start) * 1e3)
    ms.sort()
    return ms[len(ms) // 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", choices=sorted(CASES), action="append")
    ap.add_argument("--iters", type=int, default=15)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    metric = "update_ms" if args.threads == 1 else f"update_ms_{args.threads}_threads"
    for name in args.map or ["3m", "8m"]:
        for mixed in [False, True]:
            ms = time_map(name, args.iters, mixed)
            name_of = metric + ("_mixed_lengths" if mixed else "")
            row = {"bench": "torch_qmix", "case": name, "metric": name_of, "value": ms, "unit": "ms"}
            print(json.dumps(row) if args.json else f"torch_qmix {name} {name_of} {ms:.2f} ms")


if __name__ == "__main__":
    main()

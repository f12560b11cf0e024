"""Where the PettingZoo bridge's per-step overhead goes (issue 22), in one Python process.

`iie bench pettingzoo` measures the bridge (Rust -> pipe -> worker -> pipe -> Rust) against
the env stepped in a plain Python loop. This splits the worker's share of the difference,
timing interleaved rounds in-process for mpe2.simple_spread_v3 (N = 3), with the same action
table for every variant:

  plain      env.step(dict) as the bench's plain loop does;
  bridge     Bridge.step_indices (the dict of actions, env.step, obs rows and the hook's
             state into the reply frame, the team reward and done flags);
  worker     + what the worker adds around it (request unpack, reply header pack);
  state      the hook's state read alone (its share of `bridge`).

What remains of the bench's overhead_us after `worker - plain` is the two pipe hand-offs and
the Rust side (the bench's round_trip_us row is one bare hand-off pair).

Usage: .venv/bin/python scripts/profile_pettingzoo_bridge.py [rounds] [steps_per_round]
"""

import json
import os
import struct
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "adapters/pettingzoo/python"))

import numpy as np  # noqa: E402

import iie_bridge  # noqa: E402
import iie_mpe  # noqa: E402
from mpe2 import simple_spread_v3  # noqa: E402


def factory():
    return simple_spread_v3.parallel_env(N=3, continuous_actions=False)


def main():
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 30
    per_round = int(sys.argv[2]) if len(sys.argv) > 2 else 500
    plain_env = factory()
    env = factory()
    bridge = iie_bridge.Bridge(env, iie_mpe.make_hook(env))
    agents = list(plain_env.possible_agents)
    n = len(agents)
    rng = np.random.default_rng(0)
    table = [tuple(int(x) for x in rng.integers(0, 5, n)) for _ in range(per_round)]
    step_fmt = struct.Struct(f"<{n}I")
    header = struct.Struct("<BxxxfI")
    frame = bytearray(64)
    requests = [step_fmt.pack(*a) for a in table]

    def plain():
        plain_env.reset(seed=1)
        for a in table:
            plain_env.step({agents[i]: a[i] for i in range(n) if agents[i] in plain_env.agents})
            if not plain_env.agents:
                plain_env.reset(seed=1)

    def bridged():
        bridge.reset(seed=1)
        for a in table:
            _, term, trunc, _ = bridge.step_indices(a)
            if term or trunc:
                bridge.reset(seed=1)

    def worker():
        bridge.reset(seed=1)
        for body in requests:
            reward, term, trunc, won = bridge.step_indices(step_fmt.unpack(body))
            header.pack_into(frame, 5, term | (trunc << 1) | (won << 2), reward, bridge.t)
            if term or trunc:
                bridge.reset(seed=1)

    def state():
        for _ in table:
            bridge._refresh_state()

    variants = {"plain": plain, "bridge": bridged, "worker": worker, "state": state}
    samples = {k: [] for k in variants}
    for r in range(rounds):
        order = list(variants) if r % 2 == 0 else list(reversed(variants))
        for k in order:
            t = time.perf_counter()
            variants[k]()
            samples[k].append((time.perf_counter() - t) / per_round * 1e6)
    med = {k: float(np.median(v)) for k, v in samples.items()}
    diffs = [w - p for w, p in zip(samples["worker"], samples["plain"])]
    out = {
        "rounds": rounds,
        "steps_per_round": per_round,
        "median_us_per_step": med,
        "worker_minus_plain_us": {
            "median": float(np.median(diffs)),
            "p25": float(np.percentile(diffs, 25)),
            "p75": float(np.percentile(diffs, 75)),
        },
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

"""Checks every MPE2 scenario iie_mpe lists: after reset_to(state of env A) env B shows the same
state and observations, and stays within 1e-4 of A under the same actions (float32 state,
float64 physics). Scenarios without a setter must get no hook. Run: python mpe_round_trip.py"""

import importlib
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../python"))
import iie_bridge  # noqa: E402
import iie_mpe  # noqa: E402

WITH_SETTER = [
    "simple_v3", "simple_spread_v3", "simple_tag_v3", "simple_speaker_listener_v4",
    "simple_reference_v3", "simple_push_v3", "simple_adversary_v3",
]
WITHOUT = ["simple_crypto_v3", "simple_world_comm_v3"]
TOLERANCE = 1e-4


def pick(bridge, rng):
    return [int(rng.choice(np.flatnonzero(bridge.avail[i]))) for i in range(bridge.n_agents)]


def check(name):
    mod = importlib.import_module("mpe2." + name)
    a_env, b_env = mod.parallel_env(), mod.parallel_env()
    a = iie_bridge.Bridge(a_env, iie_mpe.make_hook(a_env))
    b = iie_bridge.Bridge(b_env, iie_mpe.make_hook(b_env))
    rng = np.random.default_rng(0)
    after_reset = after_steps = 0.0
    for seed in range(10):
        a.reset(seed=seed)
        for _ in range(int(rng.integers(0, 20))):
            a.step_indices(pick(a, rng))
        # b starts from another seed (other goals), so the goal setters are exercised
        b.reset_to(a.state_buf.copy(), a.t, seed + 100)
        after_reset = max(after_reset, np.abs(a.state_buf - b.state_buf).max(), np.abs(a.obs - b.obs).max())
        assert (a.avail == b.avail).all() and a.t == b.t
        while a.env.agents:
            acts = pick(a, rng)
            ra, rb = a.step_indices(acts), b.step_indices(acts)
            assert ra[1:] == rb[1:], (ra, rb)
            after_steps = max(after_steps, np.abs(a.state_buf - b.state_buf).max(),
                              np.abs(a.obs - b.obs).max(), abs(ra[0] - rb[0]))
        lo, hi = zip(*[(g["kind"].get("low", 0.0), g["kind"].get("high", 1.0)) for g in a.layout for _ in range(g["len"])])
        assert (a.state_buf >= np.array(lo) - 1e-6).all() and (a.state_buf <= np.array(hi) + 1e-6).all(), name
    assert after_reset <= 1e-6 and after_steps <= TOLERANCE, (name, after_reset, after_steps)
    print(f"{name} ok (after reset_to {after_reset:.1e}, after steps {after_steps:.1e})")


for name in WITH_SETTER:
    check(name)
for name in WITHOUT:
    env = importlib.import_module("mpe2." + name).parallel_env()
    assert iie_mpe.make_hook(env) is None, name
    print(f"{name} ok (no setter: reset_to unsupported)")

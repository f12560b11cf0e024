"""Checks that the bridge's per-step fast paths give exactly what the general code gives: after
every reset and step, the obs rows, masks and alive flags equal a rerun of the general path on
the same observations, and the hook's state equals the entity fields read through mpe2's own
properties. Runs the MPE2 scenarios (fast path where rows are plain, general path where they
are not) and the fault env (Dict observations, masks, agents leaving). Prints one line per env;
the simple_spread line says how many steps took the fast path. Run: python bridge_fast_path.py"""

import importlib
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "../../python"))
sys.path.insert(0, HERE)
import iie_bridge  # noqa: E402
import iie_mpe  # noqa: E402


def reference_state(hook):
    fields = [getattr(e.state, attr) for e, attr, _ in hook.slots]
    if hook.goals is not None:
        n = len(hook.world.landmarks)
        fields += [np.eye(n)[g] for g in hook.goals[1](hook.world)]
    return np.concatenate(fields).astype(np.float32)


def check_views(bridge, obs, infos):
    got = bridge.obs.copy(), bridge.avail.copy(), bridge.alive.copy(), bridge.state_buf.copy()
    bridge._refresh_rows(obs, infos)
    want = bridge.obs, bridge.avail, bridge.alive
    for g, w, what in zip(got, want, ("obs", "avail", "alive")):
        assert (g == w).all(), (what, g, w)
    if bridge.hook is not None:
        ref = reference_state(bridge.hook)
        assert (got[3] == ref).all(), (got[3], ref)


def run(bridge, seeds, rng):
    fast = steps = 0
    for seed in seeds:
        obs, infos = bridge.reset(seed=seed)
        check_views(bridge, obs, infos)
        while bridge.env.agents:
            acts = [int(rng.choice(np.flatnonzero(bridge.avail[i]))) for i in range(bridge.n_agents)]
            reward, terminated, truncated, _ = bridge.step_indices(acts)
            fast += bridge.views_full
            steps += 1
            assert reward == float(sum(bridge.last_rewards.values())), reward
            ended = not bridge.env.agents
            assert (terminated or truncated) == ended and not (terminated and truncated)
            check_views(bridge, bridge.last_obs_seen, bridge.last_infos)
    return fast, steps


def remember_obs(bridge):
    """Keeps each step's raw observations, which step_indices does not return."""
    step = bridge.env.step

    def keeping(actions):
        out = step(actions)
        bridge.last_obs_seen = out[0]
        return out

    bridge.env.step = keeping


rng = np.random.default_rng(0)
for name in ["simple_spread_v3", "simple_v3", "simple_tag_v3", "simple_speaker_listener_v4",
             "simple_reference_v3", "simple_push_v3", "simple_adversary_v3", "simple_crypto_v3"]:
    env = importlib.import_module("mpe2." + name).parallel_env()
    bridge = iie_bridge.Bridge(env, iie_mpe.make_hook(env))
    remember_obs(bridge)
    fast, steps = run(bridge, range(4), rng)
    if name == "simple_spread_v3":
        # every step but the last of each episode (everyone leaves there) is a fast one
        assert fast == steps - 4, (fast, steps)
    print(f"{name} ok ({fast} of {steps} steps on the fast path)")

fault_env = importlib.import_module("iie_fault_env")
for kwargs in ({}, {"leave_at": 3}, {"info_mask": True}):
    bridge = iie_bridge.Bridge(fault_env.parallel_env(**kwargs))
    remember_obs(bridge)
    fast, steps = run(bridge, range(3), rng)
    assert fast == 0, kwargs
    print(f"iie_fault_env {kwargs} ok ({steps} steps, general path)")

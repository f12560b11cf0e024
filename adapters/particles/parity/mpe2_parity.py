"""Compare iie-particles' spread with MPE2's simple_spread_v3 under fixed actions.

Usage (from the repository root, after building the example in release):
    CARGO_TARGET_DIR=target-particles cargo build --release -p iie-particles --examples
    .venv/bin/python adapters/particles/parity/mpe2_parity.py [path/to/particles_trajectory]

For each case the same initial state (MPE2's own reset, or hand-placed agents) and the same
action sequence run through both; the script prints the largest per-step differences in
positions, velocities, summed rewards and observations, per integrator. Exit status 1 if the
contact-free case under the `mpe` integrator differs by more than 1e-5 (f32 rounding).
"""

import json
import subprocess
import sys

import numpy as np
from mpe2 import simple_spread_v3

BIN = sys.argv[1] if len(sys.argv) > 1 else "target-particles/release/examples/particles_trajectory"
N = 3
STEPS = 25


def mpe_run(pos, landmarks, actions):
    env = simple_spread_v3.parallel_env(N=N, max_cycles=STEPS + 1, local_ratio=0.5)
    env.reset(seed=0)
    world = env.unwrapped.world
    for a, p in zip(world.agents, pos):
        a.state.p_pos = np.array(p, dtype=np.float64)
        a.state.p_vel = np.zeros(2)
    for l, p in zip(world.landmarks, landmarks):
        l.state.p_pos = np.array(p, dtype=np.float64)
    names = env.agents[:]
    rows = [dict(pos=[a.state.p_pos.copy() for a in world.agents],
                 vel=[a.state.p_vel.copy() for a in world.agents], reward=0.0,
                 obs=np.concatenate([env.unwrapped.observe(n) for n in names]))]
    for step in actions:
        _, rew, _, _, _ = env.step({n: step[i] for i, n in enumerate(names)})
        rows.append(dict(pos=[a.state.p_pos.copy() for a in world.agents],
                         vel=[a.state.p_vel.copy() for a in world.agents],
                         reward=float(sum(rew.values())),
                         obs=np.concatenate([env.unwrapped.observe(n) for n in names])))
    return rows


def ours(pos, landmarks, actions, integrator, arena):
    request = dict(n=N, integrator=integrator, arena=arena, pos=pos, landmarks=landmarks,
                   actions=actions)
    out = subprocess.run([BIN], input=json.dumps(request), capture_output=True, text=True,
                         check=True).stdout
    return [json.loads(line) for line in out.splitlines()]


def compare(a, b):
    dp = max(np.abs(np.array(x["pos"]) - np.array(y["pos"])).max() for x, y in zip(a, b))
    dv = max(np.abs(np.array(x["vel"]) - np.array(y["vel"])).max() for x, y in zip(a, b))
    dr = max(abs(x["reward"] - y["reward"]) for x, y in zip(a[1:], b[1:]))
    do = max(np.abs(np.array(x["obs"]) - np.array(y["obs"])).max() for x, y in zip(a, b))
    return dp, dv, dr, do


def main():
    env = simple_spread_v3.parallel_env(N=N, max_cycles=STEPS)
    env.reset(seed=3)
    w = env.unwrapped.world
    start = [a.state.p_pos.tolist() for a in w.agents]
    marks = [l.state.p_pos.tolist() for l in w.landmarks]
    rng = np.random.default_rng(0)
    cases = {
        # MPE2's own reset (seed 3), the same random actions for both
        "random actions, MPE2 reset": (start, marks,
                                       rng.integers(0, 5, size=(STEPS, N)).tolist(), 50.0),
        # spread apart, each agent circles: no contacts
        "contact-free, hand-placed": ([[-0.8, -0.8], [0.8, -0.8], [0.0, 0.8]], marks,
                                      [[(t // 4 + i) % 4 + 1 for i in range(N)]
                                       for t in range(STEPS)], 50.0),
        # agents 0 and 1 drive into each other for 10 steps, then rest
        "head-on collision": ([[-0.5, 0.0], [0.5, 0.0], [0.0, 0.9]], marks,
                              [[2, 1, 0] if t < 10 else [0, 0, 0] for t in range(STEPS)], 50.0),
        # agent 0 nudges a resting agent 1 (two steps of +x, then coasting)
        "gentle push": ([[-0.25, 0.0], [0.2, 0.0], [0.0, 0.9]], marks,
                        [[2, 0, 0] if t < 2 else [0, 0, 0] for t in range(STEPS)], 50.0),
        # agent 0 drives into the default arena's wall (MPE2 has none)
        "wall at 1.5 (MPE2 unbounded)": ([[0.9, 0.0], [-0.5, -0.5], [-0.5, 0.5]], marks,
                                         [[2, 0, 0]] * STEPS, 1.5),
    }
    print("| case | integrator | max pos diff | max vel diff | max reward diff | max obs diff "
          "| final x of agents 0, 1: MPE2 / ours |")
    print("|---|---|---|---|---|---|---|")
    failed = False
    for name, (pos, lm, actions, arena) in cases.items():
        ref = mpe_run(pos, lm, actions)
        for integrator in ["mpe", "rapier"]:
            got = ours(pos, lm, actions, integrator, arena)
            dp, dv, dr, do = compare(ref, got)
            end = f"{ref[-1]['pos'][0][0]:.3f}, {ref[-1]['pos'][1][0]:.3f} / {got[-1]['pos'][0][0]:.3f}, {got[-1]['pos'][1][0]:.3f}"
            print(f"| {name} | {integrator} | {dp:.2e} | {dv:.2e} | {dr:.2e} | {do:.2e} | {end} |")
            if name.startswith("contact-free") and integrator == "mpe" and max(dp, dv, do) > 1e-5:
                failed = True
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()

"""Steps per second of the Python faces and of VecEnv, as JSON lines like `iie bench` rows.

    python python/bench.py            # every env, best of 3 runs each
    python python/bench.py --quick    # a tenth of the steps

Cases: `native` (a Rust loop, no Python: the ceiling), `raw_loop` (a Python loop over
`iie_envs.Env`: `sample_actions` + `step`), `smac_loop` (what a pymarl runner does per step:
`get_state`, `get_obs`, `get_avail_actions`, `step`), `parallel_loop` (the PettingZoo dict
API), and `vec_env_nN_tT` (`VecEnv` with N envs on T threads: `sample_actions` + `step`,
counting N env steps per call; the median over `--rounds` rounds interleaved with `native`, and
the median same-round ratio to `native` as `..._vs_native`).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

# numpy's OpenBLAS threads spin after import and took ~3% of the samples from VecEnv's two
# threads (perf, 3m); nothing here uses BLAS.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import iie_envs
from iie_envs import _native
from iie_envs.spec import config_json

# (kind, config, case name, share of the step budget: slow envs get fewer steps)
ENVS = [
    ("combat", {"map": "3m"}, "3m", 1.0),
    ("combat", {"map": "8m"}, "8m", 0.3),
    ("particles", {"scenario": "spread"}, "particles_spread", 1.0),
    ("predator_prey", {}, "predator_prey", 1.0),
    ("mujoco", {"scene": "box_push"}, "mujoco_box_push", 0.05),
]


def row(case: str, value: float, metric: str = "steps_per_s", unit: str = "steps/s") -> str:
    return json.dumps({"bench": "python", "case": case, "metric": metric, "value": value, "unit": unit})


def best(fn, steps: int, repeats: int) -> float:
    fn(max(steps // 10, 1))  # warm up
    return max(fn(steps) for _ in range(repeats))


def raw_loop(kind, config):
    env = iie_envs.make_raw(kind, seed=0, **config)

    def run(steps):
        env.reset()
        step, sample, reset = env.step, env.sample_actions, env.reset
        start = time.perf_counter()
        for _ in range(steps):
            _, terminated, truncated, _ = step(sample())
            if terminated or truncated:
                reset()
        return steps / (time.perf_counter() - start)

    return run


def smac_loop(kind, config):
    env = iie_envs.make_smac(kind, seed=0, **config)

    def run(steps):
        env.reset()
        start = time.perf_counter()
        for _ in range(steps):
            env.get_state(), env.get_obs(), env.get_avail_actions()
            _, terminated, _ = env.step(env.raw.sample_actions())
            if terminated:
                env.reset()
        return steps / (time.perf_counter() - start)

    return run


def parallel_loop(kind, config):
    env = iie_envs.make(kind, seed=0, **config)

    def run(steps):
        env.reset()
        start = time.perf_counter()
        for _ in range(steps):
            a = env.raw.sample_actions()
            env.step({agent: a[i] for i, agent in enumerate(env.agents)})
            if not env.agents:
                env.reset()
        return steps / (time.perf_counter() - start)

    return run


def vec_loop(kind, config, n_envs, threads):
    vec = iie_envs.VecEnv(kind, n_envs=n_envs, seed=0, num_threads=threads, **config)

    def run(steps):
        vec.reset()
        calls = max(steps // n_envs, 1)
        start = time.perf_counter()
        for _ in range(calls):
            vec.step(vec.sample_actions())
        return calls * n_envs / (time.perf_counter() - start)

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a tenth of the steps")
    parser.add_argument("--only", help="only envs whose case name contains this")
    parser.add_argument("--n-envs", type=int, default=256, help="envs per VecEnv")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved VecEnv/native rounds (medians)")
    args = parser.parse_args()
    budget = 5_000 if args.quick else 50_000
    cores = os.cpu_count() or 1
    for kind, config, name, share in ENVS:
        if args.only and args.only not in name:
            continue
        steps = max(int(budget * share), 500)
        native = best(lambda n: _native.native_steps_per_second(kind, config_json(config), n), steps, 3)
        print(row(f"{name}/native", native), flush=True)
        for face, make in [("raw_loop", raw_loop), ("smac_loop", smac_loop), ("parallel_loop", parallel_loop)]:
            print(row(f"{name}/{face}", best(make(kind, config), steps, 3)), flush=True)
        # VecEnv against the native loop, interleaved round by round: this machine's speed
        # drifts by +-30-40% within a minute, so only same-round ratios are comparable.
        threads = sorted({1, cores})
        vec = {t: vec_loop(kind, config, args.n_envs, t) for t in threads}
        rates = {t: [] for t in threads}
        ratios = {t: [] for t in threads}
        for _ in range(args.rounds):
            base = best(lambda n: _native.native_steps_per_second(kind, config_json(config), n), 4 * steps, 1)
            for t in threads:
                rates[t].append(best(vec[t], 4 * steps, 1))
                ratios[t].append(rates[t][-1] / base)
        for t in threads:
            case = f"{name}/vec_env_n{args.n_envs}_t{t}"
            print(row(case, statistics.median(rates[t])), flush=True)
            print(row(f"{case}_vs_native", statistics.median(ratios[t]), "ratio", "x"), flush=True)


if __name__ == "__main__":
    main()

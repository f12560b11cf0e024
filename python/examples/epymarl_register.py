"""Pointing EPyMARL (or pymarl) at an iie env: one line in the runner's env REGISTRY.

In an EPyMARL checkout, add to `src/envs/__init__.py`:

    import iie_envs
    REGISTRY["iie"] = iie_envs.epymarl_env

and create `src/config/envs/iie.yaml`:

    env: iie
    env_args:
      kind: combat
      map: 3m
      reward: dense
    t_max: 2050000

then `python src/main.py --config=qmix --env-config=iie`. pymarl (SMAC's 3-tuple `step`) takes
`REGISTRY["iie"] = partial(env_fn, env=iie_envs.SmacEnv)` instead. This file plays the
runner's part with a stand-in REGISTRY, calling the env the way the runners do, so the tests
keep it honest.
"""

from functools import partial

import numpy as np

import iie_envs


def env_fn(env, **kwargs):  # pymarl's helper
    return env(**kwargs)


REGISTRY = {
    "iie": iie_envs.epymarl_env,
    "iie_pymarl": partial(env_fn, env=iie_envs.SmacEnv),
}


def run_episode(name: str, env_args: dict, seed: int = 0) -> dict:
    # The runner passes env_args with the run's seed; EPyMARL adds its reward options.
    extra = {"common_reward": True, "reward_scalarisation": "sum"} if name == "iie" else {}
    env = REGISTRY[name](**env_args, seed=seed, **extra)
    info = env.get_env_info()
    rng = np.random.default_rng(seed)
    env.reset()
    terminated = False
    while not terminated:
        state, obs, avail = env.get_state(), env.get_obs(), env.get_avail_actions()
        assert len(obs) == info["n_agents"] and len(state) == info["state_shape"]
        actions = [rng.choice(np.flatnonzero(a)) for a in avail]
        if name == "iie":
            _, reward, terminated, truncated, step_info = env.step(actions)
            terminated = terminated or truncated
        else:
            reward, terminated, step_info = env.step(actions)
        # What the runners store as "terminated": a step-limit ending is not terminal.
        _ = terminated != step_info.get("episode_limit", False)
    return env.get_stats()


if __name__ == "__main__":
    print(run_episode("iie", {"kind": "combat", "map": "3m"}))
    print(run_episode("iie_pymarl", {"kind": "combat", "map": "3m"}))

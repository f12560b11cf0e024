"""Pointing (e)pymarl at an iie env: register `SmacEnv` in the runner's env REGISTRY.

In an epymarl checkout, add to `src/envs/__init__.py`:

    from iie_envs import SmacEnv
    REGISTRY["iie"] = partial(env_fn, env=SmacEnv)

and create `src/config/envs/iie.yaml`:

    env: iie
    env_args:
      kind: combat
      map: 3m
      reward: dense
      step_api: epymarl   # pymarl (SMAC's 3-tuple step) is the default
    t_max: 2050000

then `python src/main.py --config=qmix --env-config=iie`. This file plays the runner's part
with a stand-in REGISTRY, the way the runners call the env, so the tests keep it honest.
"""

from functools import partial

import numpy as np

from iie_envs import SmacEnv


def env_fn(env, **kwargs):  # epymarl's own helper, verbatim in spirit
    return env(**kwargs)


REGISTRY = {"iie": partial(env_fn, env=SmacEnv)}


def run_episode(env_args: dict, seed: int = 0) -> dict:
    # The runner passes env_args plus the run's seed (and epymarl's reward options).
    env = REGISTRY["iie"](**env_args, seed=seed, common_reward=True, reward_scalarisation="sum")
    info = env.get_env_info()
    rng = np.random.default_rng(seed)
    env.reset()
    terminated = truncated = False
    while not (terminated or truncated):
        state, obs, avail = env.get_state(), env.get_obs(), env.get_avail_actions()
        assert len(obs) == info["n_agents"] and len(state) == info["state_shape"]
        actions = [rng.choice(np.flatnonzero(a)) for a in avail]
        if env.step_api == "epymarl":
            _, reward, terminated, truncated, step_info = env.step(actions)
        else:
            reward, terminated, step_info = env.step(actions)
    return env.get_stats()


if __name__ == "__main__":
    print(run_episode({"kind": "combat", "map": "3m", "step_api": "epymarl"}))
    print(run_episode({"kind": "combat", "map": "3m"}))

"""Same seeds give the same rollouts; different seeds give different ones."""

import numpy as np

import iie_envs


def rollout(kind, config, seed, steps=200):
    env = iie_envs.make_raw(kind, seed=seed, **config)
    env.reset()
    out = [env.state().copy()]
    for _ in range(steps):
        reward, terminated, truncated, _ = env.step(env.sample_actions())
        out.append(np.concatenate([env.obs().ravel(), env.state(), [reward]]))
        if terminated or truncated:
            env.reset()
    return np.concatenate(out)


def test_same_seed_same_rollout(env_case):
    kind, config = env_case
    a, b = rollout(kind, config, 3), rollout(kind, config, 3)
    np.testing.assert_array_equal(a, b)


def test_other_seed_other_rollout(env_case):
    kind, config = env_case
    assert not np.array_equal(rollout(kind, config, 3), rollout(kind, config, 4))


def test_reset_with_seed_restarts_the_schedule():
    env = iie_envs.make("combat", map="3m", seed=5)
    first, _ = env.reset()
    env.reset()
    again, _ = env.reset(seed=5)
    for agent in env.agents:
        np.testing.assert_array_equal(first[agent]["observation"], again[agent]["observation"])

"""`VecEnv` plays exactly what N single envs play, whatever the thread count."""

import numpy as np
import pytest

import iie_envs


def single_env_run(kind, config, seeds, steps):
    envs = [iie_envs.make_raw(kind, seed=s, **config) for s in seeds]
    for e in envs:
        e.reset()
    obs, rewards, dones = [], [], []
    for _ in range(steps):
        step_r, step_d = [], []
        for e in envs:
            reward, terminated, truncated, _ = e.step(e.sample_actions())
            if terminated or truncated:
                e.reset()
            step_r.append(reward)
            step_d.append(terminated or truncated)
        obs.append(np.stack([e.obs() for e in envs]))
        rewards.append(step_r)
        dones.append(step_d)
    return np.stack(obs), np.float32(rewards), np.array(dones)


def vec_env_run(kind, config, seeds, steps, num_threads):
    vec = iie_envs.VecEnv(kind, seeds=seeds, num_threads=num_threads, **config)
    vec.reset()
    obs, rewards, dones = [], [], []
    for _ in range(steps):
        o, _, _, r, term, trunc, _ = vec.step(vec.sample_actions())
        obs.append(o)
        rewards.append(r)
        dones.append(term | trunc)
    return np.stack(obs), np.stack(rewards), np.stack(dones)


@pytest.mark.parametrize("kind,config", [("combat", {"map": "3m"}), ("particles", {})])
def test_1k_steps_equal_n_single_envs(kind, config):
    seeds = [0, 1, 2, 7]
    single = single_env_run(kind, config, seeds, 1000)
    for threads in (1, 2):
        vec = vec_env_run(kind, config, seeds, 1000, threads)
        for a, b in zip(single, vec):
            np.testing.assert_array_equal(a, b)
    assert single[2].sum() > len(seeds)  # episodes ended, so auto-reset was exercised


def test_next_views_and_episode_stats():
    vec = iie_envs.VecEnv("predator_prey", n_envs=3, seed=0, episode_limit=4)
    obs, state, avail = vec.reset()
    assert obs.shape == (3, 4, vec.spec.obs_dim) and avail.dtype == np.int8
    for t in range(4):
        obs, state, avail, reward, term, trunc, info = vec.step(vec.sample_actions())
    assert (term | trunc).all()
    np.testing.assert_array_equal(info["episode_length"], [4, 4, 4])
    # After the auto-reset the returned views are the new episode's; next_* the old one's.
    assert not np.array_equal(info["next_state"], state)


def test_bad_actions_raise_and_change_nothing():
    vec = iie_envs.VecEnv("combat", n_envs=2, seed=0, map="3m")
    vec.reset()
    before = vec.views_now()[1].copy()
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        vec.step(np.zeros((2, 2), dtype=np.int64))
    with pytest.raises(ValueError, match="env 0: agent 0: action 0 is not available"):
        vec.step(np.zeros((2, 3), dtype=np.int64))
    with pytest.raises(ValueError, match="negative"):
        vec.step(-np.ones((2, 3), dtype=np.int64))
    with pytest.raises(ValueError, match="must be integers"):
        vec.step(np.ones((2, 3)) * 1.5)
    np.testing.assert_array_equal(vec.views_now()[1], before)


def test_step_before_reset_and_reset_to():
    vec = iie_envs.VecEnv("predator_prey", n_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 4), dtype=np.int64))
    _, state, _ = vec.reset()
    report = vec.reset_to(1, state[0], 2)
    assert report["distance"] == 0.0
    np.testing.assert_array_equal(vec.views_now()[1][1], state[0])
    with pytest.raises(ValueError, match="index 5"):
        vec.reset_to(5, state[0], 0)

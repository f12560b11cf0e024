"""The SMAC-style face against the Rust env's own numbers and SMAC's published sizes."""

import json

import numpy as np
import pytest

import iie_envs
from iie_envs import _native


def test_env_info_matches_smac_3m():
    # SMAC's 3m: 30 obs features, 48 state features, 9 actions, 60-step limit.
    env = iie_envs.make_smac("combat", map="3m")
    assert env.get_env_info() == {
        "state_shape": 48,
        "obs_shape": 30,
        "n_actions": 9,
        "n_agents": 3,
        "episode_limit": 60,
    }


@pytest.mark.parametrize(
    "kind,config",
    [("combat", {"map": "3m"}), ("combat", {"map": "MMM2"}), ("particles", {}), ("predator_prey", {})],
)
def test_smac_face_replays_the_rust_env(kind, config):
    env = iie_envs.make_smac(kind, seed=11, **config)
    obs, state = env.reset()
    info = env.get_env_info()
    na, nx = info["n_agents"], info["n_actions"]
    rng = np.random.default_rng(0)
    actions, rewards, dones = [], [], []
    seen_obs, seen_state, seen_avail = [np.stack(obs)], [state], [env.get_avail_actions()]
    for _ in range(info["episode_limit"]):
        avail = np.array(env.get_avail_actions())
        a = [int(rng.choice(np.flatnonzero(avail[i]))) for i in range(na)]
        reward, terminated, step_info = env.step(a)
        assert set(step_info) >= {"battle_won", "episode_limit"}
        actions.append(a)
        rewards.append(reward)
        dones.append(terminated)
        seen_obs.append(np.stack(env.get_obs()))
        seen_state.append(env.get_state())
        seen_avail.append(env.get_avail_actions())
        if terminated:
            break
    r_rewards, r_dones, r_obs, r_state, r_avail = _native.reference_rollout(
        kind, json.dumps(config), 11, actions
    )
    np.testing.assert_array_equal(np.float32(rewards), np.float32(r_rewards))
    assert dones == r_dones
    np.testing.assert_array_equal(np.stack(seen_obs).ravel(), np.float32(r_obs))
    np.testing.assert_array_equal(np.stack(seen_state).ravel(), np.float32(r_state))
    np.testing.assert_array_equal(np.array(seen_avail, dtype=bool).ravel(), np.array(r_avail))
    assert np.array(seen_avail).shape[1:] == (na, nx)


def test_episode_limit_flag_and_stats():
    env = iie_envs.make_smac("predator_prey", seed=0, episode_limit=5)
    env.reset()
    for t in range(5):
        reward, terminated, info = env.step([0] * env.n_agents)
    assert terminated and info["episode_limit"]
    assert env.get_stats()["battles_game"] == 1


def test_epymarl_step_api_and_its_extra_args():
    env = iie_envs.make_smac(
        "combat", map="3m", step_api="epymarl", common_reward=True, reward_scalarisation="sum"
    )
    obs, info = env.reset(seed=0)
    assert len(obs) == 3 and info == {}
    out = env.step(env.raw.sample_actions())
    assert len(out) == 5 and "episode_limit" in out[4]
    with pytest.raises(ValueError, match="common_reward"):
        iie_envs.epymarl_env(kind="combat", common_reward=False, reward_scalarisation="sum")
    limited = iie_envs.epymarl_env(kind="predator_prey", episode_limit=2)
    limited.reset()
    limited.step([0] * 4)
    _, _, terminated, truncated, info = limited.step([0] * 4)
    assert (terminated, truncated, info["episode_limit"]) == (False, True, True)

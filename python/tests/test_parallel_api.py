"""PettingZoo's own API test on every env, plus the spaces and render the test does not check."""

import numpy as np
from pettingzoo.test import parallel_api_test

import iie_envs


def test_parallel_api_test(env_case):
    kind, config = env_case
    parallel_api_test(iie_envs.make(kind, seed=0, **config), num_cycles=300)


def test_observations_lie_in_their_spaces(env_case):
    kind, config = env_case
    env = iie_envs.make(kind, seed=1, **config)
    obs, infos = env.reset()
    for _ in range(50):
        for agent, o in obs.items():
            assert env.observation_space(agent).contains(o), agent
        state = env.state()
        assert state.dtype == np.float32 and env.state_space.contains(state)
        actions = {
            a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents
        }
        obs, rewards, terms, truncs, infos = env.step(actions)
        if not env.agents:
            obs, infos = env.reset()


def test_render_returns_svg(env_case):
    kind, config = env_case
    env = iie_envs.make(kind, seed=0, render_mode="svg", **config)
    env.reset()
    svg = env.render()
    assert isinstance(svg, str) and ("<svg" in svg or "<html" in svg.lower())


def test_state_layout_covers_the_state(env_case):
    kind, config = env_case
    env = iie_envs.make(kind, **config)
    ranges = env.spec.layout_ranges()
    covered = sorted(i for r in ranges.values() for i in r)
    assert covered == list(range(env.spec.state_dim))
    assert all(g.low <= g.high for g in env.state_layout)

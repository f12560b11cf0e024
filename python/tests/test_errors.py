"""Rust errors arrive as Python exceptions carrying the Rust message."""

import numpy as np
import pytest

import iie_envs


def test_unknown_kind_and_field():
    with pytest.raises(ValueError, match="unknown env kind `starcraft`.*combat"):
        iie_envs.make("starcraft")
    with pytest.raises(ValueError, match="unknown field `mapp`"):
        iie_envs.make("combat", mapp="3m")
    with pytest.raises(ValueError, match="unknown map `nope`"):
        iie_envs.make("combat", map="nope")
    with pytest.raises(ValueError, match="missing field `scene`"):
        iie_envs.make("mujoco")
    with pytest.raises(ValueError, match="n_agents"):
        iie_envs.make("particles", scenario="reference")


def test_step_errors():
    env = iie_envs.make_raw("combat", map="3m", seed=0)
    with pytest.raises(RuntimeError, match="has not been reset"):
        env.step([1, 1, 1])
    env.reset()
    with pytest.raises(ValueError, match="expected 3 actions \\(one per agent\\), got 2"):
        env.step([1, 1])
    with pytest.raises(ValueError, match="agent 0: action 0 is not available"):
        env.step(np.array([0, 1, 1]))
    with pytest.raises(ValueError, match="action 99 is not available"):
        env.step([99, 1, 1])
    with pytest.raises(ValueError, match="negative"):
        env.step([-1, 1, 1])
    with pytest.raises(ValueError, match="sequence of ints"):
        env.step("abc")


def test_finished_episode_and_parallel_face():
    par = iie_envs.make("predator_prey", episode_limit=1)
    par.reset()
    par.step({a: 0 for a in par.agents})
    assert par.agents == []
    with pytest.raises(RuntimeError, match="episode has ended"):
        par.step({})
    par.reset()
    with pytest.raises(ValueError, match="no action for"):
        par.step({"agent_0": 0})

"""`reset_to(state, timestep)` round trip, and states outside the layout as exceptions."""

import numpy as np
import pytest

import iie_envs


def test_round_trip(env_case):
    kind, config = env_case
    env = iie_envs.make_raw(kind, seed=2, **config)
    env.reset()
    for _ in range(3):
        env.step(env.sample_actions())
    saved, t = env.state().copy(), env.timestep()
    env.reset()  # somewhere else entirely
    report = env.reset_to(saved, t)
    assert env.timestep() == t
    np.testing.assert_allclose(env.state(), saved, atol=report["tolerance"] + 1e-6)
    assert report["distance"] <= report["tolerance"] + 1e-6
    # The restored env steps on.
    env.step(env.sample_actions())


def test_parallel_face_reset_options_and_smac_face():
    par = iie_envs.make("predator_prey", seed=0)
    par.reset()
    par.step({a: 0 for a in par.agents})
    s = par.state().copy()
    par.reset()
    obs, infos = par.reset(options={"state": s, "timestep": 1})
    np.testing.assert_array_equal(par.state(), s)
    assert infos["agent_0"]["projection"]["distance"] == 0.0
    smac = iie_envs.make_smac("predator_prey", seed=0)
    smac.reset()
    smac.reset_to(s, 1)
    np.testing.assert_array_equal(smac.get_state(), s)


def test_projection_snaps_noisy_states():
    env = iie_envs.make_raw("combat", map="3m", seed=0)
    env.reset()
    noisy = env.state() + np.random.default_rng(0).normal(0, 0.05, env.spec.state_dim)
    report = env.reset_to(noisy, 0)
    assert report["distance"] > 0
    low, high = env.spec.state_bounds()
    assert np.all(env.state() >= low) and np.all(env.state() <= high)


def test_out_of_layout_states_raise_with_the_rust_message():
    env = iie_envs.make_raw("combat", map="3m", seed=0)
    env.reset()
    with pytest.raises(ValueError, match="state vector has length 3, the layout needs 48"):
        env.reset_to(np.zeros(3), 0)
    bad = env.state().copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match="is NaN"):
        env.reset_to(bad, 0)
    with pytest.raises(ValueError, match="episode_limit"):
        env.reset_to(env.state(), 10_000)


def test_layout_is_exposed_with_names_and_ranges():
    spec = iie_envs.make_raw("combat", map="3m").spec
    names = [g.name for g in spec.state_layout]
    assert len(names) == len(set(names))
    ranges = spec.layout_ranges()
    assert sum(len(r) for r in ranges.values()) == spec.state_dim == 48
    first = spec.state_layout[0]
    assert first.start == 0 and first.kind in {"continuous", "discrete", "binary", "one_hot"}

"""The book's examples run (short versions)."""

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_random_policy():
    m = load("random_policy")
    assert isinstance(m.pettingzoo_episode(), float)
    assert "battle_won" in m.smac_episode()
    assert m.vec_env_steps(n_envs=4, steps=100) > 0


def test_iql_loop():
    # The default setup installs torch's libraries for tch only; `import torch` needs the full
    # wheel (IIE_TORCH=cuda ./scripts/setup.sh), so without it this test skips.
    pytest.importorskip("torch", exc_type=ImportError)
    value = load("iql_vecenv").train(steps=120, n_envs=4)
    assert value == value  # finite mean return (not NaN)


def test_epymarl_registration():
    m = load("epymarl_register")
    for name in ("iie", "iie_pymarl"):
        stats = m.run_episode(name, {"kind": "combat", "map": "3m"})
        assert stats["battles_game"] == 1

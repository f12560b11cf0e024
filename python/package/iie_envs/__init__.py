"""Every built-in IIE env from Python.

    import iie_envs
    env = iie_envs.make("combat", map="3m", reward="sparse", seed=0)      # PettingZoo ParallelEnv
    smac = iie_envs.make_smac("combat", map="3m", seed=0)                 # pymarl / epymarl API
    vec = iie_envs.VecEnv("combat", n_envs=64, seed=0, map="3m")         # N envs per call
    raw = iie_envs.make_raw("combat", map="3m", seed=0)                   # the fast core

Kinds: combat, particles, mujoco, predator_prey. The kwargs are the kind's `[env]` table of a
recipe (see the book); a misspelt key is an error naming it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _native
from ._native import kinds
from .spec import FeatureGroup, Spec, config_json


class Env(_native.Env):
    """One env: the fast method set the other faces build on.

    `reset(seed=None)`, `step(actions) -> (reward, terminated, truncated, won)`, `obs()`,
    `state()`, `avail_actions()`, `sample_actions()`, `metrics()`,
    `timestep()`, `render_svg()`, `reset_to(state, timestep)`; `spec` holds sizes and layout.
    """

    def __new__(cls, kind: str, seed: int = 0, **config: Any):
        self = super().__new__(cls, kind, config_json(config), int(seed))
        self.kind = kind
        self.config = dict(config)
        self.spec = Spec.from_json(self.spec_json())
        return self

    def __init__(self, kind: str, seed: int = 0, **config: Any):
        pass

    def reset_to(self, state, timestep: int = 0) -> dict:
        """Puts the env into `state` (projected onto the layout first) at `timestep`; returns
        what the projection changed and the env's tolerance."""
        return super().reset_to(np.ascontiguousarray(state, dtype=np.float32), int(timestep))

    def __repr__(self) -> str:
        return f"iie_envs.Env({self.spec.name})"


def make_raw(kind: str, *, seed: int = 0, **config: Any) -> Env:
    """The core `Env` (fastest from a Python loop)."""
    return Env(kind, seed, **config)


def make(kind: str, *, seed: int = 0, render_mode: str | None = None, **config: Any):
    """A PettingZoo `ParallelEnv` of `kind` configured by `config`."""
    from .parallel import ParallelEnv

    return ParallelEnv(kind, seed=seed, render_mode=render_mode, **config)


def make_smac(kind: str, *, seed: int = 0, **config: Any):
    """A SMAC-style env (the API pymarl / epymarl runners call)."""
    from .smac import SmacEnv

    return SmacEnv(kind, seed=seed, **config)


from .parallel import ParallelEnv  # noqa: E402
from .smac import SmacEnv, epymarl_env  # noqa: E402
from .vector import VecEnv  # noqa: E402

__all__ = [
    "Env",
    "FeatureGroup",
    "ParallelEnv",
    "SmacEnv",
    "Spec",
    "VecEnv",
    "epymarl_env",
    "kinds",
    "make",
    "make_raw",
    "make_smac",
]

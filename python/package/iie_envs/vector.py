"""`VecEnv`: N envs stepped in Rust, in parallel, on numpy arrays."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from . import _native
from .spec import Spec, as_actions, config_json


class VecEnv(_native.VecEnv):
    """`VecEnv(kind, n_envs=8, seed=0, seeds=None, num_threads=0, **config)`.

    Env `i` is seeded `seeds[i]` (default `seed + i`) and plays exactly what
    `iie_envs.Env(kind, seeds[i], **config)` plays, whatever the thread count.

    - `reset(seeds=None) -> (obs, state, avail)`: `(N, n_agents, obs_dim)` float32,
      `(N, state_dim)` float32, `(N, n_agents, n_actions)` int8.
    - `step(actions) -> (obs, state, avail, reward, terminated, truncated, info)` with actions
      `(N, n_agents)` ints. Finished envs are reset in the same call; `info["next_obs"]`,
      `["next_state"]`, `["next_avail_actions"]` hold the views before that reset (use them
      for bootstrapping), with `won`, `episode_return`, `episode_length`.
    - `sample_actions()`: random available actions from each env's own RNG.
    - `reset_to(i, state, timestep)`: env `i` into a state.

    Steps release the GIL and run on `num_threads` threads: the calling one and
    `num_threads - 1` helpers (`num_threads=0`: one per core).
    """

    def __new__(
        cls,
        kind: str,
        n_envs: int = 8,
        seed: int = 0,
        seeds: Sequence[int] | None = None,
        num_threads: int = 0,
        **config: Any,
    ):
        if seeds is None:
            seeds = [int(seed) + i for i in range(int(n_envs))]
        seeds = [int(s) for s in seeds]
        self = super().__new__(cls, kind, config_json(config), seeds, int(num_threads))
        self.kind = kind
        self.config = dict(config)
        self.seeds = seeds
        self.n_envs = len(seeds)
        self.spec = Spec.from_json(self.spec_json())
        return self

    def __init__(self, *args: Any, **kwargs: Any):
        pass

    def step(self, actions):
        return super().step(as_actions(actions))

    def reset_to(self, index: int, state, timestep: int = 0) -> dict:
        return super().reset_to(int(index), np.asarray(state, dtype=np.float32), int(timestep))

    def __repr__(self) -> str:
        return f"iie_envs.VecEnv({self.spec.name}, n_envs={self.n_envs})"

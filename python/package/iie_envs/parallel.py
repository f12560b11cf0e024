"""The PettingZoo face: `ParallelEnv` with action masks in the observation dict."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv as _PzParallelEnv

from . import Env


class ParallelEnv(_PzParallelEnv):
    """A PettingZoo parallel env over one Rust env.

    Observations are `{"observation": float32 (obs_dim,), "action_mask": int8 (n_actions,)}`
    (PettingZoo's action-masking convention); every agent gets the team reward. Agents that
    die stay in `agents` until the episode ends, with only the no-op available, as in SMAC.
    `reset(options={"state": s, "timestep": t})` is `reset_to`. `render()` returns the SVG.
    """

    def __init__(self, kind: str, *, seed: int = 0, render_mode: str | None = None, **config: Any):
        self.raw = Env(kind, seed, **config)
        spec = self.raw.spec
        self.spec = spec
        self.render_mode = render_mode
        self.metadata = {
            "name": f"iie_{kind}",
            "render_modes": ["svg"],
            "is_parallelizable": True,
        }
        self.possible_agents = [f"agent_{i}" for i in range(spec.n_agents)]
        self.agents: list[str] = []
        low, high = spec.state_bounds()
        self.state_space = spaces.Box(low, high, dtype=np.float32)
        self._obs_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, (spec.obs_dim,), np.float32),
                "action_mask": spaces.Box(0, 1, (spec.n_actions,), np.int8),
            }
        )
        self.observation_spaces = {a: self._obs_space for a in self.possible_agents}
        self.action_spaces = {a: spaces.Discrete(spec.n_actions) for a in self.possible_agents}

    # The dicts hold one space object per agent, so every call returns the same object (as
    # PettingZoo's API test requires) without an lru_cache keeping envs alive.
    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    @property
    def state_layout(self):
        return self.spec.state_layout

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        obs, mask = self.raw.obs(), self.raw.avail_actions()
        return {
            a: {"observation": obs[i], "action_mask": mask[i]}
            for i, a in enumerate(self.possible_agents)
        }

    def reset(self, seed: int | None = None, options: dict | None = None):
        if options and "state" in options:
            report = self.reset_to(options["state"], options.get("timestep", 0))
            infos = {a: {"projection": report} for a in self.possible_agents}
        else:
            self.raw.reset(seed)
            infos = {a: {} for a in self.possible_agents}
        self.agents = list(self.possible_agents)
        return self._observations(), infos

    def reset_to(self, state, timestep: int = 0) -> dict:
        """Puts the env into `state` (projected onto the layout) at `timestep`."""
        report = self.raw.reset_to(np.asarray(state, dtype=np.float32), int(timestep))
        self.agents = list(self.possible_agents)
        return report

    def step(self, actions: dict[str, Any]):
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {missing}; every agent in env.agents needs one")
        noop = self.spec.noop_action or 0
        # After the episode, `agents` is empty and the Rust env says so.
        joint = [int(actions.get(a, noop)) for a in self.possible_agents]
        reward, terminated, truncated, won = self.raw.step(joint)
        done = terminated or truncated
        info = {"won": won, **self.raw.metrics()}
        agents = self.agents
        rewards = {a: float(reward) for a in agents}
        terms = {a: terminated for a in agents}
        truncs = {a: truncated and not terminated for a in agents}
        infos = {a: dict(info) for a in agents}
        obs = {a: o for a, o in self._observations().items() if a in agents}
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        return self.raw.state()

    def render(self) -> str | None:
        return self.raw.render_svg()

    def close(self) -> None:
        pass

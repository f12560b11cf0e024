"""The SMAC-style face: the methods pymarl and epymarl runners call."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import Env
from .spec import as_actions

# epymarl adds these to every env's env_args; the team reward here is already common.
_EPYMARL_ARGS = ("common_reward", "reward_scalarisation")


def epymarl_env(**kwargs: Any) -> "SmacEnv":
    """What EPyMARL's env REGISTRY holds: `REGISTRY["iie"] = iie_envs.epymarl_env`."""
    kwargs.setdefault("step_api", "epymarl")
    return SmacEnv(**kwargs)


class SmacEnv:
    """`SmacEnv(kind, seed=0, step_api="pymarl", **config)`.

    `step_api="pymarl"` (SMAC's own): `reset() -> (obs, state)`,
    `step(actions) -> (reward, terminated, info)`, with `terminated` also true at the step
    limit and `info["episode_limit"]` saying which. `step_api="epymarl"` (EPyMARL's current
    `MultiAgentEnv`): `reset(seed=None, options=None) -> (obs, info)`,
    `step(actions) -> (obs, reward, terminated, truncated, info)`.
    """

    def __init__(self, kind: str = "combat", seed: int = 0, step_api: str = "pymarl", **config: Any):
        if step_api not in ("pymarl", "epymarl"):
            raise ValueError(f"step_api must be 'pymarl' or 'epymarl', got {step_api!r}")
        if not config.get("common_reward", True):
            raise ValueError("iie envs give one team reward: set common_reward=True")
        for key in _EPYMARL_ARGS:
            config.pop(key, None)
        self.raw = Env(kind, seed, **config)
        self.spec = self.raw.spec
        self.step_api = step_api
        self.n_agents = self.spec.n_agents
        self.n_actions = self.spec.n_actions
        self.episode_limit = self.spec.episode_limit
        self._seed = int(seed)
        self.battles_won = 0
        self.battles_game = 0
        self.timeouts = 0

    def reset(self, seed: int | None = None, options: dict | None = None):
        if options and "state" in options:
            self.reset_to(options["state"], options.get("timestep", 0))
        else:
            self.raw.reset(seed)
        if self.step_api == "epymarl":
            return self.get_obs(), {}
        return self.get_obs(), self.get_state()

    def reset_to(self, state, timestep: int = 0) -> dict:
        return self.raw.reset_to(np.asarray(state, dtype=np.float32), int(timestep))

    def step(self, actions):
        joint = as_actions(actions).reshape(-1)
        reward, terminated, truncated, won = self.raw.step(joint)
        info = {"battle_won": won, **self.raw.metrics()}
        if terminated or truncated:
            self.battles_game += 1
            self.battles_won += int(won)
            self.timeouts += int(truncated and not terminated)
        # Runners mark a step terminal with `terminated != info["episode_limit"]`, so the flag
        # is set in both APIs: a step-limit ending still bootstraps.
        info["episode_limit"] = truncated and not terminated
        if self.step_api == "epymarl":
            return self.get_obs(), float(reward), terminated, info["episode_limit"], info
        return float(reward), terminated or truncated, info

    def get_obs(self) -> list[np.ndarray]:
        return list(self.raw.obs())

    def get_obs_agent(self, agent_id: int) -> np.ndarray:
        return self.raw.obs()[agent_id]

    def get_obs_size(self) -> int:
        return self.spec.obs_dim

    def get_state(self) -> np.ndarray:
        return self.raw.state()

    def get_state_size(self) -> int:
        return self.spec.state_dim

    def get_avail_actions(self) -> list[list[int]]:
        return self.raw.avail_actions().tolist()

    def get_avail_agent_actions(self, agent_id: int) -> list[int]:
        return self.raw.avail_actions()[agent_id].tolist()

    def get_total_actions(self) -> int:
        return self.spec.n_actions

    def get_env_info(self) -> dict:
        return {
            "state_shape": self.spec.state_dim,
            "obs_shape": self.spec.obs_dim,
            "n_actions": self.spec.n_actions,
            "n_agents": self.spec.n_agents,
            "episode_limit": self.spec.episode_limit,
        }

    def get_stats(self) -> dict:
        games = max(self.battles_game, 1)
        return {
            "battles_won": self.battles_won,
            "battles_game": self.battles_game,
            "timeouts": self.timeouts,
            "win_rate": self.battles_won / games,
        }

    def get_state_layout(self):
        return self.spec.state_layout

    def render(self, mode: str | None = None) -> str | None:
        return self.raw.render_svg()

    def seed(self, seed: int | None = None) -> int:
        if seed is not None:
            self._seed = int(seed)
            self.raw.reset(self._seed)
        return self._seed

    def save_replay(self) -> None:
        pass

    def close(self) -> None:
        pass

"""Env sizes and the global state's layout, read from the Rust `EnvSpec`."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np


def config_json(config: dict[str, Any]) -> str:
    """Turns make()'s kwargs into the JSON the adapter's config parses (so a misspelt key gets
    that config's own "unknown field" error)."""

    def plain(value: Any) -> Any:
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, os.PathLike):
            return os.fspath(value)
        raise TypeError(f"config value {value!r} of type {type(value).__name__} is not JSON-like")

    return json.dumps(config, default=plain, allow_nan=False)


def as_actions(actions: Any) -> np.ndarray:
    """Actions as a contiguous int64 array; floats are refused rather than truncated."""
    if hasattr(actions, "detach"):  # a torch tensor, possibly on a GPU (pymarl's runners)
        actions = actions.detach().cpu().numpy()
    array = np.asarray(actions)
    if array.dtype.kind not in "iub":
        raise ValueError(f"actions must be integers, got dtype {array.dtype}")
    return np.ascontiguousarray(array, dtype=np.int64)


@dataclass(frozen=True)
class FeatureGroup:
    """A named run of state features, e.g. `ally[0].health` at `start:start+len`."""

    name: str
    start: int
    len: int
    kind: str
    low: float
    high: float
    params: dict[str, Any]

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.len)


@dataclass(frozen=True)
class Spec:
    name: str
    n_agents: int
    obs_dim: int
    state_dim: int
    n_actions: int
    episode_limit: int
    noop_action: int | None
    return_bounds: tuple[float, float]
    state_layout: tuple[FeatureGroup, ...]

    @classmethod
    def from_json(cls, text: str) -> Spec:
        raw = json.loads(text)
        groups = []
        for g in raw["state_layout"]["groups"]:
            kind = dict(g["kind"])
            name = kind.pop("type")
            # Binary and one-hot features live in [0, 1]; the others carry their bounds.
            low, high = kind.get("low", 0.0), kind.get("high", 1.0)
            groups.append(FeatureGroup(g["name"], g["start"], g["len"], name, low, high, kind))
        return cls(
            name=raw["name"],
            n_agents=raw["n_agents"],
            obs_dim=raw["obs_dim"],
            state_dim=raw["state_dim"],
            n_actions=raw["n_actions"],
            episode_limit=raw["episode_limit"],
            noop_action=raw["noop_action"],
            return_bounds=tuple(raw["return_bounds"]),
            state_layout=tuple(groups),
        )

    def layout_ranges(self) -> dict[str, range]:
        """Group name -> the state indices it covers."""
        return {g.name: range(g.start, g.start + g.len) for g in self.state_layout}

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-feature lower and upper bounds, `(state_dim,)` float32 each."""
        low = np.empty(self.state_dim, dtype=np.float32)
        high = np.empty(self.state_dim, dtype=np.float32)
        for g in self.state_layout:
            low[g.slice] = g.low
            high[g.slice] = g.high
        return low, high

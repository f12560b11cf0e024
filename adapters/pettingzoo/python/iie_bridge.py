"""The env as the Rust side sees it: a fixed agent order, padded numpy views, an optional
reset_to hook. It is itself a PettingZoo ParallelEnv, so `parallel_api_test` can check exactly
the layer the worker drives."""

from __future__ import annotations

from operator import itemgetter

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

# Infinite space bounds become this in the layout (JSON has no infinity).
BIG = float(np.finfo(np.float32).max)


class BridgeError(Exception):
    """The env cannot be bridged (unsupported spaces, missing episode limit)."""


def _obs_kind(agent, space):
    """(flat size, one-hot start or None, has action_mask, is a 1-D Box) of an observation
    space."""
    mask = False
    if isinstance(space, spaces.Dict):
        if "observation" not in space.spaces:
            raise BridgeError(
                f"agent {agent}: a Dict observation space needs an 'observation' key "
                f"(and optionally 'action_mask'); got keys {list(space.spaces)}"
            )
        mask = "action_mask" in space.spaces
        space = space.spaces["observation"]
    if isinstance(space, spaces.Box):
        return int(np.prod(space.shape)), None, mask, len(space.shape) == 1
    if isinstance(space, spaces.Discrete):
        return int(space.n), int(space.start), mask, False
    raise BridgeError(
        f"agent {agent}: observation space {space} is not supported "
        "(supported: Box, Discrete, Dict with 'observation' and 'action_mask')"
    )


def _action_kind(agent, space):
    if isinstance(space, spaces.Discrete):
        return int(space.n), int(space.start)
    raise BridgeError(
        f"agent {agent}: action space {space} is not supported; only Discrete actions are "
        "(for MPE2 pass continuous_actions = false)"
    )


def _finite(x):
    return float(np.clip(x, -BIG, BIG))


class Bridge(ParallelEnv):
    """Wraps a parallel env; after every reset/step the arrays `obs`, `state`, `avail`, `alive`
    hold the padded view (dead agents: zero obs, only action 0 available)."""

    metadata = {"name": "iie_bridge"}

    def __init__(self, env, hook=None, episode_limit=None):
        self.env = env
        self.hook = hook
        self.possible_agents = list(env.possible_agents)
        self.agents = []
        self.metadata = dict(getattr(env, "metadata", {}) or {})
        self.render_mode = getattr(env, "render_mode", None)
        self.index = {a: i for i, a in enumerate(self.possible_agents)}
        self.obs_kinds = [
            _obs_kind(a, env.observation_space(a)) for a in self.possible_agents
        ]
        self.act_kinds = [
            _action_kind(a, env.action_space(a)) for a in self.possible_agents
        ]
        n = len(self.possible_agents)
        self.n_agents = n
        self.obs_dim = max(k[0] for k in self.obs_kinds)
        self.n_actions = max(k[0] for k in self.act_kinds)
        self.episode_limit = episode_limit or getattr(env.unwrapped, "max_cycles", None)
        if not self.episode_limit:
            raise BridgeError(
                "the env has no `max_cycles`; set `episode_limit` in the [env] table"
            )
        # rows that need no conversion: 1-D Box of the padded width, no action mask
        self.plain = [
            flat and not has_mask and size == self.obs_dim
            for size, _, has_mask, flat in self.obs_kinds
        ]
        self.full_masks = [
            np.arange(self.n_actions) < n_i for n_i, _ in self.act_kinds
        ]
        self.full_avail = np.array(self.full_masks, np.uint8).reshape(n, self.n_actions)
        # The per-step fast path (see `_refresh`) applies when every row is plain and actions
        # need no offset.
        self.all_plain = all(self.plain)
        self.zero_starts = all(start == 0 for _, start in self.act_kinds)
        # the rows in agent order, as a tuple
        pick = itemgetter(*self.possible_agents)
        self.take_rows = pick if n > 1 else (lambda obs: (pick(obs),))
        # True while `avail` holds `full_avail` and `alive` is all ones, so the fast path
        # need not rewrite them.
        self.views_full = False
        self.t = 0
        self.last_obs, self.last_infos = env.reset(seed=0)
        self.agents = list(env.agents)
        self.state_source, self.layout = self._state_layout()
        state_dim = sum(g["len"] for g in self.layout)
        self.use_buffers(
            np.zeros(n * self.obs_dim + state_dim, np.float32),
            np.zeros(n, np.uint8),
            np.zeros(n * self.n_actions, np.uint8),
        )
        self._refresh(self.last_obs, self.last_infos)

    def use_buffers(self, rows_and_state, alive, avail):
        """Keeps the views in the given flat arrays (the worker passes its reply frame): obs
        rows then the state in one float32 array, so the fast path fills both with one copy.
        The current contents are carried over."""
        n, width = self.n_agents, self.obs_dim
        obs = rows_and_state[: n * width].reshape(n, width)
        state = rows_and_state[n * width :]
        avail = avail.reshape(n, self.n_actions)
        if hasattr(self, "obs"):
            obs[...], state[...], alive[...], avail[...] = (
                self.obs, self.state_buf, self.alive, self.avail
            )
        self.obs, self.state_buf, self.alive, self.avail = obs, state, alive, avail
        self.obs_flat = rows_and_state[: n * width]
        # With a hook, rows and the hook's physical fields are one contiguous run.
        self.hook_fields = None
        if self.state_source == "hook" and getattr(self.hook, "fields_len", 0) > 0:
            self.hook_fields = self.hook.fields
            self.rows_and_fields = rows_and_state[: n * width + self.hook.fields_len]
            # goal one-hots after the fields, if the scenario has goals
            tail = state[self.hook.fields_len :]
            self.state_tail = tail if tail.size else None

    # -- spaces and layout -------------------------------------------------------------

    def observation_space(self, agent):
        return self.env.observation_space(agent)

    def action_space(self, agent):
        return self.env.action_space(agent)

    def _state_layout(self):
        if self.hook is not None:
            return "hook", self.hook.layout()
        try:
            probe = np.asarray(self.env.state(), dtype=np.float32).ravel()
        except (NotImplementedError, AttributeError):
            probe = None
        if probe is not None:
            space = getattr(self.env, "state_space", None)
            low, high = -BIG, BIG
            if isinstance(space, spaces.Box):
                low, high = _finite(np.min(space.low)), _finite(np.max(space.high))
            kind = {"type": "continuous", "low": low, "high": high}
            return "state", [{"name": "state", "len": int(probe.size), "kind": kind}]
        groups = []
        for a, (size, onehot, _, _) in zip(self.possible_agents, self.obs_kinds):
            space = self.env.observation_space(a)
            if isinstance(space, spaces.Dict):
                space = space.spaces["observation"]
            if onehot is None:
                kind = {
                    "type": "continuous",
                    "low": _finite(np.min(space.low)),
                    "high": _finite(np.max(space.high)),
                }
            else:
                kind = {"type": "one_hot", "allow_none": True}
            groups.append({"name": f"obs[{a}]", "len": self.obs_dim, "kind": kind})
            if onehot is not None or size != self.obs_dim:
                # padded rows: one group per agent row keeps the layout honest
                kind_pad = {"type": "continuous", "low": 0.0, "high": 0.0}
                groups[-1]["len"] = size
                if size < self.obs_dim:
                    groups.append(
                        {"name": f"obs[{a}].pad", "len": self.obs_dim - size, "kind": kind_pad}
                    )
        return "obs", groups

    # -- views -------------------------------------------------------------------------

    def _refresh(self, obs, infos):
        live = self.env.agents
        everyone = len(live) == self.n_agents
        # no info carries anything (masks, won flags): `step_indices` reads this too
        self.infos_empty = not any(infos.values())
        if everyone and self.all_plain and self.infos_empty:
            # The common step: everyone is here, rows are full-width Boxes and no info carries
            # a mask, so only the obs rows (and the state) change.
            try:
                rows = self.take_rows(obs)
            except KeyError:
                rows = None  # an agent without an observation: the general path pads it
            if rows is not None:
                if self.hook_fields is not None:
                    np.concatenate(rows + self.hook_fields(), out=self.rows_and_fields)
                    if self.state_tail is not None:
                        self.hook.get_tail(self.state_tail)
                else:
                    np.concatenate(rows, out=self.obs_flat)
                    self._refresh_state()
                if not self.views_full:
                    self.avail[...] = self.full_avail
                    self.alive[...] = 1
                    self.views_full = True
                return
        self._refresh_rows(obs, infos)
        self._refresh_state()

    def _refresh_rows(self, obs, infos):
        """The general path: padding, Dict observations, one-hot rows, masks from obs or infos."""
        live = self.env.agents
        everyone = len(live) == self.n_agents
        self.views_full = False
        for i, a in enumerate(self.possible_agents):
            row, mask = self.obs[i], self.avail[i]
            if not (everyone or a in live) or a not in obs:
                row[:] = 0.0
                mask[:] = 0
                mask[0] = 1
                self.alive[i] = 0
                continue
            self.alive[i] = 1
            o = obs[a]
            m = None
            if self.plain[i]:
                # the common case: a full-width Box observation, no mask in it
                row[:] = o
            else:
                size, onehot, has_mask, _ = self.obs_kinds[i]
                if has_mask:
                    m = o["action_mask"]
                if isinstance(o, dict):
                    o = o["observation"]
                if onehot is None:
                    flat = np.asarray(o, dtype=np.float32).ravel()
                    row[: flat.size] = flat
                    row[flat.size :] = 0.0
                else:
                    row[:] = 0.0
                    row[int(o) - onehot] = 1.0
            if m is None:
                info = infos.get(a)
                if info and isinstance(info, dict):
                    m = info.get("action_mask")
            if m is None:
                mask[:] = self.full_masks[i]
            else:
                n_i = self.act_kinds[i][0]
                mask[:n_i] = np.asarray(m).ravel()[:n_i] != 0
                mask[n_i:] = 0

    def _refresh_state(self):
        if self.state_source == "hook":
            self.hook.get_state(self.state_buf)
        elif self.state_source == "state":
            self.state_buf[:] = np.asarray(self.env.state(), dtype=np.float32).ravel()
        else:
            self.state_buf[:] = self.obs.ravel()

    # -- the parallel API --------------------------------------------------------------

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        self.t = 0
        self._refresh(obs, infos)
        return obs, infos

    def step(self, actions):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        self.agents = list(self.env.agents)
        self.t += 1
        self.last_rewards, self.last_terms, self.last_infos = rewards, terms, infos
        self._refresh(obs, infos)
        return obs, rewards, terms, truncs, infos

    def state(self):
        return self.state_buf.copy()

    def close(self):
        self.env.close()

    # -- what the worker needs ---------------------------------------------------------

    def step_indices(self, action_ids):
        """Steps with one action index per possible agent; dead agents' entries are ignored.
        Returns (team reward, terminated, truncated, won)."""
        env = self.env
        live = env.agents
        if self.zero_starts and len(live) == self.n_agents:
            actions = dict(zip(self.possible_agents, action_ids))
        else:
            index, kinds = self.index, self.act_kinds
            actions = {a: action_ids[index[a]] + kinds[index[a]][1] for a in live}
        _, rewards, terms, truncs, infos = self.step(actions)
        reward = float(sum(rewards.values()))
        won = False
        if not self.infos_empty:
            for v in infos.values():
                if v and (v.get("won") or v.get("battle_won")):
                    won = True
        if env.agents:
            return reward, False, False, won
        terminated = any(terms.values())
        return reward, terminated, not terminated, won

    def reset_to(self, values, timestep, seed):
        if self.hook is None:
            raise BridgeError("this env has no reset_to hook")
        self.env.reset(seed=seed)
        self.hook.set_state(np.asarray(values, dtype=np.float64), timestep)
        self.agents = list(self.env.agents)
        self.t = timestep
        raw = self.env.unwrapped
        obs = {a: raw.observe(a) for a in self.env.agents}
        infos = {a: {} for a in self.env.agents}
        self._refresh(obs, infos)
        return obs, infos

    def spec(self, name):
        return {
            "name": name,
            "agents": self.possible_agents,
            "n_agents": self.n_agents,
            "obs_dim": self.obs_dim,
            "n_actions": self.n_actions,
            "state_dim": int(self.state_buf.size),
            "episode_limit": int(self.episode_limit),
            "layout": self.layout,
            "reset_to": None if self.hook is None else self.hook.support(),
            "return_bounds": None if self.hook is None else self.hook.return_bounds(),
        }

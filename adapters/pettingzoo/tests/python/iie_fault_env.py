"""A tiny parallel env that misbehaves on request, for the adapter's fault-injection tests.

`parallel_env(fault=..., at_step=k)`: on step k (1-based) it does the fault; `fault="init"`
raises in the constructor. Agents may also leave early (`leave_at`) to test padding, and
agent_1 exposes an action mask in a Dict observation."""

import os
import signal
import sys
import time

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv


class FaultEnv(ParallelEnv):
    metadata = {"name": "iie_fault_env"}

    def __init__(self, fault="none", at_step=2, leave_at=0, max_cycles=6, info_mask=False):
        if fault == "init":
            raise RuntimeError("constructor refused: fault=init")
        if fault == "init_hang":
            time.sleep(3600)
        self.fault, self.at_step, self.leave_at = fault, at_step, leave_at
        self.info_mask = info_mask
        self.max_cycles = max_cycles
        self.possible_agents = ["agent_0", "agent_1"]
        self._obs = {
            "agent_0": spaces.Box(-1.0, 1.0, (2,), np.float32),
            "agent_1": spaces.Dict(
                {
                    "observation": spaces.Box(-1.0, 1.0, (3,), np.float32),
                    "action_mask": spaces.Box(0, 1, (4,), np.int8),
                }
            ),
        }
        self._act = {"agent_0": spaces.Discrete(3), "agent_1": spaces.Discrete(4)}
        self.t = 0

    def observation_space(self, agent):
        return self._obs[agent]

    def action_space(self, agent):
        return self._act[agent]

    def _observe(self, agent):
        if agent == "agent_0":
            return np.array([self.t / 10, -0.5], np.float32)
        mask = np.array([1, 0, 1, self.t % 2], np.int8)  # action 1 never, 3 on odd steps
        return {"observation": np.full(3, self.t / 10, np.float32), "action_mask": mask}

    def reset(self, seed=None, options=None):
        self.t = 0
        self.agents = list(self.possible_agents)
        return {a: self._observe(a) for a in self.agents}, self._infos()

    def step(self, actions):
        self.t += 1
        if self.t == self.at_step:
            self._misbehave()
        for a, act in actions.items():
            assert a in self.agents, f"action for departed agent {a}"
            if a == "agent_1":
                assert self._observe_mask_before(act), f"masked action {act} for agent_1"
        rewards = {a: float(actions.get(a, 0)) for a in self.agents}
        trunc = self.t >= self.max_cycles
        terms = {a: False for a in self.agents}
        truncs = {a: trunc for a in self.agents}
        if self.leave_at and self.t == self.leave_at and "agent_0" in self.agents:
            terms["agent_0"] = True
        obs = {a: self._observe(a) for a in self.agents}
        infos = self._infos()
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def _infos(self):
        # PettingZoo's other mask convention: infos[agent]["action_mask"] (agent_0: no action 1)
        infos = {a: {} for a in self.agents}
        if self.info_mask and "agent_0" in infos:
            infos["agent_0"]["action_mask"] = np.array([1, 0, 1], np.int8)
        return infos

    def _observe_mask_before(self, act):
        mask = [1, 0, 1, (self.t - 1) % 2]
        return bool(mask[act])

    def _misbehave(self):
        f = self.fault
        if f == "raise":
            raise ValueError("injected failure at step %d" % self.t)
        if f == "exit":
            os._exit(3)
        if f == "crash":
            os.kill(os.getpid(), signal.SIGSEGV)
        if f == "hang":
            time.sleep(3600)
        if f == "slow":
            time.sleep(0.2)  # then the step goes on as usual
        if f == "garbage":
            import __main__

            os.write(__main__.PROTOCOL_FD, b"Traceback? no: garbage on the channel\n")
            time.sleep(3600)
        if f in ("wrong_size", "partial"):
            import struct

            import __main__

            # a complete O frame with an 8-byte body, or its first 3 body bytes then silence
            frame = struct.pack("<IB", 9, ord("O")) + bytes(8)
            os.write(__main__.PROTOCOL_FD, frame if f == "wrong_size" else frame[:8])
            time.sleep(3600)
        if f == "print":
            print("a stray print must not corrupt the protocol")
            sys.stdout.flush()


def parallel_env(**kwargs):
    return FaultEnv(**kwargs)

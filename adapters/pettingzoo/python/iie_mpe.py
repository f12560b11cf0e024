"""reset_to for MPE2 scenarios: read and write the world's physical state (positions,
velocities, communication) plus each scenario's goal assignment.

The state vector is canonical (no redundancy), so a plain clamp-and-snap projection onto the
layout yields a state this hook can set. Only scenarios whose round trip was verified (see
`selftest` in the worker) are listed; any other env reports reset_to as unsupported."""

from __future__ import annotations

import sys

import numpy as np


def _landmark_index(world, entity):
    for j, lm in enumerate(world.landmarks):
        if lm is entity:
            return j
    raise ValueError(f"goal {getattr(entity, 'name', entity)} is not a landmark")


# Goal slots per scenario: (read goals as landmark indices, write them and the colors that
# reset_world derives from them). Colors are re-applied because observations show them.
def _speaker_listener_get(world):
    return [_landmark_index(world, world.agents[0].goal_b)]


def _speaker_listener_set(world, goals):
    speaker = world.agents[0]
    speaker.goal_b = world.landmarks[goals[0]]
    for agent in world.agents:
        agent.color = np.array([0.25, 0.25, 0.25])
    speaker.goal_a.color = speaker.goal_b.color + np.array([0.45, 0.45, 0.45])


def _reference_get(world):
    return [_landmark_index(world, a.goal_b) for a in world.agents[:2]]


def _reference_set(world, goals):
    for agent, g in zip(world.agents[:2], goals):
        agent.goal_b = world.landmarks[g]
    for agent in world.agents:
        agent.color = np.array([0.25, 0.25, 0.25])
    world.agents[0].goal_a.color = world.agents[0].goal_b.color
    world.agents[1].goal_a.color = world.agents[1].goal_b.color


def _push_get(world):
    return [_landmark_index(world, world.agents[0].goal_a)]


def _push_set(world, goals):
    goal = world.landmarks[goals[0]]
    for agent in world.agents:
        agent.goal_a = goal
        agent.color = np.array([0.25, 0.25, 0.25])
        if agent.adversary:
            agent.color = np.array([0.75, 0.25, 0.25])
        else:
            agent.color[goal.index + 1] += 0.5


def _adversary_get(world):
    return [_landmark_index(world, world.agents[0].goal_a)]


def _adversary_set(world, goals):
    goal = world.landmarks[goals[0]]
    for lm in world.landmarks:
        lm.color = np.array([0.15, 0.15, 0.15])
    goal.color = np.array([0.15, 0.65, 0.15])
    for agent in world.agents:
        agent.goal_a = goal


# scenario module -> (goal slot names, getter, setter); None: the physics is the whole state.
SCENARIOS = {
    "mpe2.simple.simple": None,
    "mpe2.simple_spread.simple_spread": None,
    "mpe2.simple_tag.simple_tag": None,
    "mpe2.simple_speaker_listener.simple_speaker_listener": (
        ["goal[listener]"],
        _speaker_listener_get,
        _speaker_listener_set,
    ),
    "mpe2.simple_reference.simple_reference": (
        ["goal[agent_0]", "goal[agent_1]"],
        _reference_get,
        _reference_set,
    ),
    "mpe2.simple_push.simple_push": (["goal"], _push_get, _push_set),
    "mpe2.simple_adversary.simple_adversary": (["goal"], _adversary_get, _adversary_set),
}


def make_hook(env):
    """The MPE hook for `env`, or None when its scenario has no verified setter."""
    if "mpe2._mpe_utils.simple_env" not in sys.modules:
        return None
    raw = env.unwrapped
    if not isinstance(raw, sys.modules["mpe2._mpe_utils.simple_env"].SimpleEnv):
        return None
    module = type(raw.scenario).__module__
    if module not in SCENARIOS:
        return None
    if raw.continuous_actions:
        return None
    return MpeHook(raw, SCENARIOS[module])


class MpeHook:
    def __init__(self, raw, goals):
        self.raw = raw
        self.world = raw.world
        self.goals = goals
        w = self.world
        speeds = []
        for a in w.agents:
            terminal = (a.accel or 5.0) * w.dt / (a.mass * w.damping)
            speeds.append(a.max_speed if a.max_speed is not None else terminal)
        # Collisions push agents past their own top speed; 1.5x + 1 covers what was seen.
        self.vel_bound = float(np.ceil(1.5 * max(speeds) + 1.0))
        self.pos_bound = float(np.ceil(1.0 + self.vel_bound * w.dt * raw.max_cycles))
        self.slots = []  # (kind, entity, attribute, length)
        layout = []
        pos = {"type": "continuous", "low": -self.pos_bound, "high": self.pos_bound}
        vel = {"type": "continuous", "low": -self.vel_bound, "high": self.vel_bound}
        for a in w.agents:
            self._slot(layout, f"{a.name}.pos", a, "p_pos", w.dim_p, pos)
            if a.movable:
                self._slot(layout, f"{a.name}.vel", a, "p_vel", w.dim_p, vel)
            if not a.silent and w.dim_c > 0:
                comm = (
                    {"type": "continuous", "low": -self.vel_bound, "high": self.vel_bound}
                    if a.c_noise
                    else {"type": "one_hot", "allow_none": True}
                )
                self._slot(layout, f"{a.name}.comm", a, "c", w.dim_c, comm)
        for j, lm in enumerate(w.landmarks):
            bound = pos if lm.movable else {"type": "continuous", "low": -1.0, "high": 1.0}
            self._slot(layout, f"landmark[{j}].pos", lm, "p_pos", w.dim_p, bound)
            if lm.movable:
                self._slot(layout, f"landmark[{j}].vel", lm, "p_vel", w.dim_p, vel)
        self.goal_start = sum(g["len"] for g in layout)
        if goals is not None:
            for name in goals[0]:
                layout.append(
                    {
                        "name": name,
                        "len": len(w.landmarks),
                        "kind": {"type": "one_hot", "allow_none": False},
                    }
                )
        self._layout = layout
        # `fields()`: the current arrays of every slot, as a tuple, from a generated lambda
        # (no loop; this runs every step). mpe2 keeps each field in `_<name>` behind a
        # property that only asserts it is set, so the field is read directly where that
        # holds (checked here), else through the property.
        names, scope = [], {}
        for i, (entity, attr, _) in enumerate(self.slots):
            state = entity.state
            private = "_" + attr
            try:
                direct = getattr(state, private, None) is getattr(state, attr)
            except AssertionError:  # not set yet: no way to check, use the property
                direct = False
            if not direct:
                private = attr
            scope[f"s{i}"] = state
            names.append(f"s{i}.{private}")
        self.fields = eval(f"lambda: ({', '.join(names)},)", scope)  # noqa: S307 (names above)
        self.fields_len = self.goal_start

    def _slot(self, layout, name, entity, attr, length, kind):
        self.slots.append((entity, attr, length))
        layout.append({"name": name, "len": length, "kind": kind})

    def layout(self):
        return self._layout

    def support(self):
        return {"kind": "exact", "tolerance": 1e-4, "deterministic": True}

    def return_bounds(self):
        return None

    def get_state(self, out):
        k = self.fields_len
        np.concatenate(self.fields(), out=out[:k])
        self.get_tail(out[k:])

    def get_tail(self, out):
        """The goal one-hots, which follow the physical fields."""
        if self.goals is not None:
            n = len(self.world.landmarks)
            k = 0
            for g in self.goals[1](self.world):
                out[k : k + n] = 0.0
                out[k + g] = 1.0
                k += n

    def set_state(self, values, timestep):
        if values.size != self.goal_start + (
            0 if self.goals is None else len(self.goals[0]) * len(self.world.landmarks)
        ):
            raise ValueError(f"reset_to: {values.size} values do not fit this layout")
        k = 0
        for entity, attr, length in self.slots:
            setattr(entity.state, attr, values[k : k + length].copy())
            k += length
        if self.goals is not None:
            n = len(self.world.landmarks)
            picks = []
            for _ in self.goals[0]:
                picks.append(int(np.argmax(values[k : k + n])))
                k += n
            self.goals[2](self.world, picks)
        self.raw.steps = int(timestep)

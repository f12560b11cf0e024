"""Shared env list: every built-in kind, and the variants worth covering."""

import pytest

ENVS = [
    ("combat", {"map": "3m"}),
    ("combat", {"map": "2s3z", "reward": "sparse"}),
    ("particles", {"scenario": "spread"}),
    ("particles", {"scenario": "reference", "n_agents": 2}),
    ("particles", {"scenario": "speaker_listener", "n_agents": 2}),
    ("particles", {"scenario": "predator_prey"}),
    ("mujoco", {"scene": "box_push"}),
    ("mujoco", {"scene": "halfcheetah_2x3"}),
    ("predator_prey", {}),
]


def env_id(case):
    kind, config = case
    return "-".join([kind, *(str(v) for v in config.values())])


@pytest.fixture(params=ENVS, ids=[env_id(c) for c in ENVS])
def env_case(request):
    return request.param

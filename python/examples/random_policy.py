"""A random policy on each face of one env: PettingZoo, SMAC-style, and VecEnv."""

import numpy as np

import iie_envs


def pettingzoo_episode(seed: int = 0) -> float:
    env = iie_envs.make("combat", map="3m", reward="sparse", seed=seed)
    obs, infos = env.reset()
    total = 0.0
    while env.agents:
        # The mask is in each agent's observation dict, as PettingZoo's action masking says.
        actions = {
            agent: env.action_space(agent).sample(mask=obs[agent]["action_mask"])
            for agent in env.agents
        }
        obs, rewards, terminations, truncations, infos = env.step(actions)
        total += rewards.get("agent_0", 0.0)
    return total


def smac_episode(seed: int = 0) -> dict:
    env = iie_envs.make_smac("combat", map="3m", seed=seed)
    env.reset()
    rng = np.random.default_rng(seed)
    terminated, info = False, {}
    while not terminated:
        avail = env.get_avail_actions()
        actions = [rng.choice(np.flatnonzero(a)) for a in avail]
        reward, terminated, info = env.step(actions)
    return info


def vec_env_steps(n_envs: int = 16, steps: int = 100) -> int:
    vec = iie_envs.VecEnv("combat", n_envs=n_envs, seed=0, map="3m")
    vec.reset()
    episodes = 0
    for _ in range(steps):
        obs, state, avail, reward, terminated, truncated, info = vec.step(vec.sample_actions())
        episodes += int((terminated | truncated).sum())
    return episodes


if __name__ == "__main__":
    print("pettingzoo return:", pettingzoo_episode())
    print("smac final info:", smac_episode())
    print("vec env episodes finished:", vec_env_steps())

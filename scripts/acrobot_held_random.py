#!/usr/bin/env python3
"""How often a random policy reaches Acrobot-v1's goal when it holds each action for k steps.

    python scripts/acrobot_held_random.py [--episodes 40] [--seed 0] [--holds 1 2 4 8 16]

Uniform actions drawn afresh every step (k = 1) almost never swing the tip above the bar in
500 steps: the pushes cancel. Holding each draw for k steps (what `explore_hold = k` does to
TOLD-ZERO's seed phase and Gumbel noise) pumps energy in; too long a hold pushes against the
swing. Also printed: ez-greedy's durations (Dabney et al. 2021: hold a uniform action for a
zeta(2)-distributed number of steps). Prints one line per policy: the fraction of episodes
that reached the goal and their mean return. Gymnasium's env, episode seeds seed..seed+N-1.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np


def run(env: gym.Env, episodes: int, seed: int, duration) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    reached, total = 0, 0.0
    for ep in range(episodes):
        env.reset(seed=seed + ep)
        ret, left, action, done = 0.0, 0, 0, False
        while not done:
            if left == 0:
                action, left = int(rng.integers(env.action_space.n)), duration(rng)
            _, r, terminated, truncated, _ = env.step(action)
            ret += float(r)
            left -= 1
            done = terminated or truncated
        reached += terminated
        total += ret
    return reached / episodes, total / episodes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--holds", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    a = p.parse_args()
    if a.episodes < 1 or any(k < 1 for k in a.holds):
        p.error("--episodes and every --holds value must be at least 1")
    env = gym.make("Acrobot-v1")
    for k in a.holds:
        frac, mean = run(env, a.episodes, a.seed, lambda rng, k=k: k)
        print(f"hold {k:>2}: {frac:6.1%} of {a.episodes} episodes reached the goal, mean return {mean:7.1f}")
    frac, mean = run(env, a.episodes, a.seed, lambda rng: int(rng.zipf(2.0)))
    print(f"ez-greedy zeta(2) durations: {frac:6.1%} reached the goal, mean return {mean:7.1f}")


if __name__ == "__main__":
    main()

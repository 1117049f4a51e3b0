"""Oracle for rust/told-envs/tests/gym_parity.rs: runs real gymnasium on a request.

Reads one JSON request on stdin and writes one JSON answer on stdout. Every
float in the answer is sent as the bit pattern of its float64 value (an integer),
so that the Rust side sees exactly what numpy computed.

Request:
  {"spaces": [id, ...],
   "fresh":  [{"id": id, "seed": int}, ...],          # gymnasium.make(id).reset(seed=seed)
   "runs":   [{"id": id, "seed": int | null, "extra_after_end": int,
               "steps": [{"a": int | [float, ...], "s": [float, ...] (optional)}, ...]}, ...]}

A run uses one env per id, kept across runs (so a run with seed null continues
that env's generator): reset(seed=seed); then for each step: if "s" is given,
env.unwrapped.state = np.array(s, dtype=<dtype of the current state array, else float64>);
step(a). After a step that ends the episode (terminated or truncated) the env
takes extra_after_end more steps, then reset() (no seed).

Answer:
  {"versions": {...}, "spaces": {id: {...}}, "fresh": [{"obs", "state"}],
   "runs": [[{"k": "reset", "obs", "state"} | {"k": "step", "obs", "r", "term", "trunc", "state"}]]}

Exits with status 3 (and a message on stderr) when gymnasium or numpy is missing.
"""

import json
import sys
import warnings

try:
    import gymnasium as gym
    import numpy as np
except ImportError as e:  # pragma: no cover - reported by the Rust test
    print(f"gym_parity_oracle: cannot import {e.name}: {e}", file=sys.stderr)
    sys.exit(3)


def bits(x):
    """float64 bit patterns (as Python ints) of a scalar or array."""
    return np.asarray(x, dtype=np.float64).reshape(-1).view(np.uint64).tolist()


def state_of(env):
    return bits(np.asarray(env.unwrapped.state, dtype=np.float64))


def set_state(env, s):
    cur = getattr(env.unwrapped, "state", None)
    dtype = cur.dtype if isinstance(cur, np.ndarray) else np.float64
    env.unwrapped.state = np.array(s, dtype=dtype)


def action_of(env, a):
    if isinstance(a, list):
        return np.array(a, dtype=np.float32)
    return int(a)


def describe(space):
    if isinstance(space, gym.spaces.Discrete):
        return {"kind": "discrete", "n": int(space.n), "start": int(space.start)}
    return {
        "kind": "box",
        "dtype": str(space.dtype),
        "shape": list(space.shape),
        "low": bits(space.low),
        "high": bits(space.high),
    }


def main():
    req = json.load(sys.stdin)
    out = {
        "versions": {"gymnasium": gym.__version__, "numpy": np.__version__},
        "spaces": {},
        "fresh": [],
        "runs": [],
    }
    for env_id in req.get("spaces", []):
        env = gym.make(env_id)
        out["spaces"][env_id] = {
            "obs": describe(env.observation_space),
            "act": describe(env.action_space),
            "max_episode_steps": env.spec.max_episode_steps,
        }
        env.close()
    for f in req.get("fresh", []):
        env = gym.make(f["id"])
        obs, _ = env.reset(seed=f["seed"])
        out["fresh"].append({"obs": bits(obs), "state": state_of(env)})
        env.close()
    envs = {}
    for run in req.get("runs", []):
        env_id = run["id"]
        if env_id not in envs:
            envs[env_id] = gym.make(env_id)
        env = envs[env_id]
        recs = []
        obs, _ = env.reset(seed=run["seed"])
        recs.append({"k": "reset", "obs": bits(obs), "state": state_of(env)})
        extra = run.get("extra_after_end", 0)
        pending = None
        for st in run["steps"]:
            if "s" in st:
                set_state(env, st["s"])
            obs, r, term, trunc, _ = env.step(action_of(env, st["a"]))
            recs.append(
                {
                    "k": "step",
                    "obs": bits(obs),
                    "r": bits(float(r))[0],
                    "term": bool(term),
                    "trunc": bool(trunc),
                    "state": state_of(env),
                }
            )
            if pending is None and (term or trunc):
                pending = extra
            if pending is not None:
                if pending == 0:
                    obs, _ = env.reset()
                    recs.append({"k": "reset", "obs": bits(obs), "state": state_of(env)})
                    pending = None
                else:
                    pending -= 1
        out["runs"].append(recs)
    json.dump(out, sys.stdout, separators=(",", ":"))


if __name__ == "__main__":
    warnings.simplefilter("ignore")
    main()

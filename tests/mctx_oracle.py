"""Oracle for rust/told-core/tests/mcts_golden.rs: google-deepmind/mctx's searches on table models.

Reads one JSON request on stdin and writes one JSON answer on stdout. Each case is a tabular
model (S states, A actions; a node's embedding is its state index) searched by mctx's own
`muzero_policy` or `gumbel_muzero_policy`, unmodified, in float64 (jax_enable_x64), so the
Rust search over the same tables (one-hot latents) can be compared number for number.

Request:
  {"cases": [{"policy": "muzero" | "gumbel",
              "num_states": S, "num_actions": A,
              "next": [S*A] int, "reward": [S*A], "prior": [S*A] (probabilities, rows sum to 1),
              "value": [S], "roots": [B] int, "discount": float, "num_simulations": int,
              "seed": int,
              "max_considered": int, "gumbel_scale": float}, ...]}   (the last two: gumbel)

  The model: recurrent_fn(state, a) gives reward[state, a], discount, and the prior logits
  log(max(prior, tiny)) and value of next[state, a]; the roots' prior logits and values come
  from the same tables. muzero_policy runs with dirichlet_fraction=0 (no noise) and its default
  qtransform (qtransform_by_parent_and_siblings), pb_c_init 1.25, pb_c_base 19652;
  gumbel_muzero_policy with its defaults (qtransform_completed_by_mix_value).

Answer (row-major lists):
  {"versions": {"mctx": str, "jax": str},
   "cases": [{"visit_counts": [B*A], "visit_probs": [B*A], "root_value": [B],
              "action_weights": [B*A], "action": [B],
              "node_visits": [B*N], "node_values": [B*N], "raw_values": [B*N],
              "parents": [B*N], "action_from_parent": [B*N], "children_index": [B*N*A],
              "root_gumbel": [B*A] (gumbel only: the noise mctx drew, read from its tree)}, ...]}

Exits with status 3 (and a message on stderr) when jax or mctx cannot be imported.
"""

import json
import sys

try:
    import jax
    import jax.numpy as jnp
    import mctx
    import numpy as np
except ImportError as e:  # pragma: no cover - reported by the Rust test
    print(f"mctx_oracle: cannot import {e.name}: {e}", file=sys.stderr)
    sys.exit(3)

jax.config.update("jax_enable_x64", True)


def flat(x, dtype=float):
    return [dtype(v) for v in np.asarray(x).reshape(-1)]


def run_case(case):
    s, a = case["num_states"], case["num_actions"]
    nxt = jnp.asarray(case["next"], dtype=jnp.int64).reshape(s, a)
    reward = jnp.asarray(case["reward"], dtype=jnp.float64).reshape(s, a)
    prior = jnp.asarray(case["prior"], dtype=jnp.float64).reshape(s, a)
    logits = jnp.log(jnp.maximum(prior, jnp.finfo(jnp.float64).tiny))
    value = jnp.asarray(case["value"], dtype=jnp.float64)
    roots = jnp.asarray(case["roots"], dtype=jnp.int64)
    discount = float(case["discount"])
    n_sims = int(case["num_simulations"])

    def recurrent_fn(params, rng_key, action, state):
        del params, rng_key
        child = nxt[state, action]
        out = mctx.RecurrentFnOutput(
            reward=reward[state, action],
            discount=jnp.full(state.shape, discount, dtype=jnp.float64),
            prior_logits=logits[child],
            value=value[child])
        return out, child

    root = mctx.RootFnOutput(prior_logits=logits[roots], value=value[roots], embedding=roots)

    if case["policy"] == "muzero":
        def policy(key):
            return mctx.muzero_policy(
                None, key, root, recurrent_fn, num_simulations=n_sims,
                dirichlet_fraction=0.0, temperature=1.0)
    elif case["policy"] == "gumbel":
        def policy(key):
            return mctx.gumbel_muzero_policy(
                None, key, root, recurrent_fn, num_simulations=n_sims,
                max_num_considered_actions=int(case["max_considered"]),
                gumbel_scale=float(case["gumbel_scale"]))
    else:
        raise ValueError(f"unknown policy {case['policy']!r}")

    out = jax.jit(policy)(jax.random.PRNGKey(int(case["seed"])))
    tree = out.search_tree
    summary = tree.summary()
    ans = {
        "visit_counts": flat(summary.visit_counts, int),
        "visit_probs": flat(summary.visit_probs),
        "root_value": flat(summary.value),
        "action_weights": flat(out.action_weights),
        "action": flat(out.action, int),
        "node_visits": flat(tree.node_visits, int),
        "node_values": flat(tree.node_values),
        "raw_values": flat(tree.raw_values),
        "parents": flat(tree.parents, int),
        "action_from_parent": flat(tree.action_from_parent, int),
        "children_index": flat(tree.children_index, int),
    }
    if case["policy"] == "gumbel":
        ans["root_gumbel"] = flat(tree.extra_data.root_gumbel)
    return ans


def main():
    req = json.load(sys.stdin)
    cases = [run_case(c) for c in req["cases"]]
    json.dump({"versions": {"mctx": mctx.__version__, "jax": jax.__version__}, "cases": cases},
              sys.stdout)


if __name__ == "__main__":
    main()

"""mctx's searches over a JAX copy of a told search model, timed on one CPU thread.

Called by `told bench told-zero --mctx` (not by hand; the binary carries this file): reads one
JSON request on stdin and prints one JSON answer on stdout.

The request carries the frozen model's networks exactly as told searches with them (dynamics,
reward, policy, the Q ensemble and the termination head when there is one: per layer the weight
`[in, out]`, the bias, LayerNorm's scale and shift, and the activation), the bins of the two-hot
decoding, the roots' latents, told's own root priors and values on them (to check this copy),
and the search settings. The JAX model does the same arithmetic per simulation as told's frozen
model: the edge's reward and the child latent from `b + z W_z + W_a[a]` (the one-hot action's
row of the first weight added, not multiplied), then the child's policy and, for every action,
the two Q heads with the `z W_z` part shared, decoded and averaged, V = sum_a pi(a) Q(a).

mctx's `muzero_policy` (pUCT, no Dirichlet noise: told's search is timed without it too) and
`gumbel_muzero_policy` (told's max_considered, gumbel_scale and value_scale) are jit-compiled
once, then timed over `searches` calls (`block_until_ready` after each). The process pins itself
to one core and asks XLA for one thread.

Answer: {"versions", "check": {"prior_max_abs_diff", "value_max_abs_diff"},
         "muzero": {"compile_s", "sims_per_s"}, "gumbel": {...}}.
Exits with status 3 (and a message on stderr) when jax or mctx cannot be imported.
"""

import functools
import json
import os
import sys
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

try:
    import jax
    import jax.numpy as jnp
    import mctx
    import numpy as np
except ImportError as e:  # pragma: no cover - reported by told bench
    print(f"mctx_bench: cannot import {e.name}: {e}", file=sys.stderr)
    sys.exit(3)


def layers(spec):
    return [
        {
            "w": jnp.asarray(l["w"], jnp.float32).reshape(l["inp"], l["out"]),
            "b": jnp.asarray(l["b"], jnp.float32),
            "ln": None if l["ln_g"] is None else (jnp.asarray(l["ln_g"], jnp.float32), jnp.asarray(l["ln_b"], jnp.float32)),
            "act": l["act"],
        }
        for l in spec
    ]


def finish(h, layer, simnorm_dim):
    """LayerNorm (eps 1e-5, biased variance) and the activation after the affine map."""
    if layer["ln"] is not None:
        g, beta = layer["ln"]
        mean = h.mean(-1, keepdims=True)
        var = ((h - mean) ** 2).mean(-1, keepdims=True)
        h = (h - mean) / jnp.sqrt(var + 1e-5) * g + beta
    if layer["act"] == "mish":
        h = h * jnp.tanh(jax.nn.softplus(h))
    elif layer["act"] == "simnorm":
        shape = h.shape
        h = jax.nn.softmax(h.reshape(*shape[:-1], shape[-1] // simnorm_dim, simnorm_dim), axis=-1).reshape(shape)
    return h


def rest(net, h, simnorm_dim):
    """The network after its first layer's affine map `h`."""
    h = finish(h, net[0], simnorm_dim)
    for layer in net[1:]:
        h = finish(h @ layer["w"] + layer["b"], layer, simnorm_dim)
    return h


def main():
    req = json.load(sys.stdin)
    latent, n = req["latent_dim"], req["num_actions"]
    sn = req["simnorm_dim"]
    nets = {k: layers(v) for k, v in req["nets"].items() if k != "qs" and v is not None}
    qs = [layers(q) for q in req["nets"]["qs"]]
    bins = req["bins"]
    centres = jnp.linspace(bins["vmin"], bins["vmax"], bins["num_bins"], dtype=jnp.float32)
    discount = req["discount"]

    def decode(logits):
        x = jax.nn.softmax(logits, axis=-1) @ centres
        return jnp.sign(x) * jnp.expm1(jnp.abs(x))

    def with_action(net, z, a):
        w = net[0]["w"]
        return rest(net, z @ w[:latent] + net[0]["b"] + w[latent + a], sn)

    def evaluate(z):
        """Policy logits [B, n] and V(z) [B]."""
        logits = rest(nets["pi"], z @ nets["pi"][0]["w"] + nets["pi"][0]["b"], sn)
        q = 0.0
        for head in qs[:2]:
            base = z @ head[0]["w"][:latent] + head[0]["b"]  # shared by every action
            h = base[:, None, :] + head[0]["w"][latent:][None, :, :]  # [B, n, hidden]
            q = q + decode(rest(head, h, sn))
        q = q / 2.0
        return logits, (jax.nn.softmax(logits, axis=-1) * q).sum(-1)

    def recurrent_fn(params, rng, action, z):
        del params, rng
        r = decode(with_action(nets["reward"], z, action))
        child = with_action(nets["dynamics"], z, action)
        logits, v = evaluate(child)
        disc = jnp.full_like(r, discount)
        if "termination" in nets:
            cont = jax.nn.sigmoid(-rest(nets["termination"], child @ nets["termination"][0]["w"] + nets["termination"][0]["b"], sn)[:, 0])
            disc = disc * cont
        return mctx.RecurrentFnOutput(reward=r, discount=disc, prior_logits=logits, value=v), child

    z0 = jnp.asarray(req["roots_z"], jnp.float32).reshape(-1, latent)
    logits0, v0 = jax.jit(evaluate)(z0)
    check = {
        "prior_max_abs_diff": float(jnp.abs(jax.nn.softmax(logits0, -1).reshape(-1) - jnp.asarray(req["roots_prior"], jnp.float32)).max()),
        "value_max_abs_diff": float(jnp.abs(v0 - jnp.asarray(req["roots_value"], jnp.float32)).max()),
    }
    root = mctx.RootFnOutput(prior_logits=logits0, value=v0, embedding=z0)
    sims, searches = req["num_simulations"], req["searches"]
    g = req["gumbel"]
    policies = {
        "muzero": functools.partial(mctx.muzero_policy, dirichlet_fraction=0.0, pb_c_init=req["c1"], pb_c_base=req["c2"]),
        "gumbel": functools.partial(
            mctx.gumbel_muzero_policy,
            max_num_considered_actions=g["max_considered"],
            gumbel_scale=g["gumbel_scale"],
            qtransform=functools.partial(mctx.qtransform_completed_by_mix_value, value_scale=g["value_scale"], maxvisit_init=g["maxvisit_init"]),
        ),
    }
    out = {"versions": {"mctx": mctx.__version__, "jax": jax.__version__}, "check": check}
    key = jax.random.PRNGKey(0)
    for name, policy in policies.items():
        run = jax.jit(lambda k, p=policy: p(params=(), rng_key=k, root=root, recurrent_fn=recurrent_fn, num_simulations=sims).action_weights)
        t0 = time.perf_counter()
        run(key).block_until_ready()
        compile_s = time.perf_counter() - t0
        keys = jax.random.split(key, searches)
        t0 = time.perf_counter()
        for k in keys:
            run(k).block_until_ready()
        dt = time.perf_counter() - t0
        out[name] = {"compile_s": compile_s, "sims_per_s": z0.shape[0] * sims * searches / dt}
    print(json.dumps(out))


if __name__ == "__main__":
    main()

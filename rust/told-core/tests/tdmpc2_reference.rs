//! One whole TD-MPC2 update and one whole MPPI plan against a transcription of the official
//! code (nicklashansen/tdmpc2 at e9f5932), `tests/tdmpc2_reference.py`, computed live.
//!
//! The agent is a small TD-MPC2 (obs 6, enc 32, mlp 32, latent 16, 101 bins) whose every
//! parameter is moved off TD-MPC2's initialisation (so the zeroed heads and the policy's
//! mean carry gradients), and whose target Q ensemble differs from the online one. The Rust
//! update runs on given batches with [`told_core::draws::record`] on; the reference gets the
//! same initial parameters, the same batches and every draw the Rust side made (the policy's
//! noise, the Q heads chosen, the dropout masks) and must agree, after each of 3 consecutive
//! updates, on every loss, the TD targets, the running scale, both gradient norms, and every
//! parameter (online and target) and Adam moment. MPPI: the same model's plans, from an
//! episode's first step and then warm-started, in training and in evaluation mode, with the
//! terminal Q and without, with a termination head; the reference must agree on the policy
//! trajectories, every sample's value, the elites and their weights, the mean and std after
//! every iteration, and the action.
//!
//! Tolerance, per tensor: `|rust - ref| <= 1e-5 |ref| + 1e-6 max|ref|` (the torch parity
//! suite's float32 rule: a relative 1e-5, with an absolute floor a millionth of the tensor's
//! largest element for elements that are sums cancelling to nearly 0). Two kinds of tensor
//! need a larger floor, each explained where it is set: Adam's moments (1e-5 of the largest
//! element, [`grad_floor`]) and the parameters after a step (5% of an Adam step more,
//! [`param_floor`]); for both, where it is larger, 4 times the official code's own float32
//! error, which the reference measures by running the same updates again in float64
//! ([`moment_floor`]: how far rounding moves them depends on the CPU's kernels). The second
//! moments are compared as their square roots. Both sides run the same
//! libtorch in float32; what differs is the order of operations (ours fuses Mish, writes
//! SimNorm and the two-hot decoding out, batches the Q ensemble), which moves the last bits.
//!
//! The reference runs in the project's Python (`$TOLD_VENV`, else `$VIRTUAL_ENV`, else
//! `python3`); without Python or torch the tests fail, naming `scripts/bootstrap.sh`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use tch::{Device, Kind, Tensor};
use told_core::agent::TdMpc2;
use told_core::buffer::Batch;
use told_core::config::{Config, Resolved, Task};
use told_core::draws::{self, Tape};
use told_core::planner::mppi::Mppi;

const BOOTSTRAP_HINT: &str = "run `scripts/bootstrap.sh` and then `eval \"$(scripts/bootstrap.sh --env)\"` \
     (or set TOLD_VENV to a virtual environment with torch 2.13)";
const RTOL: f64 = 1e-5;
const ATOL: f64 = 1e-6;
const OBS_DIM: i64 = 6;
/// libtorch's generator is process-wide: the tests of this file take turns.
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn reference(req: &Value) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/tdmpc2_reference.py");
    let py: PathBuf = told_envs::pyscript::project_python();
    told_envs::pyscript::run_json(&py, &[], &script, req, "TD-MPC2 reference", BOOTSTRAP_HINT).unwrap_or_else(|e| panic!("{e}"))
}

// ---------------------------------------------------------------------------------------
// Tensors as JSON.

fn enc(t: &Tensor) -> Value {
    let flat = t.detach().to_device(Device::Cpu).contiguous().reshape([-1]);
    let (dtype, data) = match t.kind() {
        Kind::Int64 => ("int64", json!(Vec::<i64>::try_from(&flat).unwrap())),
        Kind::Double => ("float64", json!(Vec::<f64>::try_from(&flat).unwrap())),
        _ => ("float32", json!(Vec::<f32>::try_from(&flat.to_kind(Kind::Float)).unwrap())),
    };
    json!({"shape": t.size(), "dtype": dtype, "data": data})
}

fn dec(v: &Value) -> Tensor {
    let shape: Vec<i64> = v["shape"].as_array().expect("shape").iter().map(|d| d.as_i64().unwrap()).collect();
    let data: Vec<f64> = v["data"].as_array().expect("data").iter().map(|x| x.as_f64().unwrap()).collect();
    Tensor::from_slice(&data).reshape(&shape)
}

/// The draws of a tape by tag (the reference takes each tag's in order), without the notes
/// that are results rather than draws.
fn draws_json(tape: &Tape) -> Value {
    let mut by_tag: BTreeMap<&str, Vec<Value>> = BTreeMap::new();
    for (tag, t) in tape {
        if ["pi", "q_heads", "dropout", "mppi.noise", "mppi.gumbel", "mppi.action_noise"].contains(tag) {
            by_tag.entry(tag).or_default().push(enc(t));
        }
    }
    json!(by_tag)
}

fn notes<'a>(tape: &'a Tape, tag: &str) -> Vec<&'a Tensor> {
    tape.iter().filter(|(t, _)| *t == tag).map(|(_, x)| x).collect()
}

/// Worst `|a - b| / (RTOL |b| + max(ATOL max|b|, floor))` (<= 1 passes), after checking the shapes.
fn worst(what: &str, rust: &Tensor, reference: &Tensor, floor: f64) -> f64 {
    let (a, b) = (rust.to_kind(Kind::Double).reshape([-1]), reference.to_kind(Kind::Double).reshape([-1]));
    assert_eq!(a.size(), b.size(), "{what}: {} elements, the reference {}", a.size()[0], b.size()[0]);
    let floor = (ATOL * b.abs().max().double_value(&[])).max(floor).max(1e-30);
    let err = (&a - &b).abs() / (b.abs() * RTOL + floor);
    err.max().double_value(&[])
}

/// Asserts `rust` matches `reference` and returns the worst error ratio.
fn check(what: &str, rust: &Tensor, reference: &Tensor) -> f64 {
    check_with_floor(what, rust, reference, 0.0)
}

/// [`check`] with an absolute floor of at least `floor` (see [`param_floor`]).
fn check_with_floor(what: &str, rust: &Tensor, reference: &Tensor, floor: f64) -> f64 {
    let w = worst(what, rust, reference, floor);
    if w > 1.0 && std::env::var_os("TOLD_REFERENCE_REPORT").is_some() {
        let (a, b) = (rust.to_kind(Kind::Double).reshape([-1]), reference.to_kind(Kind::Double).reshape([-1]));
        let need = ((&a - &b).abs() - b.abs() * RTOL).clamp_min(0.0).max().double_value(&[]) / b.abs().max().double_value(&[]).max(1e-30);
        println!("REPORT {what}: ratio {w:.3e}, absolute floor needed {need:.3e} of max");
        return w;
    }
    if w > 1.0 {
        let (a, b) = (rust.to_kind(Kind::Double).reshape([-1]), reference.to_kind(Kind::Double).reshape([-1]));
        let i = (&a - &b).abs().argmax(0, false).int64_value(&[]);
        panic!(
            "{what}: off by {w:.3e} times the tolerance; the largest difference at element {i} of {}: rust {:e}, reference {:e} (largest |reference| {:e})",
            b.size()[0],
            a.double_value(&[i]),
            b.double_value(&[i]),
            b.abs().max().double_value(&[])
        );
    }
    w
}

fn check_scalar(what: &str, rust: f64, reference: &Value) -> f64 {
    let r = reference.as_f64().unwrap_or_else(|| panic!("{what}: the reference gave {reference}"));
    check(what, &Tensor::from_slice(&[rust]), &Tensor::from_slice(&[r]))
}

/// The parameters' absolute floor after `updates` Adam steps of rate `lr`: 5% of a step per
/// step. Adam's step `lr m / (sqrt(v) + eps)` is about `lr sign(g)` for most elements, but for
/// a gradient element near eps (1e-8) it is `lr g / (|g| + eps)`, which turns the float32
/// rounding of a gradient that cancels to nearly 0 into a sizeable share of a step (one such
/// element of a Q layer differed by 0.6% of a step after one update). The moments themselves,
/// and so the gradients, are checked at the plain tolerance.
fn param_floor(lr: f64, updates: usize) -> f64 {
    0.05 * lr * updates as f64
}

/// The Adam moments' absolute floor: 1e-5 of the tensor's largest element (the plain rule's
/// 1e-6 is for one layer). A moment is a running mean of gradients, and a gradient element
/// here is a sum over the batch and the horizon of products through up to 9 layers (the
/// world-model losses reach the encoder through the dynamics, reward and Q nets) or 6 (the
/// policy through the Q nets). Summed in another order in float32 (our fused Mish, our
/// batched ensemble, libtorch's kernels for other shapes), elements that cancel to near 0
/// move by up to 3.6e-6 of the largest element (every tensor, 3 cases x 3 updates, measured
/// with TOLD_REFERENCE_REPORT=1, which prints each comparison's need instead of failing).
fn grad_floor(reference: &Tensor) -> f64 {
    1e-5 * reference.abs().max().double_value(&[])
}

/// How many times the official code's own float32 error (its distance from the same updates
/// in float64) a moment or parameter of ours may be off it, where that is above the fixed floor.
const ROUNDING_TIMES: f64 = 4.0;

/// The Adam moments' floor: [`grad_floor`], or [`ROUNDING_TIMES`] the official code's own
/// float32 rounding where that is larger: the largest difference between its float32 moment
/// (`reference`) and the same updates run in float64 (`exact`). How far cancelling sums move
/// depends on the CPU's kernels (on an AVX-512 EPYC the policy's and a Q layer's moments
/// moved by up to 3.0e-5 of the largest element, against 3.6e-6 where the fixed floor was
/// measured), and the reference's own error moves with them; a wrong term moves one side only.
fn moment_floor(reference: &Tensor, exact: &Tensor) -> f64 {
    rounding_floor(grad_floor(reference), reference, exact)
}

/// `fixed`, or [`ROUNDING_TIMES`] the largest difference between the official code's float32
/// tensor (`reference`) and its float64 one (`exact`) where that is larger.
fn rounding_floor(fixed: f64, reference: &Tensor, exact: &Tensor) -> f64 {
    fixed.max(ROUNDING_TIMES * (reference - exact).abs().max().double_value(&[]))
}

// ---------------------------------------------------------------------------------------
// The agent.

#[derive(Clone, Copy, Debug)]
struct Case {
    horizon: i64,
    action_dim: i64,
    num_q: i64,
    episodic: bool,
    mpc: bool,
    seed: u64,
}

fn config(c: &Case) -> Config {
    let mut cfg = Config::preset("1").unwrap();
    let sets = [
        "enc_dim=32".to_string(), "mlp_dim=32".into(), "latent_dim=16".into(), "batch_size=8".into(),
        format!("horizon={}", c.horizon), format!("num_q={}", c.num_q), format!("episodic={}", c.episodic),
        format!("mpc={}", c.mpc), "num_samples=256".into(), "num_elites=16".into(), "num_pi_trajs=8".into(),
        "iterations=3".into(), "discount=0.95".into(),
    ];
    cfg.apply(&sets).unwrap();
    cfg
}

/// A fresh agent, every parameter moved by N(0, 0.1) noise and the target ensemble by more.
fn agent(c: &Case) -> TdMpc2 {
    let task = Task { obs_dim: OBS_DIM as usize, action_dim: c.action_dim as usize, discrete: false, episode_length: 200 };
    let mut a = TdMpc2::new(Resolved::new(config(c), task).unwrap(), c.seed, Device::Cpu).unwrap();
    tch::manual_seed(c.seed as i64 + 1000);
    tch::no_grad(|| {
        for (_, mut t) in a.model_mut().named_tensors() {
            let noise = t.randn_like() * if t.size().len() >= 2 { 0.1 } else { 0.2 };
            let _ = t.g_add_(&noise);
        }
        for t in a.model_mut().q_target.iter_mut() {
            let noise = t.randn_like() * 0.05;
            let _ = t.g_add_(&noise);
        }
    });
    a
}

/// The names of the Q ensemble's tensors in `q_target`'s order (layer by layer: weight, bias,
/// and for normed layers the LayerNorm's weight and bias).
fn q_order(a: &TdMpc2) -> Vec<String> {
    let mut names = Vec::new();
    for (i, (_, _, normed, _)) in a.learner().model().qs.layer_shapes().iter().enumerate() {
        names.push(format!("qs.{i}.weight"));
        names.push(format!("qs.{i}.bias"));
        if *normed {
            names.push(format!("qs.{i}.ln_weight"));
            names.push(format!("qs.{i}.ln_bias"));
        }
    }
    names
}

fn cfg_json(a: &TdMpc2) -> Value {
    let c = a.learner().resolved().config();
    let mppi = a.learner().resolved().mppi();
    json!({
        "obs_dim": OBS_DIM, "action_dim": a.learner().model().action_dim, "latent_dim": c.latent_dim, "enc_dim": c.enc_dim,
        "mlp_dim": c.mlp_dim, "num_enc_layers": c.num_enc_layers, "simnorm_dim": c.simnorm_dim, "num_q": c.num_q,
        "num_bins": c.num_bins, "vmin": c.vmin, "vmax": c.vmax, "log_std_min": c.log_std_min, "log_std_max": c.log_std_max,
        "dropout": c.dropout, "lr": c.lr, "enc_lr_scale": c.enc_lr_scale, "grad_clip_norm": c.grad_clip_norm, "tau": c.tau,
        "rho": c.rho, "consistency_coef": c.consistency_coef, "reward_coef": c.reward_coef, "value_coef": c.value_coef,
        "termination_coef": c.termination_coef, "entropy_coef": c.entropy_coef, "horizon": c.horizon,
        "batch_size": c.batch_size, "discount": a.learner().derived().discount, "episodic": c.episodic,
        "iterations": mppi.iterations, "num_samples": mppi.num_samples, "num_elites": mppi.num_elites,
        "num_pi_trajs": mppi.num_pi_trajs, "min_std": mppi.min_std, "max_std": mppi.max_std,
        "temperature": mppi.temperature, "terminal_q": mppi.terminal_q,
    })
}

fn params_json(a: &TdMpc2) -> Value {
    Value::Object(a.learner().model().named_tensors().iter().map(|(n, t)| (n.clone(), enc(t))).collect())
}

/// A batch of `horizon + 1` observations and `horizon` transitions; slice 1 terminates at its
/// last transition and slice 2 at its first.
fn batch(c: &Case, rng_seed: i64) -> Batch {
    tch::manual_seed(rng_seed);
    let (h, b, a) = (c.horizon, 8i64, c.action_dim);
    let v = |t: Tensor| Vec::<f32>::try_from(t.reshape([-1])).unwrap();
    let terminated = Tensor::zeros([h, b, 1], (Kind::Float, Device::Cpu));
    let _ = terminated.get(h - 1).get(1).fill_(1.0);
    let _ = terminated.get(0).get(2).fill_(1.0);
    Batch {
        batch: b as usize,
        horizon: h as usize,
        obs_dim: OBS_DIM as usize,
        action_dim: a as usize,
        obs: v(Tensor::randn([h + 1, b, OBS_DIM], (Kind::Float, Device::Cpu))),
        action: v(Tensor::rand([h, b, a], (Kind::Float, Device::Cpu)) * 2.0 - 1.0),
        reward: v(Tensor::randn([h, b, 1], (Kind::Float, Device::Cpu)) * 3.0),
        terminated: v(terminated),
        ..Batch::default()
    }
}

fn batch_json(x: &Batch, c: &Case) -> Value {
    let (h, b) = (c.horizon, 8i64);
    let t = |v: &[f32], shape: &[i64]| enc(&Tensor::from_slice(v).reshape(shape));
    json!({
        "obs": t(&x.obs, &[h + 1, b, OBS_DIM]), "action": t(&x.action, &[h, b, c.action_dim]),
        "reward": t(&x.reward, &[h, b, 1]), "terminated": t(&x.terminated, &[h, b, 1]),
    })
}

// ---------------------------------------------------------------------------------------
// The update.

/// Runs 3 updates of `c` in Rust and in the reference and compares everything after each.
fn update_case(c: &Case) {
    let mut a = agent(c);
    let init = params_json(&a);
    let q_order = q_order(&a);
    let mut rust = Vec::new();
    let mut updates = Vec::new();
    for u in 0..3 {
        let b = batch(c, 10 * c.seed as i64 + u);
        tch::manual_seed(c.seed as i64 * 100 + u);
        let (info, tape) = draws::record(|| a.update_on(&b));
        let info = info.unwrap();
        updates.push(json!({"batch": batch_json(&b, c), "draws": draws_json(&tape)}));
        let td = notes(&tape, "td_target").pop().expect("the update notes its TD targets").shallow_clone();
        // Copies: the named tensors share the live parameters' storage.
        let params: Vec<(String, Tensor)> = a.learner().model().named_tensors().into_iter().map(|(n, t)| (n, t.copy())).collect();
        let moments: Vec<(String, Tensor, Tensor)> = a.learner().named_moments().into_iter().map(|(n, m, v)| (n, m.copy(), v.copy())).collect();
        rust.push((info, td, a.learner().q_scale(), params, moments));
    }
    let req = json!({"op": "update", "cfg": cfg_json(&a), "params": init, "q_order": q_order, "scale": 1.0, "updates": updates});
    let ans = reference(&req);
    // The same updates in float64: how far the official code's own float32 rounding takes each
    // Adam moment from the exact value, the scale of the moments' floor (see `moment_floor`).
    let mut req64 = req.clone();
    req64["float64"] = json!(true);
    let ans64 = reference(&req64);
    let mut worst_seen: BTreeMap<String, f64> = BTreeMap::new();
    let mut note = |k: &str, w: f64| {
        let e = worst_seen.entry(k.to_string()).or_insert(0.0);
        *e = e.max(w);
    };
    for (u, (((info, td, scale, params, moments), r), r64)) in rust.iter().zip(ans["updates"].as_array().unwrap()).zip(ans64["updates"].as_array().unwrap()).enumerate() {
        let at = |what: &str| format!("{c:?} update {}: {what}", u + 1);
        let l = &r["losses"];
        for (name, v) in [
            ("consistency_loss", info.consistency_loss), ("reward_loss", info.reward_loss), ("value_loss", info.value_loss),
            ("termination_loss", info.termination_loss), ("total_loss", info.total_loss), ("pi_loss", info.pi_loss),
            ("pi_entropy", info.pi_entropy),
        ] {
            note(name, check_scalar(&at(name), v, &l[name]));
        }
        note("td_target", check(&at("td_target"), td, &dec(&r["td_target"])));
        note("scale", check_scalar(&at("scale"), *scale, &r["scale"]));
        assert!((*scale - info.pi_scale).abs() < 1e-12);
        note("grad_norm", check_scalar(&at("grad_norm"), info.grad_norm, &r["grad_norm"]));
        note("pi_grad_norm", check_scalar(&at("pi_grad_norm"), info.pi_grad_norm, &r["pi_grad_norm"]));
        let ref_params = r["params"].as_object().unwrap();
        for (name, t) in params {
            let want = dec(ref_params.get(name).unwrap_or_else(|| panic!("{}: the reference has no '{name}'", at("params"))));
            let floor = rounding_floor(param_floor(a.learner().resolved().config().lr, u + 1), &want, &dec(&r64["params"][name]));
            note("params", check_with_floor(&at(name), t, &want, floor));
        }
        assert_eq!(ref_params.len(), params.len(), "{}: the reference has other tensors", at("params"));
        for (name, m, v) in moments {
            let (m_ref, v_ref) = (dec(&r["exp_avg"][name]), dec(&r["exp_avg_sq"][name]).sqrt());
            let (m_64, v_64) = (dec(&r64["exp_avg"][name]), dec(&r64["exp_avg_sq"][name]).sqrt());
            note("exp_avg", check_with_floor(&at(&format!("{name} exp_avg")), m, &m_ref, moment_floor(&m_ref, &m_64)));
            // The second moment is a mean of squared gradients: compared as its square root,
            // on the gradients' scale (squaring doubles a relative error and squares the
            // range, which the absolute floor is not made for).
            note("exp_avg_sq", check_with_floor(&at(&format!("{name} sqrt(exp_avg_sq)")), &v.sqrt(), &v_ref, moment_floor(&v_ref, &v_64)));
        }
        assert_eq!(r["exp_avg"].as_object().unwrap().len(), moments.len());
    }
    println!("{c:?}: worst error / tolerance {worst_seen:?}");
}

#[test]
fn one_update_and_three_match_the_official_update() {
    let _turn = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::set_num_threads(1);
    for c in [
        Case { horizon: 3, action_dim: 4, num_q: 5, episodic: false, mpc: true, seed: 1 },
        Case { horizon: 5, action_dim: 4, num_q: 5, episodic: true, mpc: false, seed: 2 },
        Case { horizon: 3, action_dim: 1, num_q: 2, episodic: false, mpc: true, seed: 3 },
    ] {
        update_case(&c);
    }
}

// ---------------------------------------------------------------------------------------
// The plan.

/// Plans from an episode's first step and then warm-started (train, then eval) and compares
/// every iteration with the reference.
fn plan_case(c: &Case, terminal_q: bool) {
    let a = agent(c);
    let mut cfg = a.learner().resolved().mppi();
    cfg.terminal_q = terminal_q;
    let mut req_cfg = cfg_json(&a);
    req_cfg["terminal_q"] = json!(terminal_q);
    let mut plans = Vec::new();
    let mut rust = Vec::new();
    for (i, (t0, eval)) in [(true, false), (false, false), (false, false), (true, true), (false, true)].into_iter().enumerate() {
        tch::manual_seed(c.seed as i64 * 7 + i as i64);
        let obs = Tensor::randn([1, OBS_DIM], (Kind::Float, Device::Cpu));
        plans.push((obs, t0, eval));
    }
    // One planner for both modes, as TD-MPC2 keeps one warm start (`_prev_mean`).
    let mut mppi = Mppi::new(cfg);
    for (i, (obs, t0, eval)) in plans.iter().enumerate() {
        tch::manual_seed(c.seed as i64 * 13 + i as i64);
        let (action, tape) = draws::record(|| tch::no_grad(|| mppi.plan(a.learner().model(), &a.learner().model().encode(obs), &[*t0], *eval)));
        rust.push((action, tape));
    }
    let req = json!({
        "op": "plan", "cfg": req_cfg, "params": params_json(&a), "q_order": q_order(&a), "scale": 1.0,
        "plans": plans.iter().zip(&rust).map(|((obs, t0, eval), (_, tape))| json!({"obs": enc(obs), "t0": t0, "eval": eval, "draws": draws_json(tape)})).collect::<Vec<_>>(),
    });
    let ans = reference(&req);
    let mut worst_seen = 0.0f64;
    for (i, ((action, tape), r)) in rust.iter().zip(ans["plans"].as_array().unwrap()).enumerate() {
        let at = |what: &str| format!("{c:?} terminal_q={terminal_q} plan {i}: {what}");
        let pa = notes(tape, "mppi.pi_actions");
        worst_seen = worst_seen.max(check(&at("policy trajectories"), pa[0], &dec(&r["pi_actions"])));
        for (tag, key) in [("mppi.value", "value"), ("mppi.score", "score"), ("mppi.mean", "mean"), ("mppi.std", "std")] {
            let ours = notes(tape, tag);
            let theirs = r[key].as_array().unwrap();
            assert_eq!(ours.len(), theirs.len(), "{}: iterations", at(key));
            for (k, (o, t)) in ours.iter().zip(theirs).enumerate() {
                worst_seen = worst_seen.max(check(&at(&format!("{key} after iteration {}", k + 1)), o, &dec(t)));
            }
        }
        for (k, (o, t)) in notes(tape, "mppi.elite_idx").iter().zip(r["elite_idx"].as_array().unwrap()).enumerate() {
            assert!(o.reshape([-1]).equal(&dec(t).to_kind(Kind::Int64)), "{}: other elites", at(&format!("iteration {}", k + 1)));
        }
        worst_seen = worst_seen.max(check(&at("action"), action, &dec(&r["action"])));
    }
    println!("{c:?} terminal_q={terminal_q}: worst error / tolerance {worst_seen:.3}");
}

#[test]
fn plans_match_the_official_plan() {
    let _turn = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::set_num_threads(1);
    for terminal_q in [true, false] {
        plan_case(&Case { horizon: 3, action_dim: 4, num_q: 5, episodic: false, mpc: true, seed: 4 }, terminal_q);
        plan_case(&Case { horizon: 5, action_dim: 2, num_q: 5, episodic: true, mpc: true, seed: 5 }, terminal_q);
    }
}

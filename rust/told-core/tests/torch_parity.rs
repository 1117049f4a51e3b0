//! Parity of `told_core::math` and `told_core::layers` with the official TD-MPC2 code in
//! PyTorch, checked live, and of stacked ensembles with their members run one by one.
//!
//! Each parity test builds inputs here (from a seeded RNG), computes the Rust outputs and,
//! where the function is differentiable, the gradients of `sum_k <output_k, cotangent_k>`
//! (random cotangents) with libtorch autograd; then it sends inputs, parameters and
//! cotangents to `tests/torch_oracle.py`, which recomputes everything with the official
//! TD-MPC2 functions and modules in torch, and compares: every element within
//! `|rust - torch| <= RTOL |torch| + ATOL max|torch|` (RTOL 1e-5, ATOL 1e-6 for float32;
//! 1e-10 and 1e-12 for float64; float32 two-hot weights: ATOL 1e-5, see
//! [`TWO_HOT_F32_ATOL`]), same shapes. Each test prints its worst error per tensor
//! (`--nocapture`).
//!
//! The oracle runs in the project's Python (`$TOLD_VENV`, else `$VIRTUAL_ENV`, else
//! `python3`). Without Python or torch these tests fail, naming `scripts/bootstrap.sh`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};
use told_core::layers::{self, Act, Mlp};
use told_core::math::{self, Bins};

const BOOTSTRAP_HINT: &str = "run `scripts/bootstrap.sh` and then `eval \"$(scripts/bootstrap.sh --env)\"` \
     (or set TOLD_VENV to a virtual environment with torch 2.13)";

const TDMPC2_BINS: Bins = Bins {
    num_bins: 101,
    vmin: -10.0,
    vmax: 10.0,
};

// ---------------------------------------------------------------------------
// The oracle process.


fn oracle_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/torch_oracle.py")
}

/// Runs the oracle on `req` with the interpreter `py` (and interpreter flags `flags`).
fn run_oracle_with(py: &Path, flags: &[&str], req: &Value) -> Result<Value, String> {
    told_envs::pyscript::run_json(py, flags, &oracle_script(), req, "torch oracle", BOOTSTRAP_HINT)
}

fn python() -> PathBuf {
    told_envs::pyscript::project_python()
}

fn oracle(req: &Value) -> Value {
    run_oracle_with(&python(), &[], req).unwrap_or_else(|e| panic!("{e}"))
}

// ---------------------------------------------------------------------------
// Tensors as JSON: {"shape", "dtype", "data"}; JSON floats carry f32 and f64 exactly.

fn enc(t: &Tensor) -> Value {
    let flat = t.detach().to_device(Device::Cpu).contiguous().reshape([-1]);
    let (dtype, data) = match t.kind() {
        Kind::Double => ("float64", json!(Vec::<f64>::try_from(&flat).unwrap())),
        _ => (
            "float32",
            json!(Vec::<f32>::try_from(&flat.to_kind(Kind::Float)).unwrap()),
        ),
    };
    json!({"shape": t.size(), "dtype": dtype, "data": data})
}

fn dec(v: &Value) -> Tensor {
    let shape: Vec<i64> = v["shape"]
        .as_array()
        .expect("shape")
        .iter()
        .map(|d| d.as_i64().expect("dim"))
        .collect();
    let data: Vec<f64> = v["data"]
        .as_array()
        .expect("data")
        .iter()
        .map(|x| x.as_f64().expect("float"))
        .collect();
    let t = Tensor::from_slice(&data).reshape(&shape);
    match v["dtype"].as_str() {
        Some("float64") => t,
        _ => t.to_kind(Kind::Float),
    }
}

fn randn(rng: &mut ChaCha8Rng, shape: &[i64], kind: Kind) -> Tensor {
    let n: i64 = shape.iter().product();
    let data: Vec<f64> = (0..n).map(|_| StandardNormal.sample(rng)).collect();
    Tensor::from_slice(&data).reshape(shape).to_kind(kind)
}

fn uniform(rng: &mut ChaCha8Rng, shape: &[i64], lo: f64, hi: f64) -> Tensor {
    let n: i64 = shape.iter().product();
    let data: Vec<f64> = (0..n)
        .map(|_| lo + (hi - lo) * rand::Rng::random::<f64>(rng))
        .collect();
    Tensor::from_slice(&data)
        .reshape(shape)
        .to_kind(Kind::Float)
}

fn leaf(t: &Tensor) -> Tensor {
    t.detach().copy().set_requires_grad(true)
}

// ---------------------------------------------------------------------------
// Cases: a Rust computation, its request to the oracle, and the comparison.

struct Case {
    label: String,
    req: Value,
    outputs: Vec<Tensor>,
    /// Per differentiated input (or "params"): the Rust gradients.
    grads: Vec<(String, Vec<Tensor>)>,
    /// (RTOL, ATOL) when not the default of the kind.
    tol: Option<(f64, f64)>,
}

impl Case {
    fn tol(mut self, rtol: f64, atol: f64) -> Self {
        self.tol = Some((rtol, atol));
        self
    }
}

/// Builds a case from the Rust `outputs` of `op` on `inputs`; when `wrt` is not empty, the
/// gradients of `sum_k <outputs_k, cotangent_k>` w.r.t. those leaves (named as in the
/// request: an input's name, or "params" for the MLP's parameter list).
fn case(
    rng: &mut ChaCha8Rng,
    label: &str,
    op: &str,
    attrs: Value,
    inputs: &[(&str, &Tensor)],
    params: &[Tensor],
    outputs: Vec<Tensor>,
    wrt: &[(&str, &[Tensor])],
) -> Case {
    let mut req = json!({
        "op": op,
        "attrs": attrs,
        "inputs": inputs.iter().map(|(k, t)| (k.to_string(), enc(t))).collect::<serde_json::Map<_, _>>(),
        "params": params.iter().map(enc).collect::<Vec<_>>(),
    });
    let mut grads = Vec::new();
    if !wrt.is_empty() {
        let cots: Vec<Tensor> = outputs
            .iter()
            .map(|o| randn(rng, &o.size(), o.kind()))
            .collect();
        let loss = outputs
            .iter()
            .zip(&cots)
            .map(|(o, c)| (o * c).sum(o.kind()))
            .reduce(|a, b| a + b)
            .expect("at least one output");
        let leaves: Vec<&Tensor> = wrt.iter().flat_map(|(_, ts)| ts.iter()).collect();
        let mut g = Tensor::run_backward(&[loss], &leaves, false, false).into_iter();
        for (name, ts) in wrt {
            grads.push((name.to_string(), g.by_ref().take(ts.len()).collect()));
        }
        req["grad"] = json!(wrt.iter().map(|(k, _)| *k).collect::<Vec<_>>());
        req["cotangents"] = json!(cots.iter().map(enc).collect::<Vec<_>>());
    }
    Case {
        label: label.to_string(),
        req,
        outputs: outputs.iter().map(Tensor::detach).collect(),
        grads,
        tol: None,
    }
}

/// `(max |a - b| / (RTOL |b| + ATOL max|b|))`: at most 1 when `a` matches `b`.
fn mismatch(a: &Tensor, b: &Tensor, tol: Option<(f64, f64)>) -> Result<f64, String> {
    if a.size() != b.size() {
        return Err(format!("shape {:?}, torch has {:?}", a.size(), b.size()));
    }
    let (rtol, atol) = tol.unwrap_or(if b.kind() == Kind::Double {
        (1e-10, 1e-12)
    } else {
        (1e-5, 1e-6)
    });
    let a = a.to_kind(Kind::Double);
    let b = b.to_kind(Kind::Double);
    if a.numel() == 0 {
        return Ok(0.0);
    }
    let scale = b.abs().max().double_value(&[]).max(1e-30);
    let ratio = (&a - &b).abs() / (b.abs() * rtol + atol * scale);
    let worst = ratio.max().double_value(&[]);
    if worst.is_nan() {
        return Err("NaN".into());
    }
    Ok(worst)
}

/// The element where `a` and `b` differ most: its index and both values.
fn worst_element(a: &Tensor, b: &Tensor) -> String {
    let (a, b) = (
        a.to_kind(Kind::Double).reshape([-1]),
        b.to_kind(Kind::Double).reshape([-1]),
    );
    let i = (&a - &b).abs().argmax(0, false).int64_value(&[]);
    format!(
        "at flat index {i}: rust {:e}, torch {:e}",
        a.double_value(&[i]),
        b.double_value(&[i])
    )
}

/// Runs all `cases` through one oracle call and compares; panics listing every mismatch.
fn verify(cases: Vec<Case>) {
    let req = json!({"cases": cases.iter().map(|c| c.req.clone()).collect::<Vec<_>>()});
    let ans = oracle(&req);
    let got = ans["cases"].as_array().expect("answer cases");
    assert_eq!(
        got.len(),
        cases.len(),
        "the oracle answered {} of {} cases",
        got.len(),
        cases.len()
    );
    eprintln!("torch oracle: torch {}", ans["versions"]["torch"]);
    let mut failures = Vec::new();
    let mut report = |what: String, a: &Tensor, b: &Tensor, tol| match mismatch(a, b, tol) {
        Ok(r) if r <= 1.0 => {
            let err = (a.to_kind(Kind::Double) - b.to_kind(Kind::Double))
                .abs()
                .max()
                .double_value(&[]);
            eprintln!("  ok   {what}: max abs err {err:.3e} ({r:.3} of tolerance)");
        }
        Ok(r) => failures.push(format!(
            "{what}: {r:.1}x the tolerance; {}",
            worst_element(a, b)
        )),
        Err(e) => failures.push(format!("{what}: {e}")),
    };
    for (c, g) in cases.iter().zip(got) {
        let outs = g["outputs"].as_array().expect("outputs");
        assert_eq!(outs.len(), c.outputs.len(), "{}: output count", c.label);
        for (k, (a, b)) in c.outputs.iter().zip(outs).enumerate() {
            report(format!("{} output {k}", c.label), a, &dec(b), c.tol);
        }
        for (name, rust_grads) in &c.grads {
            let tg = &g["grads"][name];
            let torch_grads: Vec<Tensor> = match tg.as_array() {
                Some(list) => list.iter().map(dec).collect(),
                None => vec![dec(tg)],
            };
            assert_eq!(
                torch_grads.len(),
                rust_grads.len(),
                "{}: gradient count for {name}",
                c.label
            );
            for (k, (a, b)) in rust_grads.iter().zip(&torch_grads).enumerate() {
                report(format!("{} d/d{name}[{k}]", c.label), a, b, c.tol);
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} mismatches with torch:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

fn bins_attrs(b: &Bins) -> Value {
    json!({"bins": {"num_bins": b.num_bins, "vmin": b.vmin, "vmax": b.vmax}})
}

// ---------------------------------------------------------------------------
// math.rs

#[test]
fn symlog_symexp_log_std_and_simnorm_match_torch() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut cases = Vec::new();
    let x = randn(&mut rng, &[4, 6, 16], Kind::Float) * 5.0;
    let special =
        Tensor::from_slice(&[0.0f32, -0.0, 1e-8, -1e-8, 1.0, -1.0, 1e6, -1e6, 88.0, -88.0]);
    for (label, x) in [("[4,6,16]", &x), ("special", &special)] {
        let xl = leaf(x);
        let out = math::symlog(&xl);
        cases.push(case(
            &mut rng,
            &format!("symlog {label}"),
            "symlog",
            json!({}),
            &[("x", x)],
            &[],
            vec![out],
            &[("x", &[xl.shallow_clone()])],
        ));
    }
    let small = randn(&mut rng, &[4, 6, 16], Kind::Float) * 3.0;
    let xl = leaf(&small);
    cases.push(case(
        &mut rng,
        "symexp",
        "symexp",
        json!({}),
        &[("x", &small)],
        &[],
        vec![math::symexp(&xl)],
        &[("x", &[xl.shallow_clone()])],
    ));
    // symexp inverts symlog.
    let back = math::symexp(&math::symlog(&x));
    assert!(
        back.allclose(&x, 1e-5, 1e-5, false),
        "symexp(symlog(x)) != x"
    );

    let xl = leaf(&x);
    let out = math::log_std(&xl, -10.0, 12.0);
    cases.push(case(
        &mut rng,
        "log_std",
        "log_std",
        json!({"low": -10.0, "dif": 12.0}),
        &[("x", &x)],
        &[],
        vec![out],
        &[("x", &[xl.shallow_clone()])],
    ));

    // Scale 200: exp overflows f32 unless the group's max is subtracted first.
    for (shape, group, scale) in [(vec![5, 32], 8, 2.0), (vec![3, 4, 512], 8, 2.0), (vec![7, 12], 4, 2.0), (vec![6, 16], 8, 200.0)] {
        let x = randn(&mut rng, &shape, Kind::Float) * scale;
        let xl = leaf(&x);
        let out = layers::simnorm(&xl, group);
        // Without a gradient it takes its in-place form: the same values.
        let no_grad = tch::no_grad(|| layers::simnorm(&x, group));
        assert!(no_grad.allclose(&out.detach(), 1e-6, 1e-7, false), "simnorm without a gradient differs");
        let label = format!("simnorm {shape:?}/{group} x{scale}");
        cases.push(case(
            &mut rng,
            &label,
            "simnorm",
            json!({"simnorm_dim": group}),
            &[("x", &x)],
            &[],
            vec![out],
            &[("x", &[xl.shallow_clone()])],
        ));
    }
    verify(cases);
}

/// Scalars around every interesting point of the bins: far beyond both ends, exactly at
/// vmax and vmin (in symlog space), on bin centres, between them, and zero.
fn two_hot_targets(rng: &mut ChaCha8Rng, b: &Bins, n_random: i64) -> Vec<f32> {
    let symexp = |y: f64| y.signum() * y.abs().exp_m1();
    let mut v: Vec<f32> = vec![
        0.0,
        1e9,
        -1e9,
        1e30,
        -1e30,
        symexp(b.vmax) as f32,
        symexp(b.vmin) as f32,
    ];
    // Exactly at vmax / vmin after the clamp, whatever the rounding of symexp: just beyond.
    v.extend([
        (symexp(b.vmax) * 1.001) as f32,
        (symexp(b.vmin) * 1.001) as f32,
    ]);
    for i in 0..b.num_bins {
        let centre = b.vmin + i as f64 * b.bin_size();
        v.push(symexp(centre) as f32);
        v.push(symexp(centre + 0.37 * b.bin_size()) as f32);
    }
    let r = uniform(rng, &[n_random], b.vmin - 1.0, b.vmax + 1.0);
    v.extend(Vec::<f32>::try_from(&math::symexp(&r)).unwrap());
    v
}

/// The float32 two-hot weights are only determined to about one ulp of the bin position
/// `(symlog(x) - vmin) / bin_size` (7.6e-6 for positions in [64, 128)), and `math::symlog`
/// uses `log1p`, which is up to 1 ulp away from (more accurate than) the official
/// `log(1 + |x|)`; so the weights (all in [0, 1]) are compared to 1e-5 absolute.
const TWO_HOT_F32_ATOL: f64 = 1e-5;

#[test]
fn two_hot_matches_torch() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut cases = Vec::new();
    let small = Bins {
        num_bins: 11,
        vmin: -2.0,
        vmax: 3.0,
    };
    for b in [TDMPC2_BINS, small] {
        let t = two_hot_targets(&mut rng, &b, 64);
        let x = Tensor::from_slice(&t).reshape([-1, 1]);
        let out = math::two_hot(&x, &b);
        // Properties of the encoding itself: weights in [0, 1] summing to one, at most two
        // non-zero entries, and all the weight on the last (first) bin at vmax (vmin).
        assert!(out.sum_dim_intlist(-1, false, Kind::Float).allclose(
            &Tensor::ones([t.len() as i64], (Kind::Float, Device::Cpu)),
            1e-6,
            1e-6,
            false
        ));
        assert!(out.min().double_value(&[]) >= 0.0 && out.max().double_value(&[]) <= 1.0 + 1e-6);
        assert!(out.gt(0.0).sum(Kind::Int64).int64_value(&[]) <= 2 * t.len() as i64);
        let top = math::two_hot(&Tensor::from_slice(&[1e9f32, -1e9]).reshape([2, 1]), &b);
        assert_eq!(
            top.double_value(&[0, b.num_bins - 1]),
            1.0,
            "x beyond vmax: all weight on the last bin"
        );
        assert_eq!(
            top.double_value(&[1, 0]),
            1.0,
            "x beyond vmin: all weight on the first bin"
        );
        cases.push(
            case(
                &mut rng,
                &format!("two_hot {} bins [N,1]", b.num_bins),
                "two_hot",
                bins_attrs(&b),
                &[("x", &x)],
                &[],
                vec![out],
                &[],
            )
            .tol(1e-5, TWO_HOT_F32_ATOL),
        );
    }
    // A batch shape the official code only takes flattened: [3, 5, 1].
    let x = math::symexp(&uniform(&mut rng, &[3, 5, 1], -11.0, 11.0));
    let _ = x.narrow(0, 0, 1).narrow(1, 0, 1).fill_(1e9);
    let _ = x.narrow(0, 2, 1).narrow(1, 4, 1).fill_(-1e9);
    let out = math::two_hot(&x, &TDMPC2_BINS);
    assert_eq!(out.size(), [3, 5, 101]);
    cases.push(
        case(
            &mut rng,
            "two_hot [3,5,1]",
            "two_hot",
            bins_attrs(&TDMPC2_BINS),
            &[("x", &x)],
            &[],
            vec![out],
            &[],
        )
        .tol(1e-5, TWO_HOT_F32_ATOL),
    );
    // float64 targets: the encoding follows the input's kind.
    let x = Tensor::from_slice(&two_hot_targets(&mut rng, &TDMPC2_BINS, 32))
        .to_kind(Kind::Double)
        .reshape([-1, 1]);
    let out = math::two_hot(&x, &TDMPC2_BINS);
    assert_eq!(out.kind(), Kind::Double);
    cases.push(case(
        &mut rng,
        "two_hot float64",
        "two_hot",
        bins_attrs(&TDMPC2_BINS),
        &[("x", &x)],
        &[],
        vec![out],
        &[],
    ));
    verify(cases);
}

#[test]
#[should_panic(expected = "two_hot takes scalars as [..., 1]")]
fn two_hot_rejects_scalars_without_a_last_dim_of_one() {
    let _ = math::two_hot(&Tensor::from_slice(&[0.5f32, 2.0, -3.0]), &TDMPC2_BINS);
}

#[test]
fn two_hot_inv_and_soft_ce_match_torch_with_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut cases = Vec::new();
    let small = Bins {
        num_bins: 11,
        vmin: -2.0,
        vmax: 3.0,
    };
    for (b, lead) in [
        (TDMPC2_BINS, vec![16]),
        (TDMPC2_BINS, vec![3, 5]),
        (small, vec![8]),
    ] {
        let mut shape = lead.clone();
        shape.push(b.num_bins);
        let logits = randn(&mut rng, &shape, Kind::Float) * 3.0;
        let l = leaf(&logits);
        let out = math::two_hot_inv(&l, &b);
        let label = format!("two_hot_inv {shape:?}");
        cases.push(case(
            &mut rng,
            &label,
            "two_hot_inv",
            bins_attrs(&b),
            &[("logits", &logits)],
            &[],
            vec![out],
            &[("logits", &[l.shallow_clone()])],
        ));

        // Targets across the whole range and beyond it, in the leading shape [..., 1].
        let n: i64 = lead.iter().product();
        let t = two_hot_targets(&mut rng, &b, n);
        let mut tshape = lead.clone();
        tshape.push(1);
        let target = Tensor::from_slice(&t[t.len() - n as usize..]).reshape(&tshape);
        target
            .reshape([-1])
            .narrow(0, 0, 2)
            .copy_(&Tensor::from_slice(&[1e9f32, -1e9]));
        let l = leaf(&logits);
        let out = math::soft_ce(&l, &target, &b);
        let label = format!("soft_ce {shape:?}");
        cases.push(case(
            &mut rng,
            &label,
            "soft_ce",
            bins_attrs(&b),
            &[("logits", &logits), ("target", &target)],
            &[],
            vec![out],
            &[("logits", &[l.shallow_clone()])],
        ));
    }
    // A decoded two-hot of a target in range recovers it (up to the log-softmax's floor).
    let y = Tensor::from_slice(&[-300.0f32, -1.5, 0.0, 0.25, 42.0, 1000.0]).reshape([-1, 1]);
    let logits = (math::two_hot(&y, &TDMPC2_BINS) + 1e-30).log();
    assert!(
        math::two_hot_inv(&logits, &TDMPC2_BINS).allclose(&y, 1e-4, 1e-4, false),
        "two_hot_inv(log two_hot(y)) != y"
    );
    verify(cases);
}

#[test]
fn gaussian_logprob_and_squash_match_torch_with_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut cases = Vec::new();
    for shape in [vec![32, 6], vec![4, 8, 21]] {
        let eps = randn(&mut rng, &shape, Kind::Float);
        let ls = math::log_std(&randn(&mut rng, &shape, Kind::Float), -10.0, 12.0);
        let (el, ll) = (leaf(&eps), leaf(&ls));
        let out = math::gaussian_logprob(&el, &ll);
        let label = format!("gaussian_logprob {shape:?}");
        let wrt: &[(&str, &[Tensor])] = &[
            ("eps", &[el.shallow_clone()]),
            ("log_std", &[ll.shallow_clone()]),
        ];
        cases.push(case(
            &mut rng,
            &label,
            "gaussian_logprob",
            json!({}),
            &[("eps", &eps), ("log_std", &ls)],
            &[],
            vec![out],
            wrt,
        ));

        let mu = randn(&mut rng, &shape, Kind::Float);
        // Samples up to |pi| = 8, where tanh saturates and the 1e-6 floor of the correction matters.
        let pi = &mu + randn(&mut rng, &shape, Kind::Float) * 3.0;
        let mut lead = shape.clone();
        *lead.last_mut().unwrap() = 1;
        let log_pi = randn(&mut rng, &lead, Kind::Float) * 4.0;
        let (ml, pl, lpl) = (leaf(&mu), leaf(&pi), leaf(&log_pi));
        let (m, p, lp) = math::squash(&ml, &pl, &lpl);
        let label = format!("squash {shape:?}");
        let wrt: &[(&str, &[Tensor])] = &[
            ("mu", &[ml.shallow_clone()]),
            ("pi", &[pl.shallow_clone()]),
            ("log_pi", &[lpl.shallow_clone()]),
        ];
        cases.push(case(
            &mut rng,
            &label,
            "squash",
            json!({}),
            &[("mu", &mu), ("pi", &pi), ("log_pi", &log_pi)],
            &[],
            vec![m, p, lp],
            wrt,
        ));
    }
    verify(cases);
}

// ---------------------------------------------------------------------------
// layers.rs

/// Overwrites `mlp`'s parameters with random values of a realistic scale (weights
/// N(0, 1/in), biases and LayerNorm affine away from their (0, 1) init), so that every
/// parameter's gradient is exercised.
fn randomise(mlp: &Mlp, rng: &mut ChaCha8Rng) {
    tch::no_grad(|| {
        // Per layer: weight [.., in, out] (in > 1 here), bias, then LayerNorm gain and bias.
        let mut k = 0;
        for p in mlp.params() {
            let size = p.size();
            let fan_in = size[size.len() - 2.min(size.len())];
            if size.len() >= 2 && fan_in > 1 {
                k = 0;
            }
            let noise = randn(rng, &size, p.kind());
            let value = match k {
                0 => noise / (fan_in as f64).sqrt(),
                2 => noise * 0.3 + 1.0,
                _ => noise * 0.3,
            };
            k += 1;
            let mut p = p.shallow_clone();
            p.copy_(&value);
        }
    });
}

fn act_attrs(act: Act) -> (Value, Value) {
    match act {
        Act::Mish => (json!("mish"), json!(8)),
        Act::SimNorm(g) => (json!("simnorm"), json!(g)),
        Act::Identity => (Value::Null, json!(8)),
    }
}

#[test]
fn mlp_matches_torch_forward_and_parameter_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut cases = Vec::new();
    // (name, in, hidden, out, last act, kind)
    type Config = (&'static str, i64, Vec<i64>, i64, Act, Kind);
    let configs: [Config; 5] = [
        ("mish ending", 9, vec![32, 24], 16, Act::Mish, Kind::Float),
        (
            "simnorm ending (encoder)",
            12,
            vec![64],
            32,
            Act::SimNorm(8),
            Kind::Float,
        ),
        (
            "simnorm ending, 2 hidden (dynamics)",
            10,
            vec![48, 48],
            40,
            Act::SimNorm(8),
            Kind::Float,
        ),
        (
            "linear ending (reward/Q)",
            10,
            vec![32, 32],
            101,
            Act::Identity,
            Kind::Float,
        ),
        (
            "simnorm ending, float64",
            7,
            vec![20, 20],
            16,
            Act::SimNorm(4),
            Kind::Double,
        ),
    ];
    for (name, inp, hidden, out, act, kind) in configs {
        let mut vs = VarStore::new(Device::Cpu);
        vs.set_kind(kind);
        // Dropout is given as for the Q nets; in eval mode it must not act.
        let mlp = Mlp::new(&vs.root(), inp, &hidden, out, act, 0.01, None);
        randomise(&mlp, &mut rng);
        let params: Vec<Tensor> = mlp.params().iter().map(Tensor::shallow_clone).collect();
        assert!(params.iter().all(|p| p.kind() == kind && p.requires_grad()));
        let mut dims = vec![inp];
        dims.extend(&hidden);
        dims.push(out);
        let (act_name, simnorm_dim) = act_attrs(act);
        let attrs =
            json!({"dims": dims, "act": act_name, "simnorm_dim": simnorm_dim, "dropout": 0.01});
        for lead in [vec![6], vec![3, 4]] {
            let mut shape = lead.clone();
            shape.push(inp);
            let x = randn(&mut rng, &shape, kind) * 2.0;
            let xl = leaf(&x);
            let y = mlp.forward(&xl, false);
            let label = format!("mlp {name} x{shape:?}");
            let wrt: &[(&str, &[Tensor])] = &[("params", &params), ("x", &[xl.shallow_clone()])];
            cases.push(case(
                &mut rng,
                &label,
                "mlp",
                attrs.clone(),
                &[("x", &x)],
                &params,
                vec![y],
                wrt,
            ));
            // Without a gradient (planning and targets) Mish takes its other form: the
            // forward must match torch just the same.
            let y0 = tch::no_grad(|| mlp.forward(&x, false));
            cases.push(case(&mut rng, &format!("{label}, no grad"), "mlp", attrs.clone(), &[("x", &x)], &params, vec![y0], &[]));
        }
    }
    verify(cases);
}

#[test]
fn polyak_matches_torch_lerp() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let vs = VarStore::new(Device::Cpu);
    let mlp = Mlp::new(&vs.root(), 5, &[16], 8, Act::Identity, 0.0, Some(3));
    randomise(&mlp, &mut rng);
    let mut target = layers::copied(mlp.params());
    for t in &target {
        let mut t = t.shallow_clone();
        let _ = t.g_add_(&randn(&mut rng, &t.size(), Kind::Float));
    }
    let before: Vec<Tensor> = target.iter().map(Tensor::copy).collect();
    layers::polyak(&mut target, mlp.params(), 0.01);
    assert!(target.iter().all(|t| !t.requires_grad()));
    let cases = before
        .iter()
        .zip(mlp.params())
        .zip(&target)
        .enumerate()
        .map(|(i, ((b, s), t))| {
            case(
                &mut rng,
                &format!("polyak param {i}"),
                "lerp",
                json!({"tau": 0.01}),
                &[("target", b), ("source", s)],
                &[],
                vec![t.shallow_clone()],
                &[],
            )
        })
        .collect();
    verify(cases);
}

// ---------------------------------------------------------------------------
// Ensembles: one stacked computation equals its members run one by one.

fn assert_close(what: &str, a: &Tensor, b: &Tensor) {
    match mismatch(a, b, None) {
        Ok(r) if r <= 1.0 => {}
        Ok(r) => panic!(
            "{what}: {r:.1}x the tolerance (ensemble, members): {}",
            worst_element(a, b)
        ),
        Err(e) => panic!("{what}: {e}"),
    }
}

#[test]
fn ensemble_equals_independent_members_forward_and_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let e = 4;
    for (inp, hidden, out, act) in [
        (10, vec![32, 32], 101, Act::Identity),
        (12, vec![24], 16, Act::SimNorm(8)),
        (6, vec![16, 16], 8, Act::Mish),
    ] {
        let vs = VarStore::new(Device::Cpu);
        let ens = Mlp::new(&vs.root().sub("ens"), inp, &hidden, out, act, 0.01, Some(e));
        randomise(&ens, &mut rng);
        // A single network of the same structure; only its layer layout is used.
        let single = Mlp::new(&vs.root().sub("single"), inp, &hidden, out, act, 0.01, None);
        assert_eq!(ens.params().len(), single.params().len());
        for (pe, ps) in ens.params().iter().zip(single.params()) {
            let mut want = vec![e];
            want.extend(if ps.dim() == 1 {
                vec![1, ps.size()[0]]
            } else {
                ps.size()
            });
            assert_eq!(pe.size(), want, "stacked parameter shape");
        }
        for lead in [vec![], vec![5], vec![3, 5]] {
            let mut shape = lead.clone();
            shape.push(inp);
            let x = leaf(&randn(&mut rng, &shape, Kind::Float));
            let y = ens.forward(&x, false);
            let mut yshape = vec![e];
            yshape.extend(&lead);
            yshape.push(out);
            assert_eq!(y.size(), yshape, "ensemble output shape for x{shape:?}");
            let members: Vec<Tensor> = (0..e)
                .map(|m| {
                    let ps: Vec<Tensor> = ens
                        .params()
                        .iter()
                        .zip(single.params())
                        .map(|(pe, ps)| pe.get(m).reshape(ps.size()))
                        .collect();
                    single.forward_with(&ps, &x, false)
                })
                .collect();
            let looped = Tensor::stack(&members, 0);
            let what = format!("{act:?} x{shape:?}");
            assert_close(&format!("{what} forward"), &y.detach(), &looped.detach());

            let cot = randn(&mut rng, &yshape, Kind::Float);
            let mut leaves: Vec<&Tensor> = ens.params().iter().collect();
            leaves.push(&x);
            let g_ens =
                Tensor::run_backward(&[(&y * &cot).sum(Kind::Float)], &leaves, false, false);
            let g_loop =
                Tensor::run_backward(&[(&looped * &cot).sum(Kind::Float)], &leaves, false, false);
            for (i, (a, b)) in g_ens.iter().zip(&g_loop).enumerate() {
                assert_close(&format!("{what} gradient {i}"), a, b);
                assert!(
                    b.abs().max().double_value(&[]) > 0.0,
                    "{what} gradient {i} is zero"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------
// Without Python or torch the parity tests fail, naming bootstrap.sh.

#[test]
fn oracle_without_python_fails_naming_bootstrap() {
    let err = run_oracle_with(
        Path::new("/nonexistent/told/bin/python"),
        &[],
        &json!({"cases": []}),
    )
    .expect_err("no such Python");
    assert!(err.contains("scripts/bootstrap.sh"), "{err}");
}

#[test]
fn oracle_without_torch_fails_naming_bootstrap() {
    // `-I -S`: no site-packages, so no torch.
    let err = run_oracle_with(&python(), &["-I", "-S"], &json!({"cases": []}))
        .expect_err("torch is not importable without site-packages");
    assert!(
        err.contains("scripts/bootstrap.sh")
            && (err.contains("torch") || err.contains("cannot start")),
        "{err}"
    );
}

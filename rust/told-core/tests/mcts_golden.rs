//! Golden tests of whole search trees against google-deepmind/mctx, computed live.
//!
//! Each case is a random table model (`TableModel::random`: one-hot latents, so the Rust
//! model is exact) with a few roots. `tests/mctx_oracle.py` searches the same tables with
//! mctx's own `muzero_policy` (no Dirichlet noise, `qtransform_by_parent_and_siblings`) or
//! `gumbel_muzero_policy` (its defaults) in float64; the Rust search runs with
//! `QNorm::ParentAndSiblings` or `SearchKind::Gumbel` and, for Gumbel, with the very Gumbel
//! noise mctx drew (read back from mctx's tree). Then every node of every tree must agree:
//! visit counts, parents, actions, children (node ids agree: both give the node expanded by
//! simulation i the id i + 1), values; and the root outputs: visit counts, value, search
//! policy / action weights, and Gumbel's action. Values within `1e-9 (1 + |x|)`.
//!
//! mctx's pUCT adds `1e-7 U[0, 1)` to its scores to break ties at random, ours takes the lowest
//! index; the random tables make ties (and near-ties below 1e-7) practically impossible.
//!
//! All cases go to one oracle process (jax starts slowly). The oracle runs in the project's
//! Python (`$TOLD_VENV`, else `$VIRTUAL_ENV`, else `python3`); without Python, jax or mctx these
//! tests fail, naming `scripts/bootstrap.sh`.

mod common;
use common::{assert_close, floats, ints};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use tch::Tensor;
use told_core::planner::mcts::{GumbelConfig, QNorm, SearchConfig, SearchKind, SearchOutput, TableModel, search};

const BOOTSTRAP_HINT: &str = "run `scripts/bootstrap.sh` and then `eval \"$(scripts/bootstrap.sh --env)\"` \
     (or set TOLD_VENV to a virtual environment with jax and mctx)";


fn run_oracle_with(py: &Path, flags: &[&str], req: &Value) -> Result<Value, String> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/mctx_oracle.py");
    told_envs::pyscript::run_json(py, flags, &script, req, "mctx oracle", BOOTSTRAP_HINT)
}

fn python() -> PathBuf {
    told_envs::pyscript::project_python()
}

/// One golden case: the tables, the roots and the search settings.
struct Case {
    label: &'static str,
    gumbel: Option<(usize, f64)>, // (max_considered, gumbel_scale)
    num_states: usize,
    num_actions: usize,
    roots: Vec<i64>,
    discount: f64,
    num_simulations: usize,
    seed: u64,
}

impl Case {
    fn model(&self) -> TableModel {
        TableModel::random(self.num_states, self.num_actions, self.seed)
    }

    fn request(&self) -> Value {
        let m = self.model();
        let mut req = json!({
            "policy": if self.gumbel.is_some() { "gumbel" } else { "muzero" },
            "num_states": m.num_states, "num_actions": m.num_actions,
            "next": m.next, "reward": m.reward, "prior": m.prior, "value": m.value,
            "roots": self.roots, "discount": self.discount,
            "num_simulations": self.num_simulations, "seed": self.seed,
        });
        if let Some((k, scale)) = self.gumbel {
            req["max_considered"] = json!(k);
            req["gumbel_scale"] = json!(scale);
        }
        req
    }

    fn config(&self) -> SearchConfig {
        let kind = match self.gumbel {
            Some((max_considered, gumbel_scale)) => {
                SearchKind::Gumbel(GumbelConfig { max_considered, gumbel_scale, ..GumbelConfig::MCTX })
            }
            None => SearchKind::Puct,
        };
        SearchConfig {
            num_simulations: self.num_simulations,
            discount: self.discount,
            qnorm: QNorm::ParentAndSiblings,
            kind,
            ..SearchConfig::MUZERO
        }
    }
}

fn cases() -> Vec<Case> {
    let c = |label, gumbel, s, a, roots: &[i64], discount, sims, seed| Case {
        label,
        gumbel,
        num_states: s,
        num_actions: a,
        roots: roots.to_vec(),
        discount,
        num_simulations: sims,
        seed,
    };
    vec![
        c("muzero A=3 B=3 40 sims", None, 12, 3, &[0, 5, 11], 0.95, 40, 1),
        c("muzero A=2 B=2 16 sims", None, 8, 2, &[1, 6], 0.9, 16, 2),
        c("muzero A=4 B=2 50 sims", None, 20, 4, &[3, 17], 0.99, 50, 3),
        c("gumbel A=4 k=4 B=3 32 sims", Some((16, 1.0)), 12, 4, &[0, 4, 9], 0.95, 32, 4),
        c("gumbel A=4 k=2 B=2 20 sims", Some((2, 1.0)), 10, 4, &[2, 7], 0.9, 20, 5),
        c("gumbel A=3 k=3 B=3 8 sims scale 0.5", Some((16, 0.5)), 8, 3, &[0, 1, 2], 0.99, 8, 6),
        c("gumbel A=4 k=3 B=2 3 sims", Some((3, 1.0)), 9, 4, &[5, 8], 0.97, 3, 7),
    ]
}

/// Compares one Rust search with mctx's answer, node by node; returns the worst value error.
fn compare(case: &Case, out: &SearchOutput, ans: &Value) -> f64 {
    let label = case.label;
    let t = &out.tree;
    let as_i64 = |x: &[u32]| x.iter().map(|&v| v as i64).collect::<Vec<_>>();
    assert_eq!(as_i64(&out.visit_counts), ints(ans, "visit_counts"), "{label}: root visit counts");
    assert_eq!(as_i64(&t.visits), ints(ans, "node_visits"), "{label}: node visits");
    let i32s = |x: &[i32]| x.iter().map(|&v| v as i64).collect::<Vec<_>>();
    assert_eq!(i32s(&t.parent), ints(ans, "parents"), "{label}: parents");
    assert_eq!(i32s(&t.action), ints(ans, "action_from_parent"), "{label}: actions from parent");
    assert_eq!(i32s(&t.children), ints(ans, "children_index"), "{label}: children");
    let values: Vec<f64> =
        (0..t.num_roots).flat_map(|b| (0..t.num_nodes).map(move |n| (b, n))).map(|(b, n)| t.value(b, n)).collect();
    let mut worst = assert_close(label, "node values", "mctx", &values, &floats(ans, "node_values"));
    worst = worst.max(assert_close(label, "raw values", "mctx", &t.raw_value, &floats(ans, "raw_values")));
    worst = worst.max(assert_close(label, "root value", "mctx", &out.root_value, &floats(ans, "root_value")));
    worst = worst.max(assert_close(label, "search policy", "mctx", &out.search_policy, &floats(ans, "visit_probs")));
    worst = worst.max(assert_close(label, "action weights", "mctx", &out.action_weights, &floats(ans, "action_weights")));
    if case.gumbel.is_some() {
        assert_eq!(out.gumbel_action.clone().expect("Gumbel action"), ints(ans, "action"), "{label}: Gumbel's action");
    }
    worst
}

#[test]
fn searches_equal_mctx_on_table_models() {
    let cases = cases();
    let req = json!({"cases": cases.iter().map(Case::request).collect::<Vec<_>>()});
    let answer = run_oracle_with(&python(), &[], &req).unwrap_or_else(|e| panic!("{e}"));
    println!("mctx oracle versions: {}", answer["versions"]);
    let answers = answer["cases"].as_array().expect("cases");
    assert_eq!(answers.len(), cases.len());
    let mut gumbel_actions_differ_from_argmax_visits = false;
    for (case, ans) in cases.iter().zip(answers) {
        let model = case.model();
        let z = model.latents(&case.roots);
        let b = case.roots.len() as i64;
        let noise =
            case.gumbel.map(|_| Tensor::from_slice(&floats(ans, "root_gumbel")).view([b, case.num_actions as i64]));
        let out = search(&model, &z, &case.config(), None, noise.as_ref());
        let worst = compare(case, &out, ans);
        println!("{}: trees equal; worst value error {worst:.2e}; root visits {:?}", case.label, out.visit_counts);
        if let Some(actions) = &out.gumbel_action {
            for (r, &a) in actions.iter().enumerate() {
                let v = &out.visit_counts[r * case.num_actions..(r + 1) * case.num_actions];
                let most = *v.iter().max().unwrap();
                gumbel_actions_differ_from_argmax_visits |= v.iter().position(|&x| x == most) != Some(a as usize);
            }
        }
    }
    // The cases exercise Gumbel's action rule beyond "most visited, lowest index".
    println!("some Gumbel action is not the first most-visited action: {gumbel_actions_differ_from_argmax_visits}");
}

#[test]
fn a_python_without_mctx_fails_naming_bootstrap() {
    // `-I -S`: no site-packages, so no jax and no mctx.
    let err = run_oracle_with(&python(), &["-I", "-S"], &json!({"cases": []}))
        .expect_err("the oracle must fail without mctx");
    assert!(err.contains("scripts/bootstrap.sh") && err.contains("cannot import"), "{err}");
}

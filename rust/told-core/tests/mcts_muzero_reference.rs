//! The default pUCT search (`QNorm::MinMax`, Dirichlet noise at the roots) against an
//! independent reference written from MuZero's pseudocode, computed live.
//!
//! mctx (`tests/mcts_golden.rs`) has no tree-wide running min-max rule, so this path gets its
//! own reference: `tests/muzero_oracle.py`, the appendix pseudocode of Schrittwieser et al.
//! 2020 (`run_mcts`, `select_child`, `ucb_score`, `expand_node`, `backpropagate`,
//! `add_exploration_noise`, `MinMaxStats`) in plain Python floats, with the Rust search's
//! documented conventions where the pseudocode differs (its docstring lists them).
//!
//! Each case is a random table model (`TableModel::random`: one-hot latents, so the Rust model
//! is exact), optionally with a continuation table or scaled rewards, with a few roots. With
//! noise, the search gets a seeded `ChaCha8Rng`; the very noise it mixes in is replayed from a
//! clone of that RNG with the public `dirichlet_noise` (the search draws `B` samples of `A`
//! entries from its RNG, root by root, before anything else) and sent to the oracle, which
//! mixes it itself; the mixed root priors are compared too, so a replay that no longer matches
//! the search's draws fails loudly. Then every node of every tree must agree: visit counts,
//! parents, actions, children (the node expanded by simulation i is node i + 1 in both),
//! values, raw values, rewards, edge discounts; and the root outputs: visit counts, value,
//! search policy (= action weights), Q values and prior. Counts and ids exactly, values within
//! `1e-9 (1 + |x|)`.
//!
//! Ties: both take the lowest action index. One case has uniform priors, so that exact ties
//! (all unvisited children of a fresh node) decide selections; the oracle counts those, and
//! reports the smallest nonzero gap between the best and the second-best score over all its
//! selections, printed per case, so a selection decided at the rounding level would be visible.
//!
//! All cases go to one oracle process, in the project's Python (`$TOLD_VENV`, else
//! `$VIRTUAL_ENV`, else `python3`); without numpy these tests fail, naming `scripts/bootstrap.sh`.

mod common;
use common::{assert_close, floats, ints};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use tch::Kind;
use told_core::planner::mcts::{QNorm, SearchConfig, SearchKind, SearchOutput, TableModel, dirichlet_noise, search};

const BOOTSTRAP_HINT: &str = "run `scripts/bootstrap.sh` and then `eval \"$(scripts/bootstrap.sh --env)\"` \
     (or set TOLD_VENV to a virtual environment with numpy)";

fn run_oracle_with(py: &Path, flags: &[&str], req: &Value) -> Result<Value, String> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/muzero_oracle.py");
    told_envs::pyscript::run_json(py, flags, &script, req, "MuZero reference oracle", BOOTSTRAP_HINT)
}

fn python() -> PathBuf {
    told_envs::pyscript::project_python()
}

/// Root noise: Dirichlet(`alpha`) mixed with weight `fraction`, from `ChaCha8Rng(seed)`.
#[derive(Clone, Copy)]
struct Noise {
    alpha: f64,
    fraction: f64,
    seed: u64,
}

/// One case: the tables, the roots and the search settings.
struct Case {
    label: &'static str,
    num_states: usize,
    num_actions: usize,
    /// `TableModel::random`'s seed.
    seed: u64,
    /// Rewards and values multiplied by this (`TableModel::scaled`); 1 keeps the table.
    scale: f64,
    /// A continuation probability per state, uniform in [0, 1) from this seed.
    continuation_seed: Option<u64>,
    /// Replace the priors by uniform ones: every node's first selection is then an exact tie
    /// between all actions, which both break by the lowest index.
    uniform_prior: bool,
    roots: Vec<i64>,
    discount: f64,
    num_simulations: usize,
    c1: f64,
    c2: f64,
    noise: Option<Noise>,
}

impl Case {
    fn model(&self) -> TableModel {
        let m = TableModel::random(self.num_states, self.num_actions, self.seed);
        let m = if self.scale == 1.0 { m } else { m.scaled(self.scale) };
        let m = if self.uniform_prior {
            let (s, a) = (m.num_states, m.num_actions);
            TableModel::new(s, a, m.next, m.reward, vec![1.0 / a as f64; s * a], m.value, Kind::Double)
        } else {
            m
        };
        match self.continuation_seed {
            Some(seed) => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let c = (0..self.num_states).map(|_| (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64).collect();
                m.with_continuation(c)
            }
            None => m,
        }
    }

    fn config(&self) -> SearchConfig {
        let d = SearchConfig::MUZERO;
        SearchConfig {
            num_simulations: self.num_simulations,
            c1: self.c1,
            c2: self.c2,
            discount: self.discount,
            dirichlet_alpha: self.noise.map_or(d.dirichlet_alpha, |n| n.alpha),
            dirichlet_fraction: self.noise.map_or(d.dirichlet_fraction, |n| n.fraction),
            qnorm: QNorm::MinMax,
            kind: SearchKind::Puct,
        }
    }

    /// The search's RNG (`None`: evaluation, no noise).
    fn rng(&self) -> Option<ChaCha8Rng> {
        self.noise.map(|n| ChaCha8Rng::seed_from_u64(n.seed))
    }

    /// The noise `[B * A]` the search draws from [`Case::rng`]: `B` Dirichlet samples, root by
    /// root, from a copy of the same RNG.
    fn replayed_noise(&self) -> Option<Vec<f64>> {
        let (n, mut rng) = (self.noise?, self.rng()?);
        Some((0..self.roots.len()).flat_map(|_| dirichlet_noise(&mut rng, n.alpha, self.num_actions)).collect())
    }

    fn request(&self) -> Value {
        let m = self.model();
        json!({
            "num_states": m.num_states, "num_actions": m.num_actions,
            "next": m.next, "reward": m.reward, "prior": m.prior, "value": m.value,
            "continuation": m.continuation,
            "roots": self.roots, "discount": self.discount,
            "num_simulations": self.num_simulations, "c1": self.c1, "c2": self.c2,
            "noise": self.replayed_noise(),
            "noise_fraction": self.noise.map_or(0.0, |n| n.fraction),
        })
    }
}

fn cases() -> Vec<Case> {
    let d = SearchConfig::MUZERO;
    let noise = |seed| Some(Noise { alpha: d.dirichlet_alpha, fraction: d.dirichlet_fraction, seed });
    let base = |label, s, a, seed, roots: &[i64], discount, sims, noise| Case {
        label,
        num_states: s,
        num_actions: a,
        seed,
        scale: 1.0,
        continuation_seed: None,
        uniform_prior: false,
        roots: roots.to_vec(),
        discount,
        num_simulations: sims,
        c1: d.c1,
        c2: d.c2,
        noise,
    };
    vec![
        base("A=2 B=3 10 sims", 8, 2, 11, &[0, 3, 7], 0.9, 10, None),
        base("A=2 B=2 S=4 20 sims noise gamma 1", 4, 2, 12, &[0, 2], 1.0, 20, noise(112)),
        base("A=3 B=3 40 sims", 12, 3, 13, &[0, 5, 11], 0.95, 40, None),
        base("A=3 B=3 40 sims noise", 12, 3, 13, &[0, 5, 11], 0.95, 40, noise(113)),
        base("A=4 B=2 60 sims", 20, 4, 14, &[3, 17], 0.99, 60, None),
        base("A=4 B=4 50 sims noise", 16, 4, 15, &[1, 4, 9, 15], 0.97, 50, noise(115)),
        base("A=5 B=3 60 sims noise", 24, 5, 16, &[2, 10, 23], 0.99, 60, noise(116)),
        base("A=5 B=2 30 sims", 10, 5, 17, &[0, 9], 0.9, 30, None),
        Case {
            noise: Some(Noise { alpha: 1.0, fraction: 0.5, seed: 118 }),
            ..base("A=3 B=2 25 sims noise alpha 1 fraction 0.5", 10, 3, 18, &[1, 6], 0.95, 25, None)
        },
        Case {
            c1: 2.0,
            c2: 20.0,
            ..base("A=4 B=3 45 sims c1 2 c2 20 noise", 14, 4, 19, &[0, 7, 13], 0.95, 45, noise(119))
        },
        Case {
            continuation_seed: Some(120),
            ..base("A=4 B=3 40 sims continuation noise", 12, 4, 20, &[2, 5, 8], 0.97, 40, noise(120))
        },
        Case { continuation_seed: Some(121), ..base("A=3 B=2 30 sims continuation", 9, 3, 21, &[0, 4], 0.9, 30, None) },
        Case { scale: 50.0, ..base("A=3 B=2 35 sims rewards x50 noise", 12, 3, 22, &[1, 9], 0.95, 35, noise(122)) },
        Case { uniform_prior: true, ..base("A=4 B=3 40 sims uniform priors", 12, 4, 23, &[0, 6, 11], 0.95, 40, None) },
    ]
}

/// Compares one Rust search with the reference's answer, node by node; returns the worst
/// value error.
fn compare(case: &Case, out: &SearchOutput, ans: &Value) -> f64 {
    let label = case.label;
    let t = &out.tree;
    assert_eq!(t.len, t.num_nodes, "{label}: every node in use");
    // First the root priors: with noise, a mismatch here means the replayed noise is not the
    // noise the search drew (or the mixing differs), and everything after would differ too.
    let mut worst = assert_close(label, "root prior (after the noise)", "reference", &out.root_prior, &floats(ans, "root_prior"));
    let as_i64 = |x: &[u32]| x.iter().map(|&v| v as i64).collect::<Vec<_>>();
    let i32s = |x: &[i32]| x.iter().map(|&v| v as i64).collect::<Vec<_>>();
    assert_eq!(i32s(&t.parent), ints(ans, "parents"), "{label}: parents");
    assert_eq!(i32s(&t.action), ints(ans, "action_from_parent"), "{label}: actions from parent");
    assert_eq!(i32s(&t.children), ints(ans, "children_index"), "{label}: children");
    assert_eq!(as_i64(&t.visits), ints(ans, "node_visits"), "{label}: node visits");
    assert_eq!(as_i64(&out.visit_counts), ints(ans, "visit_counts"), "{label}: root visit counts");
    let values: Vec<f64> =
        (0..t.num_roots).flat_map(|b| (0..t.num_nodes).map(move |n| (b, n))).map(|(b, n)| t.value(b, n)).collect();
    worst = worst.max(assert_close(label, "node values", "reference", &values, &floats(ans, "node_values")));
    worst = worst.max(assert_close(label, "raw values", "reference", &t.raw_value, &floats(ans, "raw_values")));
    worst = worst.max(assert_close(label, "rewards", "reference", &t.reward, &floats(ans, "rewards")));
    worst = worst.max(assert_close(label, "edge discounts", "reference", &t.edge_discount, &floats(ans, "edge_discounts")));
    worst = worst.max(assert_close(label, "root value", "reference", &out.root_value, &floats(ans, "root_value")));
    worst = worst.max(assert_close(label, "root Q", "reference", &out.root_q, &floats(ans, "root_q")));
    worst = worst.max(assert_close(label, "search policy", "reference", &out.search_policy, &floats(ans, "visit_probs")));
    worst = worst.max(assert_close(label, "action weights", "reference", &out.action_weights, &floats(ans, "visit_probs")));
    worst
}

#[test]
fn default_puct_search_equals_the_muzero_pseudocode_reference() {
    let cases = cases();
    let req = json!({"cases": cases.iter().map(Case::request).collect::<Vec<_>>()});
    let answer = run_oracle_with(&python(), &[], &req).unwrap_or_else(|e| panic!("{e}"));
    println!("MuZero reference oracle versions: {}", answer["versions"]);
    let answers = answer["cases"].as_array().expect("cases");
    assert_eq!(answers.len(), cases.len());
    let (mut worst, mut min_margin, mut exact_ties) = (0.0f64, f64::INFINITY, 0i64);
    for (case, ans) in cases.iter().zip(answers) {
        let model = case.model();
        let z = model.latents(&case.roots);
        let mut rng = case.rng();
        let out = search(&model, &z, &case.config(), rng.as_mut().map(|r| r as &mut dyn RngCore), None);
        if case.noise.is_some() {
            let a = case.num_actions;
            let plain: Vec<f64> =
                case.roots.iter().flat_map(|&s| model.prior[s as usize * a..(s as usize + 1) * a].to_vec()).collect();
            assert_ne!(out.root_prior, plain, "{}: the noise changed the root priors", case.label);
        }
        let w = compare(case, &out, ans);
        let margin = ans["min_margin"].as_f64().unwrap_or(f64::INFINITY);
        let ties = ans["exact_ties"].as_i64().expect("exact_ties");
        println!(
            "{}: trees equal; worst value error {w:.2e}; smallest selection margin {margin:.2e}; \
             exact ties {ties}; root visits {:?}",
            case.label, out.visit_counts
        );
        worst = worst.max(w);
        min_margin = min_margin.min(margin);
        exact_ties += ties;
    }
    println!(
        "{} cases; worst value error {worst:.2e}; smallest nonzero selection margin {min_margin:.2e}; \
         {exact_ties} exact ties (lowest index)",
        cases.len()
    );
}

#[test]
fn a_python_without_numpy_fails_naming_bootstrap() {
    // `-I -S`: no site-packages, so no numpy.
    let err = run_oracle_with(&python(), &["-I", "-S"], &json!({"cases": []}))
        .expect_err("the oracle must fail without numpy");
    assert!(err.contains("scripts/bootstrap.sh") && err.contains("cannot import"), "{err}");
}

//! Action selection and Q normalisation at one node, as free functions over a [`Tree`]
//! (mctx's `action_selection.py`, `qtransforms.py` and `seq_halving.py`).
//!
//! Every function reads node `n` of root `b` and returns `[A]` vectors or an action index.
//! Argmaxes take the lowest index among equal scores (`jnp.argmax`'s rule). mctx's pUCT adds
//! `1e-7 * U[0, 1)` noise to the scores to break ties at random; ours are deterministic.

use super::tree::Tree;
use super::{GumbelConfig, QNorm};

/// The first index of the largest element (NaN never wins; an empty or all-NaN slice gives 0).
pub fn argmax(x: &[f64]) -> usize {
    let mut best = 0;
    for (i, &v) in x.iter().enumerate() {
        if v > x[best] || x[best].is_nan() && !v.is_nan() {
            best = i;
        }
    }
    best
}

/// Prior probabilities as logits, `ln(max(p, tiny))` (mctx's `_get_logits_from_probs`). `[A]`.
pub fn logits_from_probs(p: &[f64]) -> Vec<f64> {
    p.iter().map(|&x| x.max(f64::MIN_POSITIVE).ln()).collect()
}

/// `softmax(x)`, with the max subtracted. `[A]`.
pub fn softmax(x: &[f64]) -> Vec<f64> {
    let m = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = x.iter().map(|&v| (v - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.into_iter().map(|v| v / s).collect()
}

/// MuZero's min-max statistics: the smallest and largest Q value seen so far in one search
/// of one root (every edge's Q after every backup through it). A fresh one per search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MinMaxStats {
    pub min: f64,
    pub max: f64,
}

impl Default for MinMaxStats {
    fn default() -> Self {
        MinMaxStats { min: f64::INFINITY, max: f64::NEG_INFINITY }
    }
}

impl MinMaxStats {
    pub fn update(&mut self, q: f64) {
        self.min = self.min.min(q);
        self.max = self.max.max(q);
    }

    /// `(q - min) / (max - min)`, or 0 while fewer than two distinct values were seen
    /// (MuZero's pseudocode returns the raw `q` there, which would make the search depend on
    /// the scale of the rewards; 0 keeps it scale-free, as mctx's epsilon does).
    pub fn normalize(&self, q: f64) -> f64 {
        if self.max > self.min { (q - self.min) / (self.max - self.min) } else { 0.0 }
    }
}

/// Q values normalised by this search's min-max statistics; unvisited actions score 0 (as
/// in MuZero's pseudocode: the bottom of the range). `[A]`.
pub fn qtransform_min_max(tree: &Tree, b: usize, n: usize, stats: &MinMaxStats) -> Vec<f64> {
    let (q, visits) = (tree.qvalues(b, n), tree.child_visits(b, n));
    q.iter().zip(&visits).map(|(&q, &v)| if v > 0 { stats.normalize(q) } else { 0.0 }).collect()
}

/// mctx's `qtransform_by_parent_and_siblings`: Q values scaled to [0, 1] by the min and max
/// over `V(n)` and the visited children's Q; unvisited actions get the minimum, i.e. 0. The
/// denominator is at least `1e-8`. `[A]`.
pub fn qtransform_by_parent_and_siblings(tree: &Tree, b: usize, n: usize) -> Vec<f64> {
    let (q, visits) = (tree.qvalues(b, n), tree.child_visits(b, n));
    let v = tree.value(b, n);
    let (mut lo, mut hi) = (v, v);
    for (&q, &c) in q.iter().zip(&visits) {
        if c > 0 {
            lo = lo.min(q);
            hi = hi.max(q);
        }
    }
    let den = (hi - lo).max(1e-8);
    q.iter().zip(&visits).map(|(&q, &c)| if c > 0 { (q - lo) / den } else { 0.0 }).collect()
}

/// The normalised Q values that pUCT adds to its exploration term. `[A]`.
pub fn normalized_q(tree: &Tree, b: usize, n: usize, qnorm: QNorm, stats: &MinMaxStats) -> Vec<f64> {
    match qnorm {
        QNorm::MinMax => qtransform_min_max(tree, b, n, stats),
        QNorm::ParentAndSiblings => qtransform_by_parent_and_siblings(tree, b, n),
    }
}

/// pUCT scores `Q_norm(a) + P(a) sqrt(N) / (1 + N(a)) (c1 + ln((N + c2 + 1) / c2))` with
/// `N` the node's visits and `P` its prior. `[A]`.
pub fn puct_scores(tree: &Tree, b: usize, n: usize, c1: f64, c2: f64, q_norm: &[f64]) -> Vec<f64> {
    let big_n = tree.visits[tree.idx(b, n)] as f64;
    let pb_c = c1 + ((big_n + c2 + 1.0) / c2).ln();
    let scale = big_n.sqrt() * pb_c;
    let prior = tree.edges(&tree.prior, b, n);
    let visits = tree.child_visits(b, n);
    (0..tree.num_actions).map(|a| q_norm[a] + scale * prior[a] / (visits[a] as f64 + 1.0)).collect()
}

/// The pUCT action at node `n` (lowest index among ties).
pub fn puct_select(tree: &Tree, b: usize, n: usize, c1: f64, c2: f64, qnorm: QNorm, stats: &MinMaxStats) -> usize {
    argmax(&puct_scores(tree, b, n, c1, c2, &normalized_q(tree, b, n, qnorm, stats)))
}

/// mctx's `qtransform_completed_by_mix_value`: visited actions keep their Q, unvisited ones
/// get the mixed value `(V_raw + sum_a N(a) * sum_{visited} pi(a) Q(a) / sum_{visited} pi(a))
/// / (1 + sum_a N(a))` (the raw value when `use_mixed_value` is off); then (with
/// `rescale_values`) min-max scaled to [0, 1] over the actions (denominator at least 1e-8),
/// and multiplied by `(maxvisit_init + max_a N(a)) * value_scale`. `[A]`.
pub fn completed_q_by_mix_value(tree: &Tree, b: usize, n: usize, g: &GumbelConfig) -> Vec<f64> {
    let (q, visits) = (tree.qvalues(b, n), tree.child_visits(b, n));
    let prior = tree.edges(&tree.prior, b, n);
    let raw = tree.raw_value[tree.idx(b, n)];
    let sum_n: f64 = visits.iter().map(|&v| v as f64).sum();
    let value = if g.use_mixed_value {
        let mut sum_p = 0.0;
        for (&p, &c) in prior.iter().zip(&visits) {
            if c > 0 {
                sum_p += p.max(f64::MIN_POSITIVE);
            }
        }
        let mut weighted_q = 0.0;
        for a in 0..tree.num_actions {
            if visits[a] > 0 {
                weighted_q += prior[a].max(f64::MIN_POSITIVE) * q[a] / sum_p;
            }
        }
        (raw + sum_n * weighted_q) / (sum_n + 1.0)
    } else {
        raw
    };
    let mut completed: Vec<f64> = q.iter().zip(&visits).map(|(&q, &c)| if c > 0 { q } else { value }).collect();
    if g.rescale_values {
        let lo = completed.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = completed.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let den = (hi - lo).max(1e-8);
        completed.iter_mut().for_each(|x| *x = (*x - lo) / den);
    }
    let max_visit = visits.iter().copied().max().unwrap_or(0) as f64;
    let scale = (g.maxvisit_init + max_visit) * g.value_scale;
    completed.into_iter().map(|x| scale * x).collect()
}

/// Sequential halving's visit count per simulation: entry `i` is the visit count an action
/// must have to be visited by simulation `i` (mctx's `get_sequence_of_considered_visits`).
/// `k` considered actions, `num_simulations` entries.
pub fn considered_visit_sequence(k: usize, num_simulations: usize) -> Vec<u32> {
    if k <= 1 {
        return (0..num_simulations as u32).collect();
    }
    let log2max = (usize::BITS - (k - 1).leading_zeros()) as usize; // ceil(log2(k))
    let mut seq = Vec::with_capacity(num_simulations + k);
    let mut visits = vec![0u32; k];
    let mut considered = k;
    while seq.len() < num_simulations {
        let extra = (num_simulations / (log2max * considered)).max(1);
        for _ in 0..extra {
            seq.extend_from_slice(&visits[..considered]);
            visits[..considered].iter_mut().for_each(|v| *v += 1);
        }
        considered = (considered / 2).max(2);
    }
    seq.truncate(num_simulations);
    seq
}

/// mctx's `score_considered`: `max(-1e9, g + logits - max(logits) + q)` for actions whose
/// visit count equals `considered_visit`, `-inf` for the others. `[A]`.
pub fn score_considered(considered_visit: u32, gumbel: &[f64], logits: &[f64], q: &[f64], visits: &[u32]) -> Vec<f64> {
    let m = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    (0..logits.len())
        .map(|a| {
            let s = (gumbel[a] + logits[a] - m + q[a]).max(-1e9);
            if visits[a] == considered_visit { s } else { f64::NEG_INFINITY }
        })
        .collect()
}

/// Gumbel MuZero's root action: sequential halving over the Gumbel-top-k actions. Simulation
/// `i` (= the root's children's total visits) may visit the actions with
/// `considered[i]` visits, and takes the one with the largest `g + logits + sigma(q)`.
/// `gumbel`: `[A]`; `considered`: [`considered_visit_sequence`] for `k` and the budget.
pub fn gumbel_root_select(tree: &Tree, b: usize, gumbel: &[f64], considered: &[u32], g: &GumbelConfig) -> usize {
    let visits = tree.child_visits(b, 0);
    let sim: u32 = visits.iter().sum();
    let q = completed_q_by_mix_value(tree, b, 0, g);
    let logits = logits_from_probs(tree.edges(&tree.prior, b, 0));
    argmax(&score_considered(considered[sim as usize], gumbel, &logits, &q, &visits))
}

/// Gumbel MuZero's deterministic interior action: the argmax of
/// `softmax(logits + sigma(q)) - N(a) / (1 + sum N)`, which makes the visit frequencies track
/// the improved policy.
pub fn gumbel_interior_select(tree: &Tree, b: usize, n: usize, g: &GumbelConfig) -> usize {
    let pi = improved_policy(tree, b, n, g);
    let visits = tree.child_visits(b, n);
    let total = 1.0 + visits.iter().map(|&v| v as f64).sum::<f64>();
    argmax(&pi.iter().zip(&visits).map(|(&p, &v)| p - v as f64 / total).collect::<Vec<_>>())
}

/// The improved policy `softmax(logits + sigma(completed q))` at node `n`. `[A]`.
pub fn improved_policy(tree: &Tree, b: usize, n: usize, g: &GumbelConfig) -> Vec<f64> {
    let q = completed_q_by_mix_value(tree, b, n, g);
    let logits = logits_from_probs(tree.edges(&tree.prior, b, n));
    softmax(&logits.iter().zip(&q).map(|(l, q)| l + q).collect::<Vec<_>>())
}

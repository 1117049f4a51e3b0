//! The batched search loop, its outputs, and acting from them.

use rand::{Rng, RngCore};
use rand_distr::{Distribution, Gamma, Gumbel};
use tch::{Device, Kind, Tensor};

use super::select::{
    MinMaxStats, argmax, completed_q_by_mix_value, considered_visit_sequence, gumbel_interior_select,
    gumbel_root_select, improved_policy, logits_from_probs, puct_select, score_considered,
};
use super::tree::{ROOT, Tree};
use super::{GumbelConfig, SearchConfig, SearchKind};
use crate::inference::FrozenModel;
use crate::planner::DiscreteLatentModel;

/// What a search returns. `B` roots, `A` actions; `[B, A]` arrays are row-major.
#[derive(Debug)]
pub struct SearchOutput {
    /// B.
    pub num_roots: usize,
    /// A.
    pub num_actions: usize,
    /// `[B, A]`: visits of the roots' children `N(root, a)` (they sum to num_simulations).
    pub visit_counts: Vec<u32>,
    /// `[B]`: the roots' search values `V(root)` (the mean of the root's network value and
    /// every simulation's discounted return).
    pub root_value: Vec<f64>,
    /// `[B, A]`: the visit distribution `N(root, a) / sum_b N(root, b)` (uniform after 0
    /// simulations).
    pub search_policy: Vec<f64>,
    /// `[B, A]`: `Q(root, a) = r + gamma V(child)`, 0 for unvisited actions.
    pub root_q: Vec<f64>,
    /// `[B, A]`: the prior the roots searched with (the model's, with Dirichlet noise when
    /// collecting with pUCT).
    pub root_prior: Vec<f64>,
    /// `[B, A]`: the policy target: the search policy for pUCT; for Gumbel, the improved
    /// policy `softmax(logits + sigma(completed Q))` (mctx's `action_weights`).
    pub action_weights: Vec<f64>,
    /// `[B, A]`: the Gumbel noise used at the roots (Gumbel search only).
    pub gumbel: Option<Vec<f64>>,
    /// `[B]`: Gumbel's action, `argmax(g + logits + sigma(q))` over the most visited
    /// considered actions (Gumbel search only).
    pub gumbel_action: Option<Vec<i64>>,
    /// The whole tree, for inspection.
    pub tree: Tree,
    /// `[B * N, latent]`: the latent of node `n` of root `b` in row `b * N + n` (zeros for
    /// nodes never expanded).
    pub latents: Tensor,
}

impl SearchOutput {
    /// A `[B, A]` (or `[B]`) float array as a CPU `Float` tensor, e.g.
    /// `out.tensor(&out.action_weights)`.
    pub fn tensor(&self, x: &[f64]) -> Tensor {
        let t = Tensor::from_slice(x).to_kind(Kind::Float);
        if x.len() == self.num_roots * self.num_actions {
            t.view([self.num_roots as i64, self.num_actions as i64])
        } else {
            t
        }
    }
}

/// A `Dir(alpha, ..., alpha)` sample of `n` entries (normalised Gamma(alpha, 1) draws).
pub fn dirichlet_noise(rng: &mut dyn RngCore, alpha: f64, n: usize) -> Vec<f64> {
    let gamma = Gamma::new(alpha, 1.0).expect("MCTS: dirichlet_alpha must be positive");
    let g: Vec<f64> = (0..n).map(|_| gamma.sample(rng)).collect();
    let s: f64 = g.iter().sum();
    if s > 0.0 { g.into_iter().map(|x| x / s).collect() } else { vec![1.0 / n as f64; n] }
}

fn to_f64(t: &Tensor, numel: usize, what: &str) -> Vec<f64> {
    assert_eq!(t.numel(), numel, "MCTS: the model's {what} has shape {:?}, expected {numel} elements", t.size());
    let flat = t.detach().to_device(Device::Cpu).to_kind(Kind::Double).contiguous().view([-1]);
    Vec::<f64>::try_from(&flat).expect("MCTS: tensor to Vec<f64>")
}

/// Where the root's selection rule comes from during one search.
enum Rule<'a> {
    Puct,
    Gumbel { cfg: GumbelConfig, noise: &'a [f64], considered: &'a [u32] },
}

/// Walks root `b` from its root to an unexpanded edge; returns `(parent, action)`.
fn simulate(tree: &Tree, b: usize, cfg: &SearchConfig, rule: &Rule<'_>, stats: &MinMaxStats) -> (usize, usize) {
    let a_len = tree.num_actions;
    let mut node = ROOT;
    loop {
        let a = match rule {
            Rule::Puct => puct_select(tree, b, node, cfg.c1, cfg.c2, cfg.qnorm, stats),
            Rule::Gumbel { cfg: g, noise, considered } if node == ROOT => {
                gumbel_root_select(tree, b, &noise[b * a_len..(b + 1) * a_len], considered, g)
            }
            Rule::Gumbel { cfg: g, .. } => gumbel_interior_select(tree, b, node, g),
        };
        match tree.child(b, node, a) {
            Some(c) => node = c,
            None => return (node, a),
        }
    }
}

/// The model side of a search: where the nodes' latents live (row `b * N + node`) and the
/// batched model calls on them. Three: libtorch tensors ([`search`]), the frozen plain-Rust
/// copy of the world model ([`search_frozen`]), and a table model read in place
/// ([`super::table::search_table`]).
pub(super) trait Expander {
    /// The roots' priors `[B, A]` and values `[B]`; stores the root latents in rows `rows`.
    fn roots(&mut self, rows: &[usize]) -> (Vec<f64>, Vec<f64>);
    /// Expands the edges `(parents[b], actions[b])` into the rows `children[b]`.
    fn expand(&mut self, parents: &[usize], actions: &[usize], children: &[usize]) -> Expansion;
    /// Every node's latent, `[B * N, latent]`.
    fn into_latents(self) -> Tensor;
}

/// What one batched expansion returns, per root.
pub(super) struct Expansion {
    pub reward: Vec<f64>,
    pub prior: Vec<f64>,
    pub value: Vec<f64>,
    pub continuation: Option<Vec<f64>>,
}

struct TensorExpander<'a> {
    model: &'a dyn DiscreteLatentModel,
    root_z: &'a Tensor,
    latents: Tensor,
    b_len: usize,
    a_len: usize,
    latent: i64,
}

fn rows_tensor(rows: &[usize], device: Device) -> Tensor {
    let ids: Vec<i64> = rows.iter().map(|&r| r as i64).collect();
    Tensor::from_slice(&ids).to_device(device)
}

impl Expander for TensorExpander<'_> {
    fn roots(&mut self, rows: &[usize]) -> (Vec<f64>, Vec<f64>) {
        let (prior, value) = self.model.prior_and_value(self.root_z);
        let ids = rows_tensor(rows, self.latents.device());
        let _ = self.latents.index_copy_(0, &ids, &self.root_z.to_kind(self.latents.kind()));
        (to_f64(&prior, self.b_len * self.a_len, "root prior"), to_f64(&value, self.b_len, "root value"))
    }

    fn expand(&mut self, parents: &[usize], actions: &[usize], children: &[usize]) -> Expansion {
        let device = self.latents.device();
        let z_parent = self.latents.index_select(0, &rows_tensor(parents, device));
        let act: Vec<i64> = actions.iter().map(|&a| a as i64).collect();
        let (reward, z_child) = self.model.recurrent(&z_parent, &Tensor::from_slice(&act).to_device(device));
        assert_eq!(z_child.size(), [self.b_len as i64, self.latent], "MCTS: recurrent must return latents [B, latent]");
        let (prior, value) = self.model.prior_and_value(&z_child);
        let continuation = self.model.continuation(&z_child).map(|c| to_f64(&c, self.b_len, "continuation"));
        let _ = self.latents.index_copy_(0, &rows_tensor(children, device), &z_child.to_kind(self.latents.kind()));
        Expansion {
            reward: to_f64(&reward, self.b_len, "reward"),
            prior: to_f64(&prior, self.b_len * self.a_len, "prior"),
            value: to_f64(&value, self.b_len, "value"),
            continuation,
        }
    }

    fn into_latents(self) -> Tensor {
        self.latents
    }
}

struct FrozenExpander<'a> {
    model: &'a FrozenModel,
    root_z: &'a [f32],
    /// `[B * N, latent]`, row-major.
    latents: Vec<f32>,
}

fn widen(x: &[f32]) -> Vec<f64> {
    x.iter().map(|&v| v as f64).collect()
}

impl Expander for FrozenExpander<'_> {
    fn roots(&mut self, rows: &[usize]) -> (Vec<f64>, Vec<f64>) {
        let d = self.model.latent_dim;
        for (b, &r) in rows.iter().enumerate() {
            self.latents[r * d..(r + 1) * d].copy_from_slice(&self.root_z[b * d..(b + 1) * d]);
        }
        let (prior, value) = self.model.prior_and_value(self.root_z);
        (widen(&prior), widen(&value))
    }

    fn expand(&mut self, parents: &[usize], actions: &[usize], children: &[usize]) -> Expansion {
        let d = self.model.latent_dim;
        let mut z_parent = Vec::with_capacity(parents.len() * d);
        for &p in parents {
            z_parent.extend_from_slice(&self.latents[p * d..(p + 1) * d]);
        }
        let (reward, z_child) = self.model.recurrent(&z_parent, actions);
        let (prior, value) = self.model.prior_and_value(&z_child);
        let continuation = self.model.continuation(&z_child).map(|c| widen(&c));
        for (b, &c) in children.iter().enumerate() {
            self.latents[c * d..(c + 1) * d].copy_from_slice(&z_child[b * d..(b + 1) * d]);
        }
        Expansion { reward: widen(&reward), prior: widen(&prior), value: widen(&value), continuation }
    }

    fn into_latents(self) -> Tensor {
        Tensor::from_slice(&self.latents).view([-1, self.model.latent_dim as i64])
    }
}

/// Searches from `B` roots at once.
///
/// - `root_z`: `[B, latent]` root latents (any float kind and device; the tree's latents
///   take the same).
/// - `rng`: `Some` when collecting: pUCT mixes Dirichlet noise into the roots' priors (with
///   `dirichlet_fraction > 0`); Gumbel draws its root noise `gumbel_scale * Gumbel(0, 1)`
///   (unless `gumbel` is given). `None` in evaluation: no Dirichlet noise, Gumbel noise 0
///   unless given.
/// - `gumbel`: fixed Gumbel noise `[B, A]`, used as given (not scaled; Gumbel search only).
///
/// Model calls: one `prior_and_value` of `[B, latent]` for the roots, then per simulation one
/// `recurrent`, one `prior_and_value` and one `continuation`, each of B rows: `1 + 2 * num_simulations`. Each
/// simulation also runs 4 small tensor ops on the latents (gather the parents, copy in the
/// children, two index tensors) and copies `B * (A + 2)` numbers to the CPU.
pub fn search(
    model: &dyn DiscreteLatentModel,
    root_z: &Tensor,
    cfg: &SearchConfig,
    rng: Option<&mut dyn RngCore>,
    gumbel: Option<&Tensor>,
) -> SearchOutput {
    cfg.validate();
    assert_eq!(root_z.dim(), 2, "MCTS: root_z must be [B, latent], got {:?}", root_z.size());
    let (b_len, latent) = (root_z.size()[0] as usize, root_z.size()[1]);
    let a_len = model.num_actions() as usize;
    assert!(a_len >= 1, "MCTS: the model has no actions");
    let n_len = cfg.num_simulations + 1;
    tch::no_grad(|| {
        let latents = Tensor::zeros([(b_len * n_len) as i64, latent], (root_z.kind(), root_z.device()));
        let ex = TensorExpander { model, root_z, latents, b_len, a_len, latent };
        let gumbel = gumbel.map(|t| to_f64(t, b_len * a_len, "fixed Gumbel noise"));
        run(ex, b_len, a_len, cfg, rng, gumbel)
    })
}

/// [`search`] over the frozen copy of a world model ([`FrozenModel`]), on the CPU: `root_z`
/// is `[B, latent]` row-major, `gumbel` `[B, A]`. The same search, without libtorch's
/// per-op cost on small batches; the output's latents are a CPU `Float` tensor.
pub fn search_frozen(
    model: &FrozenModel,
    root_z: &[f32],
    cfg: &SearchConfig,
    rng: Option<&mut dyn RngCore>,
    gumbel: Option<&[f64]>,
) -> SearchOutput {
    cfg.validate();
    let d = model.latent_dim;
    assert!(d > 0 && !root_z.is_empty() && root_z.len().is_multiple_of(d), "MCTS: root_z must be [B, {d}], got {} floats", root_z.len());
    let (b_len, a_len) = (root_z.len() / d, model.num_actions);
    if let Some(g) = gumbel {
        assert_eq!(g.len(), b_len * a_len, "MCTS: fixed Gumbel noise must be [B, A]");
    }
    let n_len = cfg.num_simulations + 1;
    let ex = FrozenExpander { model, root_z, latents: vec![0.0; b_len * n_len * d] };
    run(ex, b_len, a_len, cfg, rng, gumbel.map(<[f64]>::to_vec))
}

/// The search loop over any [`Expander`]: expand the roots, then `num_simulations` batched
/// simulations, then the outputs.
pub(super) fn run<E: Expander>(
    mut ex: E,
    b_len: usize,
    a_len: usize,
    cfg: &SearchConfig,
    mut rng: Option<&mut dyn RngCore>,
    gumbel: Option<Vec<f64>>,
) -> SearchOutput {
    let n_sims = cfg.num_simulations;
    let mut tree = Tree::new(b_len, n_sims + 1, a_len, cfg.discount);
    let root_prior = expand_roots(&mut ex, &mut tree, cfg, rng.as_deref_mut());

    // Gumbel's root noise and its sequential-halving schedule.
    let (gumbel_noise, considered) = match &cfg.kind {
        SearchKind::Puct => (None, Vec::new()),
        SearchKind::Gumbel(g) => {
            let noise = match (gumbel, rng) {
                (Some(t), _) => t,
                (None, Some(rng)) => {
                    let d = Gumbel::new(0.0, 1.0).expect("standard Gumbel");
                    (0..b_len * a_len).map(|_| g.gumbel_scale * d.sample(rng)).collect()
                }
                (None, None) => vec![0.0; b_len * a_len],
            };
            (Some(noise), considered_visit_sequence(a_len.min(g.max_considered), n_sims))
        }
    };
    let rule = match (&cfg.kind, &gumbel_noise) {
        (SearchKind::Gumbel(g), Some(noise)) => Rule::Gumbel { cfg: *g, noise, considered: &considered },
        _ => Rule::Puct,
    };
    let mut stats = vec![MinMaxStats::default(); b_len];
    let mut rows = Rows { edges: vec![(0, 0); b_len], parents: vec![0; b_len], actions: vec![0; b_len], children: vec![0; b_len] };
    for sim in 0..n_sims {
        simulate_all(&mut ex, &mut tree, cfg, &rule, &mut stats, &mut rows, sim + 1);
    }
    finish(tree, &cfg.kind, root_prior, gumbel_noise, ex.into_latents())
}

/// Expands every root with its prior (Dirichlet noise mixed in for pUCT when collecting) and
/// value; returns the priors `[B, A]`.
fn expand_roots<E: Expander>(ex: &mut E, tree: &mut Tree, cfg: &SearchConfig, rng: Option<&mut (dyn RngCore + '_)>) -> Vec<f64> {
    let (b_len, a_len, n_len) = (tree.num_roots, tree.num_actions, tree.num_nodes);
    let root_rows: Vec<usize> = (0..b_len).map(|b| b * n_len).collect();
    let (mut root_prior, value) = ex.roots(&root_rows);
    if let (SearchKind::Puct, Some(rng)) = (&cfg.kind, rng) {
        let f = cfg.dirichlet_fraction;
        if f > 0.0 {
            for row in root_prior.chunks_mut(a_len) {
                let noise = dirichlet_noise(rng, cfg.dirichlet_alpha, a_len);
                row.iter_mut().zip(&noise).for_each(|(p, e)| *p = (1.0 - f) * *p + f * e);
            }
        }
    }
    for b in 0..b_len {
        tree.expand(b, ROOT, None, 0.0, &root_prior[b * a_len..(b + 1) * a_len], value[b]);
    }
    tree.len = 1;
    root_prior
}

/// The edges one simulation expands, one per root, and their latents' rows (reused).
struct Rows {
    edges: Vec<(usize, usize)>,
    parents: Vec<usize>,
    actions: Vec<usize>,
    children: Vec<usize>,
}

/// One simulation for every root: walk each tree to an unexpanded edge, expand all B leaves
/// as node `new` with one batched model call, and back their values up.
fn simulate_all<E: Expander>(ex: &mut E, tree: &mut Tree, cfg: &SearchConfig, rule: &Rule<'_>, stats: &mut [MinMaxStats], rows: &mut Rows, new: usize) {
    let (b_len, a_len, n_len) = (tree.num_roots, tree.num_actions, tree.num_nodes);
    for b in 0..b_len {
        let (p, a) = simulate(tree, b, cfg, rule, &stats[b]);
        rows.edges[b] = (p, a);
        rows.parents[b] = b * n_len + p;
        rows.actions[b] = a;
        rows.children[b] = b * n_len + new;
    }
    let e = ex.expand(&rows.parents, &rows.actions, &rows.children);
    for b in 0..b_len {
        tree.expand(b, new, Some(rows.edges[b]), e.reward[b], &e.prior[b * a_len..(b + 1) * a_len], e.value[b]);
        if let Some(c) = &e.continuation {
            let i = tree.idx(b, new);
            tree.edge_discount[i] = cfg.discount * c[b].clamp(0.0, 1.0);
        }
        let st = &mut stats[b];
        tree.backup(b, new, |q| st.update(q));
    }
    tree.len = new + 1;
}

/// The outputs of a finished tree.
fn finish(tree: Tree, kind: &SearchKind, root_prior: Vec<f64>, gumbel: Option<Vec<f64>>, latents: Tensor) -> SearchOutput {
    let (b_len, a_len) = (tree.num_roots, tree.num_actions);
    let mut visit_counts = Vec::with_capacity(b_len * a_len);
    let mut search_policy = Vec::with_capacity(b_len * a_len);
    let mut root_q = Vec::with_capacity(b_len * a_len);
    let mut root_value = Vec::with_capacity(b_len);
    for b in 0..b_len {
        let v = tree.child_visits(b, ROOT);
        let total: u32 = v.iter().sum();
        search_policy.extend(v.iter().map(|&n| if total > 0 { n as f64 / total as f64 } else { 1.0 / a_len as f64 }));
        visit_counts.extend_from_slice(&v);
        root_q.extend(tree.qvalues(b, ROOT));
        root_value.push(tree.value(b, ROOT));
    }
    let (action_weights, gumbel_action) = match (kind, &gumbel) {
        (SearchKind::Gumbel(g), Some(noise)) => {
            let mut weights = Vec::with_capacity(b_len * a_len);
            let mut chosen = Vec::with_capacity(b_len);
            for b in 0..b_len {
                weights.extend(improved_policy(&tree, b, ROOT, g));
                let visits = &visit_counts[b * a_len..(b + 1) * a_len];
                let most = visits.iter().copied().max().unwrap_or(0);
                let q = completed_q_by_mix_value(&tree, b, ROOT, g);
                let logits = logits_from_probs(tree.edges(&tree.prior, b, ROOT));
                let score = score_considered(most, &noise[b * a_len..(b + 1) * a_len], &logits, &q, visits);
                chosen.push(argmax(&score) as i64);
            }
            (weights, Some(chosen))
        }
        _ => (search_policy.clone(), None),
    };
    SearchOutput {
        num_roots: b_len,
        num_actions: a_len,
        visit_counts,
        root_value,
        search_policy,
        root_q,
        root_prior,
        action_weights,
        gumbel,
        gumbel_action,
        tree,
        latents,
    }
}

/// One action per root from `[B, A]` visit counts: with `temperature <= 0`, the most
/// visited (lowest index among ties); otherwise drawn with probability `∝ N(a)^(1/T)`
/// (computed as `exp((ln N(a) - ln max N) / T)`, so small temperatures approach the argmax
/// without overflow; unvisited actions are never drawn unless no action was visited, then
/// uniform).
pub fn sample_by_visits(visit_counts: &[u32], num_actions: usize, temperature: f64, rng: &mut dyn RngCore) -> Vec<i64> {
    assert!(num_actions > 0 && visit_counts.len().is_multiple_of(num_actions), "MCTS: visit counts must be [B, A]");
    visit_counts
        .chunks(num_actions)
        .map(|n| {
            let most = n.iter().copied().max().unwrap_or(0);
            if most == 0 {
                return rng.random_range(0..num_actions) as i64;
            }
            if temperature <= 0.0 {
                return argmax(&n.iter().map(|&x| x as f64).collect::<Vec<_>>()) as i64;
            }
            let top = (most as f64).ln();
            let w: Vec<f64> =
                n.iter().map(|&x| if x == 0 { 0.0 } else { (((x as f64).ln() - top) / temperature).exp() }).collect();
            let mut u = rng.random::<f64>() * w.iter().sum::<f64>();
            for (a, &wa) in w.iter().enumerate() {
                if u < wa {
                    return a as i64;
                }
                u -= wa;
            }
            // Rounding left u at the very top: the last action with weight.
            w.iter().rposition(|&x| x > 0.0).unwrap_or(0) as i64
        })
        .collect()
}

/// The action per root `[B]`: Gumbel's own action for a Gumbel search (its noise already
/// made the choice; the temperature is not used), else [`sample_by_visits`] (collection:
/// `temperature` from 1 down to 0.25 over training; evaluation: 0, the argmax).
pub fn select_action(out: &SearchOutput, temperature: f64, rng: &mut dyn RngCore) -> Vec<i64> {
    match &out.gumbel_action {
        Some(a) => a.clone(),
        None => sample_by_visits(&out.visit_counts, out.num_actions, temperature, rng),
    }
}

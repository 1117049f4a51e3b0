//! MuZero-style tree search over a learned latent model, batched over several roots
//! (TOLD-ZERO's planner, SPEC §3), laid out as google-deepmind/mctx lays it out.
//!
//! - [`tree`]: the trees of all roots as flat arrays indexed by node id, and MuZero's backup.
//! - [`select`]: pUCT and Gumbel MuZero action selection, Q normalisation, as free functions.
//! - [`search`](mod@search): the simulation loop, its outputs, and acting by visit counts.
//! - [`table`]: an exact table model (one-hot latents): the golden tests' model, and the one
//!   `told bench told-zero` times the tree operations on.
//!
//! One simulation, for every root at once: walk from the root by the selection rule until an
//! unexpanded edge `(parent, a)`; expand it with one batched `recurrent` call (reward
//! `R(z_parent, a)` and latent `d(z_parent, a)` for all B leaves) and one batched
//! `prior_and_value` call (the new nodes' priors and values); back the value up the path,
//! `G <- r + gamma G`. A search therefore makes `1 + 2 * num_simulations` model calls (one
//! `prior_and_value` for the roots first), each with B rows, whatever B is.
//!
//! Semantics, where MuZero's pseudocode and mctx differ (mctx is followed unless noted):
//!
//! - Visits: a node's expansion is its first visit, with its network value as the first
//!   value sample; the root too (so `N(root) = 1 + simulations`, and the root value is the
//!   mean of its network value and every simulation's return). `V = value_sum / visits`,
//!   `Q(s, a) = r(s, a) + gamma V(child)`.
//! - pUCT: `Q_norm(s, a) + P(s, a) sqrt(N(s)) / (1 + N(s, a)) (c1 + ln((N(s) + c2 + 1) / c2))`.
//!   [`QNorm::MinMax`] (the default, MuZero's): Q scaled by the min and max of every Q value
//!   seen in this search of this root (statistics reset per search; 0 while fewer than two
//!   distinct values were seen); unvisited actions score 0. [`QNorm::ParentAndSiblings`]
//!   (mctx's `qtransform_by_parent_and_siblings`): scaled by the min and max over `V(s)` and
//!   the visited siblings' Q; unvisited actions get that minimum, i.e. 0.
//! - Ties: the lowest action index wins everywhere. mctx's pUCT breaks ties at random (it adds
//!   `1e-7 U[0, 1)` to the scores), so the two agree wherever no two scores are within 1e-7.
//! - Dirichlet noise (pUCT only, when an RNG is given): the root prior becomes
//!   `(1 - fraction) P + fraction Dir(alpha)`; interior priors are never changed.
//! - Gumbel ([`SearchKind::Gumbel`]): mctx's `gumbel_muzero_policy` with its defaults; no
//!   Dirichlet noise. The Gumbel noise `[B, A]` is given, or drawn from the RNG, or 0.
//! - No invalid-action masks and no depth limit (mctx's default limit, `num_simulations`,
//!   can never bind).

pub mod search;
pub mod select;
pub mod table;
pub mod tree;

#[cfg(test)]
mod tests;

pub use search::{SearchOutput, dirichlet_noise, sample_by_visits, search, search_frozen, select_action};
pub use table::{TableModel, search_table};
pub use tree::Tree;

pub use crate::config::QNorm;

/// Gumbel MuZero's settings (mctx's names). A run's come from
/// [`crate::config::Resolved::search`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GumbelConfig {
    /// Actions sampled without replacement at the root: `k = min(A, max_considered)`.
    pub max_considered: usize,
    /// Scale of the Gumbel noise drawn from the RNG (0 = no noise, e.g. in evaluation).
    pub gumbel_scale: f64,
    /// `sigma(q) = (maxvisit_init + max_a N(a)) * value_scale * q`.
    pub value_scale: f64,
    pub maxvisit_init: f64,
    /// Min-max scale the completed Q values to [0, 1] over the node's actions first.
    pub rescale_values: bool,
    /// Complete unvisited actions' Q with the mixed value (else with the raw network value).
    pub use_mixed_value: bool,
}

impl GumbelConfig {
    /// mctx's `gumbel_muzero_policy` defaults (the constants TOLD-ZERO keeps, and what the
    /// golden tests against mctx use).
    pub const MCTX: GumbelConfig = GumbelConfig {
            max_considered: 16,
            gumbel_scale: 1.0,
            value_scale: 0.1,
            maxvisit_init: 50.0,
            rescale_values: true,
            use_mixed_value: true,
    };
}

/// Which search runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SearchKind {
    /// MuZero: pUCT everywhere, Dirichlet noise at the roots when collecting.
    Puct,
    /// Gumbel MuZero: sequential halving over Gumbel-top-k actions at the roots,
    /// deterministic improved-policy tracking below.
    Gumbel(GumbelConfig),
}

/// The search's hyper-parameters. A run's come from [`crate::config::Resolved::search`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchConfig {
    /// Simulations per root (each expands one node per root).
    pub num_simulations: usize,
    /// pUCT's c1 (mctx's `pb_c_init`).
    pub c1: f64,
    /// pUCT's c2 (mctx's `pb_c_base`).
    pub c2: f64,
    /// gamma per tree edge (the task's discount).
    pub discount: f64,
    /// Dirichlet concentration of the root noise.
    pub dirichlet_alpha: f64,
    /// Weight of the Dirichlet noise in the root prior (when an RNG is given; pUCT only).
    pub dirichlet_fraction: f64,
    /// pUCT's Q normalisation.
    pub qnorm: QNorm,
    pub kind: SearchKind,
}

impl SearchConfig {
    /// MuZero's pseudocode constants (c1, c2, Dirichlet noise) with 25 simulations and
    /// discount 0.99: the settings the tests against MuZero's and mctx's code start from.
    pub const MUZERO: SearchConfig = SearchConfig {
            num_simulations: 25,
            c1: 1.25,
            c2: 19652.0,
            discount: 0.99,
            dirichlet_alpha: 0.3,
            dirichlet_fraction: 0.25,
            qnorm: QNorm::MinMax,
            kind: SearchKind::Puct,
    };
}

impl SearchConfig {
    /// Panics on settings no search can run with.
    pub fn validate(&self) {
        assert!(self.c2 > 0.0, "MCTS: c2 must be positive: {self:?}");
        assert!(
            (0.0..=1.0).contains(&self.dirichlet_fraction) && self.dirichlet_alpha > 0.0,
            "MCTS: need dirichlet_fraction in [0, 1] and dirichlet_alpha > 0: {self:?}"
        );
        if let SearchKind::Gumbel(g) = &self.kind {
            assert!(g.max_considered >= 1, "MCTS: Gumbel needs max_considered >= 1: {self:?}");
        }
    }
}

//! The actors: how an agent turns latents into actions.
//!
//! - [`prior`]: the policy prior alone (TD-MPC2 without MPPI, bare TOLD).
//! - [`MppiActor`]: TD-MPC2's MPPI over the latent model, warm-started per root.
//! - [`SearchActor`]: TOLD-ZERO's batched tree search (pUCT or Gumbel), acting by visit counts.
//!
//! Each act reseeds libtorch from the learner's draw counter first, so a resumed run acts as
//! an uninterrupted one would.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

use super::learner::Learner;
use crate::planner::mcts::{self, SearchConfig};
use crate::planner::mppi::Mppi;
use crate::Result;

/// The policy prior's actions for a batch of observations: the mean (evaluation) or a sample
/// (`[E, A]`; discrete: the one-hot choice `[E, n]`).
pub fn prior(learner: &mut Learner, obs: &[&[f32]], eval: bool) -> Tensor {
    learner.reseed();
    let z = learner.encode(obs);
    tch::no_grad(|| {
        let pi = learner.model().pi(&z);
        if eval { pi.mean } else { pi.action }
    })
}

/// MPPI, with one planner (and its warm start) for collecting and one for evaluation.
pub struct MppiActor {
    train: Mppi,
    eval: Mppi,
}

impl MppiActor {
    pub fn new(learner: &Learner) -> Self {
        let cfg = learner.resolved().mppi();
        MppiActor { train: Mppi::new(cfg.clone()), eval: Mppi::new(cfg) }
    }

    /// Plans one action per observation `[E, A]`; `t0[e]`: env e is at its episode's start.
    pub fn act(&mut self, learner: &mut Learner, obs: &[&[f32]], t0: &[bool], eval: bool) -> Tensor {
        learner.reseed();
        let z = learner.encode(obs);
        let mppi = if eval { &mut self.eval } else { &mut self.train };
        tch::no_grad(|| mppi.plan(learner.model(), &z, t0, eval))
    }

    /// Forgets both warm starts (after a checkpoint is loaded).
    pub fn reset(&mut self) {
        self.train.reset();
        self.eval.reset();
    }
}

/// The tree search, and the search policy of its last collecting search (the teacher's
/// target, stored with that step's transition).
pub struct SearchActor {
    cfg: SearchConfig,
    last_policy: Option<Vec<f32>>,
    /// Keep the last evaluation search's roots ([`SearchActor::last_eval`]).
    pub probe: bool,
    last_eval: Option<RootView>,
}

/// What the last evaluation search said at its roots (`[B, A]` arrays row-major), for the probe.
#[derive(Clone, Debug)]
pub struct RootView {
    pub num_actions: usize,
    pub root_value: Vec<f64>,
    pub prior: Vec<f64>,
    pub policy: Vec<f64>,
    pub visits: Vec<u32>,
    pub q: Vec<f64>,
}

impl SearchActor {
    pub fn new(learner: &Learner) -> Self {
        SearchActor { cfg: learner.resolved().search(), last_policy: None, probe: false, last_eval: None }
    }

    /// The last evaluation search's roots (kept only with `probe` on).
    pub fn last_eval(&self) -> Option<&RootView> {
        self.last_eval.as_ref()
    }

    /// One batched search from every observation's latent, on the learner's search model
    /// (the CPU copy on the CPU); visit counts sampled with `temperature` while collecting,
    /// the argmax in evaluation. Returns the action indices `[E]`.
    pub fn act(&mut self, learner: &mut Learner, obs: &[&[f32]], eval: bool, temperature: f64) -> Result<Tensor> {
        let seed = learner.reseed();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let z = learner.encode(obs);
        let held = if eval { None } else { self.held_gumbel(learner, obs.len()) };
        let rng_opt: Option<&mut dyn rand::RngCore> = if eval { None } else { Some(&mut rng) };
        let out = learner.search_model().search(&z, &self.cfg, rng_opt, held.as_deref());
        let actions = mcts::select_action(&out, if eval { 0.0 } else { temperature }, &mut rng);
        if !eval {
            self.last_policy = Some(out.action_weights[..out.num_actions].iter().map(|&w| w as f32).collect());
        } else if self.probe {
            self.last_eval = Some(RootView {
                num_actions: out.num_actions,
                root_value: out.root_value.clone(),
                prior: out.root_prior.clone(),
                policy: out.action_weights.clone(),
                visits: out.visit_counts.clone(),
                q: out.root_q.clone(),
            });
        }
        Ok(Tensor::from_slice(&actions))
    }

    /// A Gumbel search's root noise `[B, A]` held over `explore_hold` env steps (none when it
    /// is 1: the search draws its own every step).
    pub(crate) fn held_gumbel(&self, learner: &Learner, roots: usize) -> Option<Vec<f64>> {
        let hold = learner.resolved().config().explore_hold;
        let mcts::SearchKind::Gumbel(g) = &self.cfg.kind else { return None };
        if hold <= 1 {
            return None;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(learner.held_noise_seed(3));
        let d = rand_distr::Gumbel::new(0.0, 1.0).expect("standard Gumbel");
        let n = roots * learner.resolved().task().action_dim;
        Some((0..n).map(|_| g.gumbel_scale * rand_distr::Distribution::sample(&d, &mut rng)).collect())
    }

    /// The last collecting search's policy, once (none for the seed phase's random actions).
    pub fn take_policy(&mut self) -> Option<Vec<f32>> {
        self.last_policy.take()
    }
}

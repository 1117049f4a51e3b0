//! The policy objectives, one per agent: what the TD target bootstraps from at z', and the
//! policy loss on the detached latents of the update's rollout.
//!
//! - [`Gaussian`] (TD-MPC2): `Q_min_target(z', a' ~ pi)`; the loss `-(alpha H_scaled + Q / S)`
//!   with a sampled action and TD-MPC2's scaled entropy.
//! - [`Expectation`] (bare TOLD, SPEC §3): `sum_a pi(a|z') Q_min_target(z', a)` (or the max);
//!   the loss with the exact expectation `sum_a pi(a|z) Q(z, a)` and the discrete entropy.
//! - [`SearchTeacher`] (TOLD-ZERO): the expectation's target; the loss is the cross-entropy
//!   of pi to the stored search policies, instead of or added to the expectation's.

use tch::{Kind, Tensor};

use super::discrete;
use super::learner::BatchTensors;
use crate::config::{Config, TdHeads, TdTarget, Teacher};
use crate::world_model::{QParams, QReduce, WorldModel};

/// What a policy loss is computed from.
pub struct PolicyInputs<'a> {
    pub model: &'a WorldModel,
    pub cfg: &'a Config,
    /// The rollout's latents, detached: `[H+1, B, latent]`.
    pub zs: &'a Tensor,
    /// `rho^t` for t = 0..=H: `[H+1]`.
    pub rho: Tensor,
    pub batch: &'a BatchTensors<'a>,
    /// The running scale S of Q values (TD-MPC2's `RunningScale`), updated by objectives that
    /// use it.
    pub scale: &'a mut f64,
    /// This update's losses are logged (objectives that skip a term may compute it for the log).
    pub logged: bool,
}

/// A policy loss and what is logged of it (NaN where the objective computed no such term).
pub struct PolicyLoss {
    pub loss: Tensor,
    pub entropy: f64,
    /// The mean of the policy's Q (discrete: V) at t = 0.
    pub q_mean: f64,
}

/// A policy objective: the TD target's bootstrap value and the policy loss.
pub trait Objective {
    /// V(z') for the TD target, from the target ensemble (no gradient): `[..., 1]`.
    fn bootstrap(&self, m: &WorldModel, z: &Tensor) -> Tensor;
    /// The policy loss on `p.zs`.
    fn policy_loss(&self, p: &mut PolicyInputs<'_>) -> PolicyLoss;
}

/// TD-MPC2's objective from the policy's Q `[H+1, B, 1]` and its (scaled) entropy:
/// `-mean_t rho^t mean_b (entropy_coef H_scaled + Q / S)`. With `update_scale`, the running
/// scale S first moves toward the spread of Q at t = 0 (its 5-95% range, at least 1).
fn entropy_regularised(p: &mut PolicyInputs<'_>, q: Tensor, scaled_entropy: Tensor, entropy: &Tensor, update_scale: bool) -> PolicyLoss {
    let q0 = q.get(0).detach().flatten(0, -1);
    let q_mean = q0.mean(Kind::Float).double_value(&[]);
    if update_scale {
        let pct = q0.quantile(&Tensor::from_slice(&[0.05f32, 0.95]).to_device(q0.device()), 0, false, "linear");
        let spread = (pct.double_value(&[1]) - pct.double_value(&[0])).max(1.0);
        *p.scale += p.cfg.tau * (spread - *p.scale);
    }
    let objective = scaled_entropy * p.cfg.entropy_coef + q / *p.scale;
    let loss = (-objective.mean_dim(&[1i64, 2][..], false, Kind::Float) * &p.rho).mean(Kind::Float);
    PolicyLoss { loss, entropy: entropy.mean(Kind::Float).double_value(&[]), q_mean }
}

/// TD-MPC2's Gaussian policy (continuous actions).
pub struct Gaussian;

impl Objective for Gaussian {
    fn bootstrap(&self, m: &WorldModel, z: &Tensor) -> Tensor {
        let a = m.pi_action(z);
        m.q(z, &a, QReduce::Min, QParams::Target, false)
    }

    /// `update_pi`: Q of a sampled action, from the detached ensemble, and the scaled entropy.
    fn policy_loss(&self, p: &mut PolicyInputs<'_>) -> PolicyLoss {
        let pi = p.model.pi(p.zs);
        let q = p.model.q(p.zs, &pi.action, QReduce::Avg, QParams::Detached, true);
        entropy_regularised(p, q, pi.scaled_entropy, &pi.entropy, true)
    }
}

/// The discrete policy's exact expectation (bare TOLD, SPEC §3).
pub struct Expectation {
    pub td_target: TdTarget,
    pub td_heads: TdHeads,
}

impl Expectation {
    fn loss(&self, p: &mut PolicyInputs<'_>, update_scale: bool) -> PolicyLoss {
        let (v, h) = discrete::policy_terms(p.model, p.zs);
        entropy_regularised(p, v, h.shallow_clone(), &h, update_scale)
    }
}

impl Objective for Expectation {
    fn bootstrap(&self, m: &WorldModel, z: &Tensor) -> Tensor {
        let heads = match self.td_heads {
            TdHeads::Min => QReduce::Min,
            TdHeads::Avg => QReduce::Avg,
        };
        discrete::next_value(m, z, self.td_target == TdTarget::Max, heads)
    }

    fn policy_loss(&self, p: &mut PolicyInputs<'_>) -> PolicyLoss {
        self.loss(p, true)
    }
}

/// The search as the policy's teacher (TOLD-ZERO).
pub struct SearchTeacher {
    pub expectation: Expectation,
    pub mode: Teacher,
    pub coef: f64,
}

impl Objective for SearchTeacher {
    fn bootstrap(&self, m: &WorldModel, z: &Tensor) -> Tensor {
        self.expectation.bootstrap(m, z)
    }

    /// The cross-entropy of pi(.|z_t) to the stored search policy at the slice's first H
    /// steps, rho-weighted; alone (`replace`) or added to the expectation's loss. Transitions
    /// of the seed phase's random actions store no target (all zeros), as MuZero stores no
    /// search policy for them: each step's cross-entropy is the mean over the slices that have
    /// one. When the teacher replaces the expectation, that is computed only on logged updates
    /// (for the entropy and the mean V), without moving the scale (nothing uses it then).
    fn policy_loss(&self, p: &mut PolicyInputs<'_>) -> PolicyLoss {
        let replace = self.mode == Teacher::Replace;
        let expectation = (!replace || p.logged).then(|| self.expectation.loss(p, !replace));
        if self.mode == Teacher::None {
            return expectation.expect("computed unless the teacher replaces it");
        }
        let (h, b) = (p.cfg.horizon, p.cfg.batch_size);
        let n = p.model.action_dim;
        let target = Tensor::from_slice(&p.batch.batch.aux).reshape([h, b, n]).to_device(p.zs.device());
        let has_target = target.sum_dim_intlist(-1, false, Kind::Float).sum_dim_intlist(1, false, Kind::Float).clamp_min(1.0);
        let log_pi = p.model.pi(&p.zs.narrow(0, 0, h)).log_pi;
        let ce = -(target * log_pi).sum_dim_intlist(-1, false, Kind::Float).sum_dim_intlist(1, false, Kind::Float) / has_target;
        let teacher = (ce * p.rho.narrow(0, 0, h)).mean(Kind::Float) * self.coef;
        match expectation {
            Some(e) if self.mode == Teacher::Add => PolicyLoss { loss: e.loss + teacher, ..e },
            Some(e) => PolicyLoss { loss: teacher, ..e },
            None => PolicyLoss { loss: teacher, entropy: f64::NAN, q_mean: f64::NAN },
        }
    }
}

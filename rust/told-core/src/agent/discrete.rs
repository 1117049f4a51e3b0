//! The TOLD world model in discrete action spaces (SPEC §3): Q for every action at once, the
//! TD target's expectation (or max) under pi, the exact discrete policy terms, and the world
//! model as the tree search sees it.

use tch::{Kind, Tensor};

use told_envs::Action;

use super::Learner;
use crate::math;
use crate::probe::StepProbe;
use crate::{Error, Result};
use crate::planner::DiscreteLatentModel;
use crate::world_model::{QParams, QReduce, WorldModel};

/// Q(z, a) for every action a, two random heads combined: `[..., latent] -> [..., n]`.
pub fn q_every_action(m: &WorldModel, z: &Tensor, reduce: QReduce, params: QParams, train: bool) -> Tensor {
    let n = m.action_dim;
    let mut shape = z.size();
    let latent = shape.pop().expect("a latent dim");
    let mut zs = shape.clone();
    zs.extend([n, latent]);
    let z_rep = z.unsqueeze(-2).expand(&zs, false);
    let mut ashape = shape.clone();
    ashape.extend([n, n]);
    let eye = Tensor::eye(n, (Kind::Float, z.device())).expand(&ashape, false);
    m.q(&z_rep, &eye, reduce, params, train).squeeze_dim(-1)
}

/// The TD target's value of z': `sum_a pi(a|z') Q_target(z', a)`, or its max over a, with the
/// two target heads combined by `heads` (TD-MPC2's minimum, or their mean).
/// `[..., latent] -> [..., 1]`.
pub fn next_value(m: &WorldModel, next_z: &Tensor, use_max: bool, heads: QReduce) -> Tensor {
    let q = q_every_action(m, next_z, heads, QParams::Target, false);
    if use_max {
        q.amax(-1, true)
    } else {
        (m.pi_probs(next_z) * q).sum_dim_intlist(-1, true, Kind::Float)
    }
}

/// The policy's expected Q and its entropy on (detached) latents: `(sum_a pi Q_avg [..., 1],
/// H(pi) [..., 1])`, exact and differentiable in pi's parameters (no sampling: the seed
/// paper's sampled one-hot action carried no gradient from Q).
pub fn policy_terms(m: &WorldModel, zs: &Tensor) -> (Tensor, Tensor) {
    let pi = m.pi(zs);
    let q = q_every_action(m, zs, QReduce::Avg, QParams::Detached, true);
    let probs = pi.probs.expect("a discrete model");
    ((probs * q).sum_dim_intlist(-1, true, Kind::Float), pi.entropy)
}

/// The model's side of a probe ([`crate::probe::StepProbe`]) for a batch of evaluation steps:
/// the network's value and prior at `obs`, and its one-step reward and next latent for the
/// `actions` taken against the encoding of `next_obs`. The search's fields are the network's
/// (root value = network value, policy = prior, no visits), for an agent that acts without one.
pub fn model_probe(learner: &Learner, obs: &[&[f32]], actions: &[Action], next_obs: &[&[f32]]) -> Result<Vec<StepProbe>> {
    let m = learner.model();
    let z = learner.encode(obs);
    let z_next = learner.encode(next_obs);
    let idx: Vec<i64> = actions
        .iter()
        .map(|a| match a {
            Action::Discrete(k) => Ok(*k as i64),
            Action::Continuous(_) => Err(Error::Config("a probe of a discrete agent got a continuous action".into())),
        })
        .collect::<Result<_>>()?;
    let (probs, v, r, err) = tch::no_grad(|| {
        let a = Tensor::from_slice(&idx).to_device(z.device());
        let (probs, v) = m.prior_and_value(&z);
        let (r, pred) = m.recurrent(&z, &a);
        let err = (pred - &z_next).square().mean_dim(-1, false, Kind::Float);
        (probs, v, r, err)
    });
    let to_vec = |t: Tensor| Vec::<f64>::try_from(t.to_kind(Kind::Double).flatten(0, -1)).map_err(Error::Torch);
    let (probs, v, r, err) = (to_vec(probs)?, to_vec(v)?, to_vec(r)?, to_vec(err)?);
    let n = m.action_dim as usize;
    Ok((0..obs.len())
        .map(|i| {
            let prior = probs[i * n..(i + 1) * n].to_vec();
            StepProbe { root_value: v[i], net_value: v[i], policy: prior.clone(), prior, visits: Vec::new(), q: Vec::new(), action: idx[i] as usize, reward_pred: r[i], latent_err: err[i] }
        })
        .collect())
}

/// The world model as MCTS sees it: edges give rewards from the parent's latent, leaves
/// are valued by `V(z) = sum_a pi(a|z) Q_avg(z, a)`.
impl DiscreteLatentModel for WorldModel {
    fn num_actions(&self) -> i64 {
        self.action_dim
    }

    fn recurrent(&self, z: &Tensor, a: &Tensor) -> (Tensor, Tensor) {
        let one_hot = a.one_hot(self.action_dim).to_kind(Kind::Float);
        let r = math::two_hot_inv(&self.reward_logits(z, &one_hot), &self.bins).squeeze_dim(-1);
        (r, self.next(z, &one_hot))
    }

    fn prior_and_value(&self, z: &Tensor) -> (Tensor, Tensor) {
        let probs = self.pi_probs(z);
        let q = q_every_action(self, z, QReduce::Avg, QParams::Online, false);
        let v = (&probs * q).sum_dim_intlist(-1, false, Kind::Float);
        (probs, v)
    }

    fn continuation(&self, z: &Tensor) -> Option<Tensor> {
        self.termination_logit(z).map(|l| (-l).sigmoid().squeeze_dim(-1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use tch::Device;

    fn model() -> WorldModel {
        let mut c = Config::preset("1").unwrap();
        c.apply(&["enc_dim=16", "mlp_dim=16", "latent_dim=8"]).unwrap();
        tch::manual_seed(3);
        let m = WorldModel::new(&c, 4, 3, true, Device::Cpu);
        // Give Q a non-trivial last layer (it starts at zero), so actions differ in value.
        tch::no_grad(|| {
            for p in m.qs.params() {
                let mut p = p.shallow_clone();
                let _ = p.g_add_(&(p.randn_like() * 0.5));
            }
        });
        m
    }

    fn pi_grad_norm(m: &WorldModel) -> f64 {
        m.pi.params().iter().map(|p| if p.grad().defined() { p.grad().square().sum(Kind::Float).double_value(&[]) } else { 0.0 }).sum::<f64>().sqrt()
    }

    #[test]
    fn the_policy_objective_has_a_gradient_from_q() {
        let m = model();
        let z = m.encode(&Tensor::randn([32, 4], (Kind::Float, Device::Cpu))).detach();
        // Ours: the exact expectation over actions; Q alone (no entropy) moves the policy.
        let (v, _h) = policy_terms(&m, &z);
        v.sum(Kind::Float).backward();
        let ours = pi_grad_norm(&m);
        assert!(ours > 1e-4, "the expected-Q objective must reach the policy: {ours}");
        for p in m.pi.params() {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
        // The seed's: Q of a sampled one-hot action carries no gradient to the policy.
        let a = m.pi(&z).action;
        let q = m.q(&z, &a, QReduce::Avg, QParams::Detached, false);
        let _ = q.sum(Kind::Float).f_backward();
        assert_eq!(pi_grad_norm(&m), 0.0);
    }

    #[test]
    fn q_every_action_equals_q_of_each_one_hot() {
        let m = model();
        let z = m.encode(&Tensor::randn([5, 4], (Kind::Float, Device::Cpu)));
        // With num_q = 2 both heads are drawn: the average does not depend on the draw.
        tch::manual_seed(11);
        let all = q_every_action(&m, &z, QReduce::Avg, QParams::Online, false);
        for a in 0..3 {
            tch::manual_seed(11);
            let one = Tensor::from_slice(&[a]).one_hot(3).to_kind(Kind::Float).expand([5, 3], false);
            let q = m.q(&z, &one, QReduce::Avg, QParams::Online, false).squeeze_dim(-1);
            let want = all.select(-1, a);
            let diff = ((&want - &q).abs() / (want.abs() + 1.0)).max().double_value(&[]);
            assert!(diff < 1e-5, "action {a}: relative difference {diff}");
        }
    }

    #[test]
    fn max_and_expectation_targets_bound_each_other() {
        let m = model();
        let z = m.encode(&Tensor::randn([16, 4], (Kind::Float, Device::Cpu)));
        tch::manual_seed(5);
        let e = next_value(&m, &z, false, QReduce::Min);
        tch::manual_seed(5);
        let mx = next_value(&m, &z, true, QReduce::Min);
        assert!((mx - e).min().double_value(&[]) >= -1e-5, "max over actions is at least the expectation");
    }

    #[test]
    fn the_mean_of_the_target_heads_bounds_their_minimum() {
        let m = model();
        // Make the two target heads differ, so the minimum is strictly below the mean somewhere.
        tch::no_grad(|| {
            for p in &m.q_target {
                let mut p = p.shallow_clone();
                let _ = p.g_add_(&(p.randn_like() * 0.5));
            }
        });
        let z = m.encode(&Tensor::randn([16, 4], (Kind::Float, Device::Cpu)));
        let lo = next_value(&m, &z, false, QReduce::Min);
        let avg = next_value(&m, &z, false, QReduce::Avg);
        let gap = &avg - &lo;
        assert!(gap.min().double_value(&[]) >= -1e-5, "the mean of two heads is at least their minimum");
        assert!(gap.max().double_value(&[]) > 1e-3, "and above it where the heads differ");
    }
}

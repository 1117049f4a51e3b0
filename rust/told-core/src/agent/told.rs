//! TOLD in discrete action spaces (SPEC §3): Q for every action at once, the TD target's
//! expectation (or max) under pi, the exact discrete policy objective, and the world model
//! as the tree search sees it.

use tch::{Kind, Tensor};

use crate::math;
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

/// The TD target's value of z': `sum_a pi(a|z') Q_target_min(z', a)`, or its max over a.
/// `[..., latent] -> [..., 1]`.
pub fn next_value(m: &WorldModel, next_z: &Tensor, use_max: bool) -> Tensor {
    let q = q_every_action(m, next_z, QReduce::Min, QParams::Target, false);
    if use_max {
        q.amax(-1, true)
    } else {
        let probs = m.pi(next_z).probs.expect("a discrete model");
        (probs * q).sum_dim_intlist(-1, true, Kind::Float)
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
        let probs = self.pi(z).probs.expect("a discrete model");
        let q = q_every_action(self, z, QReduce::Avg, QParams::Online, false);
        let v = (&probs * q).sum_dim_intlist(-1, false, Kind::Float);
        (probs, v)
    }
}

//! Planners over a learned latent model: MPPI (continuous actions) and, later, tree search.

pub mod mcts;
pub mod mppi;

use tch::Tensor;

/// What a planner needs of a world model. Every method takes a batch: `z` is `[N, latent]`,
/// `a` is `[N, action_dim]` (actions in [-1, 1]); all run without gradient.
pub trait LatentModel {
    /// The next latent `d(z, a)`: `[N, latent]`.
    fn next(&self, z: &Tensor, a: &Tensor) -> Tensor;
    /// The predicted reward `R(z, a)`, decoded to a scalar: `[N, 1]`.
    fn reward(&self, z: &Tensor, a: &Tensor) -> Tensor;
    /// An action sampled from the policy prior `pi(.|z)`: `[N, action_dim]`.
    fn pi_sample(&self, z: &Tensor) -> Tensor;
    /// `Q_avg(z, a)`: the mean of two randomly chosen Q heads, decoded: `[N, 1]`.
    fn q_avg(&self, z: &Tensor, a: &Tensor) -> Tensor;
    /// The probability that the episode goes on at latent `z` (reached by a transition),
    /// `[N, 1]`; `None` for a model without a termination head (episodes always go on).
    fn continuation(&self, _z: &Tensor) -> Option<Tensor> {
        None
    }
}

/// What the tree search needs of a world model with `n` discrete actions. Batched: `z` is
/// `[N, latent]`, `a` is `[N]` (Int64 action indices); all run without gradient.
pub trait DiscreteLatentModel {
    /// The number of actions n.
    fn num_actions(&self) -> i64;
    /// Expands edges (z, a): the reward `R(z, a)` `[N]` (computed from the parent's latent)
    /// and the child latent `d(z, a)` `[N, latent]`.
    fn recurrent(&self, z: &Tensor, a: &Tensor) -> (Tensor, Tensor);
    /// Evaluates latents: the prior pi(.|z) as probabilities `[N, n]` and the value
    /// V(z) = sum_a pi(a|z) Q_avg(z, a) `[N]`.
    fn prior_and_value(&self, z: &Tensor) -> (Tensor, Tensor);
    /// The probability `[N]` that the episode goes on at a child latent `z`; an edge into it
    /// is discounted by `discount * continuation`. `None` (the default): no termination head.
    fn continuation(&self, _z: &Tensor) -> Option<Tensor> {
        None
    }
}

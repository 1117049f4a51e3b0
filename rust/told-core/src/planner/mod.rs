//! Planners over a learned latent model: MPPI (continuous actions) and, later, tree search.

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
}

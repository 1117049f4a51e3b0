//! The random-policy baseline: uniform actions, no learning.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use told_envs::{Action, Space};

use super::{Agent, sample_space};

/// Acts uniformly at random in the action space, in training and in evaluation.
pub struct RandomAgent {
    space: Space,
    rng: ChaCha8Rng,
}

impl RandomAgent {
    pub fn new(space: Space, seed: u64) -> Self {
        RandomAgent { space, rng: ChaCha8Rng::seed_from_u64(seed) }
    }
}

impl Agent for RandomAgent {
    fn name(&self) -> &str {
        "random"
    }

    fn act(&mut self, obs: &[&[f32]], _t0: &[bool], _eval: bool) -> crate::Result<Vec<Action>> {
        Ok(obs.iter().map(|_| sample_space(&self.space, &mut self.rng)).collect())
    }
}

//! Agents: what acts in an environment and learns from what it sees.

mod random;
pub mod tdmpc2;
pub mod told;

pub use random::RandomAgent;
pub use tdmpc2::{AgentKind, TdMpc2};

use serde_json::Value;
use told_envs::{Action, Space};

/// One environment transition, as the training loop hands it to the agent.
#[derive(Clone, Debug)]
pub struct Transition<'a> {
    pub obs: &'a [f32],
    pub action: &'a Action,
    pub reward: f64,
    pub next_obs: &'a [f32],
    pub terminated: bool,
    pub truncated: bool,
}

/// An agent the training loop can drive.
pub trait Agent {
    /// The algorithm's name (`random`, `tdmpc2`, ...).
    fn name(&self) -> &str;
    /// One action per observation (one observation per environment); `t0[i]`: env i is at
    /// the first step of an episode. With `eval`, the deterministic action (planner mean,
    /// argmax); otherwise the exploring one. Evaluation passes the same envs in the same
    /// order at every step of an evaluation (finished ones included, their actions unused).
    fn act(&mut self, obs: &[&[f32]], t0: &[bool], eval: bool) -> crate::Result<Vec<Action>>;
    /// Called after every training-env step. A transition with a NaN or infinite value is an
    /// error ([`crate::Error::NonFiniteData`]), never stored.
    fn observe(&mut self, _t: &Transition<'_>) -> crate::Result<()> {
        Ok(())
    }
    /// Called once per training-env step after `observe`; returns metrics to log, if any.
    fn update(&mut self, _env_step: u64) -> crate::Result<Option<Value>> {
        Ok(None)
    }
    /// Writes the agent's whole state into `dir` (checkpoints).
    fn save(&self, _dir: &std::path::Path) -> crate::Result<()> {
        Ok(())
    }
    /// Restores a state written by `save`.
    fn load(&mut self, _dir: &std::path::Path) -> crate::Result<()> {
        Ok(())
    }
    /// The resolved configuration and derived values, for run.json.
    fn describe(&self) -> Value {
        Value::Null
    }
}

/// A uniformly random element of `space` (finite boxes: uniform in the bounds; infinite
/// bounds: a standard normal draw, as gymnasium's `Box.sample` does).
pub fn sample_space(space: &Space, rng: &mut impl rand::Rng) -> Action {
    match space {
        Space::Discrete { n } => Action::Discrete(rng.random_range(0..*n)),
        Space::Box { low, high, .. } => Action::Continuous(
            low.iter()
                .zip(high)
                .map(|(&l, &h)| {
                    if l.is_finite() && h.is_finite() {
                        (l + (h - l) * rng.random::<f64>()) as f32
                    } else {
                        let n: f64 = rng.sample(rand_distr::StandardNormal);
                        n.clamp(l, h) as f32
                    }
                })
                .collect(),
        ),
    }
}

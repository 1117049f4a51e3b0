//! Agents: what acts in an environment and learns from what it sees.
//!
//! The three TOLD agents are each a short composition of shared parts:
//!
//! | agent | learner | policy objective | actor |
//! |---|---|---|---|
//! | [`TdMpc2`] | [`Learner`] | [`objective::Gaussian`] (scaled entropy) | [`actor::MppiActor`] or [`actor::prior`] |
//! | [`Told`] (bare TOLD) | [`Learner`] | [`objective::Expectation`] | [`actor::prior`] |
//! | [`ToldZero`] | [`Learner`] (with search targets) | [`objective::SearchTeacher`] | [`actor::SearchActor`] |
//!
//! [`build`] makes the agent an algorithm names, for `told train`, `told bench` and Python.

/// The [`Agent`] methods a TOLD agent (a struct with a `learner` field) hands to its learner
/// unchanged: `save`, `describe`, `learner`.
macro_rules! learner_methods {
    () => {
        fn save(&self, dir: &std::path::Path) -> crate::Result<()> {
            self.learner.save(dir)
        }

        fn describe(&self) -> serde_json::Value {
            self.learner.describe()
        }

        fn learner(&self) -> Option<&crate::agent::Learner> {
            Some(&self.learner)
        }
    };
}

pub mod actor;
pub mod discrete;
pub mod learner;
pub mod objective;
mod random;
mod tdmpc2;
mod told;
mod told_zero;

pub use learner::{Learner, UpdateInfo};
pub use random::RandomAgent;
pub use tdmpc2::TdMpc2;
pub use told::Told;
pub use told_zero::ToldZero;

use serde_json::Value;
use tch::{Device, Tensor};
use told_envs::{Action, Space};

use crate::config::Resolved;
use crate::{Error, Result};

/// The algorithms, by the names `--algo` takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algo {
    /// Uniformly random actions.
    Random,
    /// TD-MPC2 (continuous actions).
    Tdmpc2,
    /// Bare TOLD (discrete actions, the policy alone).
    Told,
    /// TOLD-ZERO (discrete actions, tree search).
    ToldZero,
}

impl Algo {
    /// Every algorithm, by name.
    pub const ALL: [(&'static str, Algo); 4] = [("random", Algo::Random), ("tdmpc2", Algo::Tdmpc2), ("told", Algo::Told), ("told-zero", Algo::ToldZero)];

    pub fn name(self) -> &'static str {
        Algo::ALL.iter().find(|(_, a)| *a == self).map(|(n, _)| *n).expect("every algorithm is listed")
    }

    /// The algorithm called `name` (`told_zero` too); the error lists the names.
    pub fn parse(name: &str) -> Result<Algo> {
        let name = if name == "told_zero" { "told-zero" } else { name };
        Algo::ALL.iter().find(|(n, _)| *n == name).map(|(_, a)| *a).ok_or_else(|| {
            Error::Config(format!("unknown algorithm '{name}': use tdmpc2 (continuous actions), told or told-zero (discrete actions), or random"))
        })
    }

    /// Whether the algorithm acts in discrete action spaces (`None`: either).
    pub fn discrete(self) -> Option<bool> {
        match self {
            Algo::Random => None,
            Algo::Tdmpc2 => Some(false),
            Algo::Told | Algo::ToldZero => Some(true),
        }
    }
}

/// The learning agent `algo` names, for the task of `cfg` (not [`Algo::Random`], which needs
/// the action space: [`RandomAgent::new`]).
pub fn build(algo: Algo, cfg: Resolved, seed: u64, device: Device) -> Result<Box<dyn Agent + Send>> {
    Ok(match algo {
        Algo::Tdmpc2 => Box::new(TdMpc2::new(cfg, seed, device)?),
        Algo::Told => Box::new(Told::new(cfg, seed, device)?),
        Algo::ToldZero => Box::new(ToldZero::new(cfg, seed, device)?),
        Algo::Random => return Err(Error::Config("the random agent is built from the action space (RandomAgent::new)".into())),
    })
}

/// Action indices `[E]` as actions.
fn discrete_actions(idx: &Tensor) -> Result<Vec<Action>> {
    let idx = Vec::<i64>::try_from(idx.to_device(Device::Cpu)).map_err(Error::Torch)?;
    Ok(idx.into_iter().map(|a| Action::Discrete(a as usize)).collect())
}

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
    /// The learner of a TOLD agent (its config, counters, model).
    fn learner(&self) -> Option<&Learner> {
        None
    }
    /// Starts keeping what evaluation's acting sees, for [`Agent::probe`]; false for an
    /// agent that cannot be probed.
    fn enable_probe(&mut self) -> bool {
        false
    }
    /// After an evaluation step: for the envs `live` (indices into the last `act`'s batch),
    /// what that act saw at `obs` and the model's one-step prediction of the `actions` taken
    /// against the `next_obs` the envs returned (one entry per live env, in order).
    fn probe(&mut self, _live: &[usize], _obs: &[&[f32]], _actions: &[Action], _next_obs: &[&[f32]]) -> crate::Result<Vec<crate::probe::StepProbe>> {
        Err(crate::Error::Config(format!("{} cannot be probed", self.name())))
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

//! Bare TOLD (SPEC §3): TD-MPC2's world model and learner in a discrete action space, with
//! the discrete policy's exact expectation as its objective ([`Expectation`]), acting with
//! its categorical policy alone (the argmax of a sample; the mode in evaluation).

use std::path::Path;

use serde_json::Value;
use tch::Device;
use told_envs::Action;

use super::actor;
use super::learner::{Learner, UpdateInfo};
use super::objective::Expectation;
use super::{Agent, Transition};
use crate::config::Resolved;
use crate::{Error, Result};

/// The bare TOLD agent (discrete actions, no planning).
pub struct Told {
    learner: Learner,
    objective: Expectation,
}

impl Told {
    /// A fresh agent for a discrete task.
    pub fn new(cfg: Resolved, seed: u64, device: Device) -> Result<Self> {
        if !cfg.task().discrete {
            return Err(Error::Config("told needs discrete actions: use tdmpc2 for a continuous task".into()));
        }
        let objective = Expectation { td_target: cfg.config().td_target, td_heads: cfg.config().td_heads };
        Ok(Told { learner: Learner::new(cfg, seed, device, None)?, objective })
    }

    /// One update on a sampled batch.
    pub fn update_once(&mut self) -> Result<UpdateInfo> {
        self.learner.update_once(&self.objective)
    }
}

impl Agent for Told {
    fn name(&self) -> &str {
        "told"
    }

    fn act(&mut self, obs: &[&[f32]], _t0: &[bool], eval: bool) -> Result<Vec<Action>> {
        if let Some(random) = self.learner.seed_actions(obs.len(), eval) {
            return Ok(random);
        }
        let idx = actor::prior(&mut self.learner, obs, eval).argmax(-1, false);
        super::discrete_actions(&idx)
    }

    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        self.learner.observe(t, None)
    }

    fn update(&mut self, env_step: u64) -> Result<Option<Value>> {
        self.learner.update(env_step, &self.objective)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        self.learner.load(dir)
    }

    fn enable_probe(&mut self) -> bool {
        true
    }

    fn probe(&mut self, _live: &[usize], obs: &[&[f32]], actions: &[Action], next_obs: &[&[f32]]) -> Result<Vec<crate::probe::StepProbe>> {
        super::discrete::model_probe(&self.learner, obs, actions, next_obs)
    }

    learner_methods!();
}

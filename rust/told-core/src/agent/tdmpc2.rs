//! TD-MPC2 (SPEC §2): the TOLD world model trained on slices of H+1 observations
//! ([`Learner`]), the Gaussian policy with TD-MPC2's scaled entropy ([`Gaussian`]), acting
//! by MPPI over the latent model (`mpc = true`) or with the policy prior alone.
//!
//! Per env step: `act` (uniform random in the seed phase, then MPPI or the prior), `observe`
//! (the transition into the buffer), `update` (none in the seed phase, as many as seed steps
//! at its end, then `utd` per step, each a [`Learner::update_once`]).

use std::path::Path;

use serde_json::Value;
use tch::{Device, Kind, Tensor};
use told_envs::Action;

use super::actor::{self, MppiActor};
use super::learner::{Learner, UpdateInfo};
use super::objective::Gaussian;
use super::{Agent, Transition};
use crate::buffer::Batch;
use crate::config::Resolved;
use crate::world_model::WorldModel;
use crate::{Error, Result};

/// The TD-MPC2 agent (continuous actions in [-1, 1]^A).
pub struct TdMpc2 {
    learner: Learner,
    /// `None` when `mpc = false`: the policy prior acts.
    mppi: Option<MppiActor>,
}

impl TdMpc2 {
    /// A fresh agent for a continuous task.
    pub fn new(cfg: Resolved, seed: u64, device: Device) -> Result<Self> {
        if cfg.task().discrete {
            return Err(Error::Config("tdmpc2 needs continuous actions: use told or told-zero for a discrete task".into()));
        }
        let mpc = cfg.config().mpc;
        let learner = Learner::new(cfg, seed, device, None)?;
        let mppi = mpc.then(|| MppiActor::new(&learner));
        Ok(TdMpc2 { learner, mppi })
    }

    pub fn learner(&self) -> &Learner {
        &self.learner
    }

    /// The world model, to change its parameters (see [`Learner::model_mut`]).
    pub fn model_mut(&mut self) -> &mut WorldModel {
        self.learner.model_mut()
    }

    /// One update on a sampled batch.
    pub fn update_once(&mut self) -> Result<UpdateInfo> {
        self.learner.update_once(&Gaussian)
    }

    /// One update on `batch` ([`Learner::update_on`]).
    pub fn update_on(&mut self, batch: &Batch) -> Result<UpdateInfo> {
        self.learner.update_on(batch, &Gaussian)
    }

    /// MPPI's actions `[E, A]` (the prior's when `mpc = false`), past the seed phase.
    pub fn plan(&mut self, obs: &[&[f32]], t0: &[bool], eval: bool) -> Tensor {
        match &mut self.mppi {
            Some(mppi) => mppi.act(&mut self.learner, obs, t0, eval),
            None => self.prior(obs, eval),
        }
    }

    /// The policy prior's actions `[E, A]`.
    pub fn prior(&mut self, obs: &[&[f32]], eval: bool) -> Tensor {
        actor::prior(&mut self.learner, obs, eval)
    }
}

impl Agent for TdMpc2 {
    fn name(&self) -> &str {
        "tdmpc2"
    }

    fn act(&mut self, obs: &[&[f32]], t0: &[bool], eval: bool) -> Result<Vec<Action>> {
        if let Some(random) = self.learner.seed_actions(obs.len(), eval) {
            return Ok(random);
        }
        let a = self.plan(obs, t0, eval).to_device(Device::Cpu).to_kind(Kind::Float);
        let flat = Vec::<f32>::try_from(a.flatten(0, -1)).map_err(Error::Torch)?;
        Ok(flat.chunks(self.learner.resolved().task().action_dim).map(|c| Action::Continuous(c.to_vec())).collect())
    }

    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        self.learner.observe(t, None)
    }

    fn update(&mut self, env_step: u64) -> Result<Option<Value>> {
        self.learner.update(env_step, &Gaussian)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        self.learner.load(dir)?;
        if let Some(m) = &mut self.mppi {
            m.reset();
        }
        Ok(())
    }

    learner_methods!();
}

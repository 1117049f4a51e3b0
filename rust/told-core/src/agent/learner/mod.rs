//! The learner every TOLD agent shares (TD-MPC2's `_update`): the world model and its target
//! Q ensemble, the two optimisers, the running Q scale, the replay buffer, and the counters a
//! checkpoint keeps. One update is three steps, each named after TD-MPC2's code:
//!
//! 1. [`Learner::td_target`] (`_td_target`): `r + gamma (1 - terminated) V(z')`, with V from
//!    the target ensemble as the policy objective defines it ([`Objective::bootstrap`]);
//! 2. [`Learner::model_step`]: the latent rollout, the consistency, reward, value and
//!    termination losses, and one world-model optimiser step;
//! 3. [`Learner::policy_step`] (`update_pi`): the objective's loss on the detached latents and
//!    one policy optimiser step; then the target ensemble's Polyak step.
//!
//! The learner also keeps the CPU inference copy of the model ([`Learner::cpu_model`]) that
//! the tree search runs on, and drops it whenever the parameters change.

mod state;
mod update;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use tch::{Device, Tensor};
use told_envs::{Action, Space};

use super::objective::Objective;
use super::Transition;
use crate::buffer::{Batch, NStep, ReplayBuffer as Buffer};
use crate::config::{Config, Derived, Resolved};
use crate::eval::derive_seed;
use crate::inference::{FrozenModel, SearchModel};
use crate::optim::Adam;
use crate::world_model::WorldModel;
use crate::{Error, Result};

/// The losses and statistics of one update.
#[derive(Clone, Debug, Default)]
pub struct UpdateInfo {
    pub consistency_loss: f64,
    pub reward_loss: f64,
    pub value_loss: f64,
    pub termination_loss: f64,
    pub total_loss: f64,
    pub grad_norm: f64,
    pub pi_loss: f64,
    pub pi_grad_norm: f64,
    pub pi_entropy: f64,
    pub pi_scale: f64,
    /// Mean of the policy's Q at t = 0 (V for discrete agents).
    pub pi_q_mean: f64,
}

impl UpdateInfo {
    /// The row logged to train.jsonl.
    pub fn json(&self) -> Value {
        json!({
            "consistency_loss": self.consistency_loss, "reward_loss": self.reward_loss,
            "value_loss": self.value_loss, "termination_loss": self.termination_loss, "total_loss": self.total_loss, "grad_norm": self.grad_norm,
            "pi_loss": self.pi_loss, "pi_grad_norm": self.pi_grad_norm, "pi_entropy": self.pi_entropy,
            "pi_scale": self.pi_scale, "pi_q_mean": self.pi_q_mean,
        })
    }
}

/// A batch as tensors: `obs` `[H+1, B, obs]`, `action` `[H, B, A]`, `reward` and `terminated`
/// `[H, B, 1]`, and the batch it came from (n-step fields, search targets).
pub struct BatchTensors<'a> {
    pub obs: Tensor,
    pub action: Tensor,
    pub reward: Tensor,
    pub terminated: Tensor,
    pub batch: &'a Batch,
}

/// The world model, its optimisers, the replay buffer and the update counters.
pub struct Learner {
    cfg: Resolved,
    model: WorldModel,
    optim: Adam,
    pi_optim: Adam,
    /// The running scale S of Q values in the policy loss (TD-MPC2's `RunningScale`).
    scale: f64,
    buffer: Buffer,
    seed: u64,
    /// Updates made so far.
    updates: u64,
    /// Random draws made so far (each act and update reseeds libtorch from it).
    draws: u64,
    /// Fractional updates owed (utd not an integer).
    update_credit: f64,
    env_steps: u64,
    episode_open: bool,
    device: Device,
    /// The CPU inference copy of the model, made on demand and dropped at every change.
    cpu_model: Option<FrozenModel>,
}

impl Learner {
    /// A fresh learner. `aux_dim`: per-transition targets stored beside each transition
    /// (the search policy, for the search teacher).
    pub fn new(cfg: Resolved, seed: u64, device: Device, aux_dim: Option<usize>) -> Result<Self> {
        let c = cfg.config();
        let task = *cfg.task();
        tch::manual_seed(derive_seed(&[seed, 0]) as i64);
        let model = WorldModel::new(c, task.obs_dim as i64, task.action_dim as i64, task.discrete, device);
        let optim = Adam::new(
            vec![
                (shallow(model.encoder.params()), c.lr * c.enc_lr_scale),
                (
                    [model.dynamics.params(), model.reward.params(), model.qs.params()]
                        .into_iter()
                        .chain(model.termination.as_ref().map(|t| t.params()))
                        .flat_map(shallow)
                        .collect(),
                    c.lr,
                ),
            ],
            1e-8,
        );
        let pi_optim = Adam::new(vec![(shallow(model.pi.params()), c.lr)], 1e-5);
        let buffer = match aux_dim {
            Some(n) => Buffer::with_aux(task.obs_dim, task.action_dim, n, c.buffer_size as usize)?,
            None => Buffer::new(task.obs_dim, task.action_dim, c.buffer_size as usize)?,
        };
        Ok(Learner {
            cfg,
            model,
            optim,
            pi_optim,
            scale: 1.0,
            buffer,
            seed,
            updates: 0,
            draws: 0,
            update_credit: 0.0,
            env_steps: 0,
            episode_open: false,
            device,
            cpu_model: None,
        })
    }

    pub fn resolved(&self) -> &Resolved {
        &self.cfg
    }

    fn config(&self) -> &Config {
        self.cfg.config()
    }

    pub fn derived(&self) -> &Derived {
        self.cfg.derived()
    }

    pub fn model(&self) -> &WorldModel {
        &self.model
    }

    /// The model, to change its parameters: the CPU copy is dropped (remade at its next use).
    pub fn model_mut(&mut self) -> &mut WorldModel {
        self.cpu_model = None;
        &mut self.model
    }

    /// The CPU inference copy of the current parameters ([`crate::inference`]).
    pub fn cpu_model(&mut self) -> &FrozenModel {
        self.cpu_model.get_or_insert_with(|| FrozenModel::new(&self.model))
    }

    /// The model the tree search runs on: the CPU copy on the CPU, the libtorch model elsewhere.
    pub fn search_model(&mut self) -> &dyn SearchModel {
        if self.device == Device::Cpu { self.cpu_model() } else { &self.model }
    }

    pub fn buffer(&self) -> &Buffer {
        &self.buffer
    }

    pub fn updates(&self) -> u64 {
        self.updates
    }

    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// The running scale S of the policy loss's Q values (TD-MPC2's `RunningScale`).
    pub fn q_scale(&self) -> f64 {
        self.scale
    }

    /// The seed of collection noise that `explore_hold` holds: the same for every env step of
    /// one block of `explore_hold` steps (`tag` tells the noises apart), from the run seed and
    /// the env step, so a resumed run draws what an uninterrupted one would.
    pub fn held_noise_seed(&self, tag: u64) -> u64 {
        derive_seed(&[self.seed, tag, self.env_steps / self.config().explore_hold.max(1)])
    }

    /// Reseeds libtorch's generator for the next random draw, from the run seed and a
    /// counter kept in checkpoints, so a resumed run draws what an uninterrupted one would.
    pub fn reseed(&mut self) -> u64 {
        self.draws += 1;
        let s = derive_seed(&[self.seed, 1, self.draws]);
        tch::manual_seed(s as i64);
        s
    }

    /// The latents of a batch of observations (no gradient): `[E, latent]`.
    pub fn encode(&self, obs: &[&[f32]]) -> Tensor {
        let flat: Vec<f32> = obs.iter().flat_map(|o| o.iter().copied()).collect();
        let o = Tensor::from_slice(&flat).reshape([obs.len() as i64, self.cfg.task().obs_dim as i64]).to_device(self.device);
        tch::no_grad(|| self.model.encode(&o))
    }

    /// Uniform random actions while collecting in the seed phase (`None` after it, and in
    /// evaluation): uniform over the actions, or in [-1, 1]^A.
    pub fn seed_actions(&self, n: usize, eval: bool) -> Option<Vec<Action>> {
        if eval || self.env_steps >= self.derived().seed_steps {
            return None;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.held_noise_seed(2));
        let task = self.cfg.task();
        let space = if task.discrete { Space::Discrete { n: task.action_dim } } else { Space::uniform_box(-1.0, 1.0, &[task.action_dim]) };
        Some((0..n).map(|_| super::sample_space(&space, &mut rng)).collect())
    }

    /// Stores one training-env transition (`aux`: its stored target, for a buffer with one).
    pub fn observe(&mut self, t: &Transition<'_>, aux: Option<&[f32]>) -> Result<()> {
        check_finite(t, self.env_steps + 1)?;
        if !self.episode_open {
            self.buffer.start_episode(t.obs)?;
            self.episode_open = true;
        }
        let one_hot;
        let a: &[f32] = match t.action {
            Action::Continuous(a) => a,
            Action::Discrete(i) => {
                one_hot = (0..self.cfg.task().action_dim).map(|k| if k == *i { 1.0 } else { 0.0 }).collect::<Vec<f32>>();
                &one_hot
            }
        };
        match aux {
            Some(aux) => self.buffer.push_with_aux(a, t.reward as f32, t.next_obs, t.terminated, aux)?,
            None => self.buffer.push(a, t.reward as f32, t.next_obs, t.terminated)?,
        }
        if t.terminated || t.truncated {
            self.episode_open = false;
        }
        self.env_steps += 1;
        Ok(())
    }

    /// The updates owed after env step `env_step`, made with `objective`: none in the seed
    /// phase, as many as seed steps at its end, then `utd` per step. Returns the last logged
    /// update's row.
    pub fn update(&mut self, env_step: u64, objective: &dyn Objective) -> Result<Option<Value>> {
        let seed_steps = self.derived().seed_steps;
        let n = if env_step < seed_steps {
            0
        } else if env_step == seed_steps {
            seed_steps
        } else {
            self.update_credit += self.config().utd;
            let n = self.update_credit.floor();
            self.update_credit -= n;
            n as u64
        };
        let mut last = None;
        for _ in 0..n {
            let info = self.update_once(objective)?;
            if self.updates.is_multiple_of(self.config().log_every) {
                let mut v = info.json();
                v["updates"] = json!(self.updates);
                last = Some(v);
            }
        }
        Ok(last)
    }

    /// One update on a batch sampled from the buffer (TD-MPC2's `update(buffer)`).
    pub fn update_once(&mut self, objective: &dyn Objective) -> Result<UpdateInfo> {
        let seed = self.reseed();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = self.config();
        let (h, b) = (c.horizon as usize, c.batch_size as usize);
        let nstep = (c.td_steps > 1).then_some(NStep { steps: c.td_steps as usize, discount: self.derived().discount });
        let mut batch = Batch::default();
        self.buffer.sample_nstep_into(b, h, nstep, &mut rng, &mut batch)?;
        self.update_on(&batch, objective)
    }

    /// The resolved configuration and derived values, for run.json.
    pub fn describe(&self) -> Value {
        json!({"config": self.config(), "derived": self.derived(), "num_params": self.model.num_params()})
    }
}

/// Refuses a transition with a non-finite observation, next observation, reward or action
/// (`step`: its 1-based env step), before anything of it is stored.
fn check_finite(t: &Transition<'_>, step: u64) -> Result<()> {
    let bad = |what: &str, value: f64| Err(Error::NonFiniteData { env: String::new(), what: what.to_string(), value, step });
    for (name, xs) in [("observation", t.obs), ("next observation", t.next_obs)] {
        if let Some(i) = xs.iter().position(|x| !x.is_finite()) {
            return bad(&format!("{name}[{i}]"), xs[i] as f64);
        }
    }
    if !t.reward.is_finite() {
        return bad("reward", t.reward);
    }
    if let Action::Continuous(a) = t.action
        && let Some(i) = a.iter().position(|x| !x.is_finite())
    {
        return bad(&format!("action[{i}]"), a[i] as f64);
    }
    Ok(())
}

/// Handles sharing the storage of `params` (what an optimiser updates in place).
fn shallow(params: &[Tensor]) -> Vec<Tensor> {
    params.iter().map(Tensor::shallow_clone).collect()
}

//! One update (TD-MPC2's `_update`): the TD targets, the world model's step, the policy's step.

use tch::{Kind, Tensor};

use super::{BatchTensors, Learner, UpdateInfo};
use crate::agent::objective::{Objective, PolicyInputs};
use crate::buffer::Batch;
use crate::{draws, math};
use crate::world_model::QParams;
use crate::{Error, Result};

/// The world model's losses of one update, and the gradient norm of its step.
struct ModelStep {
    consistency: f64,
    reward: f64,
    value: f64,
    termination: f64,
    total: f64,
    grad_norm: f64,
}

impl Learner {
    /// One update on `batch` (TD-MPC2's `_update`), which holds `horizon + 1` observations
    /// and `horizon` transitions of `batch_size` slices (and the n-step fields when
    /// `td_steps > 1`). Its random draws go through [`crate::draws`]; the TD targets are
    /// noted there as `td_target` `[H, B, 1]`.
    pub fn update_on(&mut self, batch: &Batch, objective: &dyn Objective) -> Result<UpdateInfo> {
        let (h, b) = (self.config().horizon, self.config().batch_size);
        if (batch.horizon, batch.batch) != (h as usize, b as usize) {
            return Err(Error::Config(format!("update_on: a batch of {} slices of horizon {}, the config has {b} and {h}", batch.batch, batch.horizon)));
        }
        let bt = self.tensors(batch);
        let (next_z, td) = self.td_target(&bt, objective);
        let (model, zs) = self.model_step(&bt, &next_z, &td)?;
        let pi = self.policy_step(&bt, &zs, objective)?;
        let tau = self.config().tau;
        self.model.soft_update_target(tau);
        self.cpu_model = None;
        self.updates += 1;
        Ok(UpdateInfo {
            consistency_loss: model.consistency,
            reward_loss: model.reward,
            value_loss: model.value,
            termination_loss: model.termination,
            total_loss: model.total,
            grad_norm: model.grad_norm,
            pi_loss: pi.0,
            pi_grad_norm: pi.1,
            pi_entropy: pi.2,
            pi_scale: self.scale,
            pi_q_mean: pi.3,
        })
    }

    fn tensors<'a>(&self, batch: &'a Batch) -> BatchTensors<'a> {
        let (h, b) = (self.config().horizon, self.config().batch_size);
        let task = self.cfg.task();
        let t = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).reshape(shape).to_device(self.device);
        BatchTensors {
            obs: t(&batch.obs, &[h + 1, b, task.obs_dim as i64]),
            action: t(&batch.action, &[h, b, task.action_dim as i64]),
            reward: t(&batch.reward, &[h, b, 1]),
            terminated: t(&batch.terminated, &[h, b, 1]),
            batch,
        }
    }

    /// TD-MPC2's `_td_target` (no gradient): the latents of the next observations `[H, B,
    /// latent]`, and the TD targets `[H, B, 1]`, one-step `r + gamma (1 - terminated) V(z')`
    /// or n-step `sum_k gamma^k r_k + w V(z_boot)`, V from the target ensemble.
    pub fn td_target(&self, bt: &BatchTensors<'_>, objective: &dyn Objective) -> (Tensor, Tensor) {
        let (c, m) = (self.config(), &self.model);
        let (h, b) = (c.horizon, c.batch_size);
        let t = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).reshape(shape).to_device(self.device);
        tch::no_grad(|| {
            let next_z = m.encode(&bt.obs.narrow(0, 1, h));
            let (boot_z, returns, weight) = if c.td_steps > 1 {
                let obs_dim = self.cfg.task().obs_dim as i64;
                (m.encode(&t(&bt.batch.boot_obs, &[h, b, obs_dim])), t(&bt.batch.nstep_reward, &[h, b, 1]), t(&bt.batch.boot_discount, &[h, b, 1]))
            } else {
                (next_z.shallow_clone(), bt.reward.shallow_clone(), (&bt.terminated * -1.0 + 1.0) * self.derived().discount)
            };
            let td: Tensor = returns + weight * objective.bootstrap(m, &boot_z);
            draws::note("td_target", &td);
            (next_z, td)
        })
    }

    /// The latent rollout `z_0 = h(s_0)`, `z_{t+1} = d(z_t, a_t)` and the world model's
    /// losses (consistency to `next_z`, reward and value soft cross-entropies to the rewards
    /// and `td`, termination), rho^t-weighted, then one optimiser step. Returns the losses and
    /// the detached latents `[H+1, B, latent]` for the policy step.
    fn model_step(&mut self, bt: &BatchTensors<'_>, next_z: &Tensor, td: &Tensor) -> Result<(ModelStep, Tensor)> {
        let (c, m, dev) = (self.cfg.config(), &self.model, self.device);
        let (h, b) = (c.horizon, c.batch_size);
        let rho: Vec<f64> = (0..h).map(|i| c.rho.powi(i as i32)).collect();
        let rho_h = Tensor::from_slice(&rho).to_kind(Kind::Float).to_device(dev);
        let mut z = m.encode(&bt.obs.get(0));
        let mut zs = vec![z.shallow_clone()];
        let mut consistency = Tensor::zeros([], (Kind::Float, dev));
        for i in 0..h {
            z = m.next(&z, &bt.action.get(i));
            consistency += (&z - next_z.get(i)).square().mean(Kind::Float) * rho[i as usize];
            zs.push(z.shallow_clone());
        }
        let zs = Tensor::stack(&zs, 0);
        let z_h = zs.narrow(0, 0, h);
        let q_logits = m.q_all(&z_h, &bt.action, QParams::Online, true);
        let r_logits = m.reward_logits(&z_h, &bt.action);
        let nq = q_logits.size()[0];
        let reward_loss = (math::soft_ce(&r_logits, &bt.reward, &m.bins).mean_dim(&[1i64, 2][..], false, Kind::Float) * &rho_h).sum(Kind::Float) / h as f64;
        let td_q = td.unsqueeze(0).expand([nq, h, b, 1], false);
        let value_loss = (math::soft_ce(&q_logits, &td_q, &m.bins).mean_dim(&[2i64, 3][..], false, Kind::Float) * rho_h.unsqueeze(0)).sum(Kind::Float) / (h * nq) as f64;
        // Episodic tasks: P(terminated) at the latents the dynamics reached, against the flags.
        let termination_loss = match m.termination_logit(&zs.narrow(0, 1, h)) {
            Some(logit) => logit.binary_cross_entropy_with_logits::<Tensor>(&bt.terminated, None, None, tch::Reduction::Mean),
            None => Tensor::zeros([], (Kind::Float, dev)),
        };
        let consistency = consistency / h as f64;
        let total = &consistency * c.consistency_coef + &reward_loss * c.reward_coef + &value_loss * c.value_coef + &termination_loss * c.termination_coef;
        let parts = [("consistency", &consistency), ("reward", &reward_loss), ("value", &value_loss), ("termination", &termination_loss)];
        let total_v = finite_loss(&total, &parts, self.env_steps)?;
        self.optim.zero_grad();
        total.backward();
        let grad_norm = self.optim.clip_grad_norm(self.cfg.config().grad_clip_norm);
        self.optim.step();
        let losses = ModelStep {
            consistency: consistency.double_value(&[]),
            reward: reward_loss.double_value(&[]),
            value: value_loss.double_value(&[]),
            termination: termination_loss.double_value(&[]),
            total: total_v,
            grad_norm,
        };
        Ok((losses, zs.detach()))
    }

    /// TD-MPC2's `update_pi`: the objective's loss on the detached latents `zs`, and one
    /// policy optimiser step. Returns (loss, gradient norm, entropy, mean policy Q at t = 0).
    fn policy_step(&mut self, bt: &BatchTensors<'_>, zs: &Tensor, objective: &dyn Objective) -> Result<(f64, f64, f64, f64)> {
        let c = self.cfg.config();
        let rho: Vec<f64> = (0..=c.horizon).map(|i| c.rho.powi(i as i32)).collect();
        let mut inputs = PolicyInputs {
            model: &self.model,
            cfg: c,
            zs,
            rho: Tensor::from_slice(&rho).to_kind(Kind::Float).to_device(self.device),
            batch: bt,
            scale: &mut self.scale,
            logged: (self.updates + 1).is_multiple_of(c.log_every),
        };
        let out = objective.policy_loss(&mut inputs);
        let loss_v = out.loss.double_value(&[]);
        if !loss_v.is_finite() {
            return Err(Error::NonFinite { loss: "policy".into(), value: loss_v, step: self.env_steps });
        }
        self.pi_optim.zero_grad();
        out.loss.backward();
        let grad_norm = self.pi_optim.clip_grad_norm(c.grad_clip_norm);
        self.pi_optim.step();
        Ok((loss_v, grad_norm, out.entropy, out.q_mean))
    }
}

/// The total loss's value; a non-finite one is an error naming the first non-finite part.
fn finite_loss(total: &Tensor, parts: &[(&str, &Tensor)], step: u64) -> Result<f64> {
    let total_v = total.double_value(&[]);
    if total_v.is_finite() {
        return Ok(total_v);
    }
    let (name, v) = parts.iter().map(|(n, t)| (*n, t.double_value(&[]))).find(|(_, v)| !v.is_finite()).unwrap_or(("total", total_v));
    Err(Error::NonFinite { loss: name.to_string(), value: v, step })
}


//! TD-MPC2 (SPEC §2): the TOLD world model trained on slices of H+1 observations, acting by
//! MPPI over the latent model (`mpc = true`) or with the policy prior alone; and the same
//! agent in discrete action spaces (SPEC §3): "bare TOLD", acting with its categorical
//! policy, and TOLD-ZERO, acting by tree search over the latent model.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use tch::{Device, Kind, Tensor};
use told_envs::{Action, Space};

use super::{Agent, Transition};
use crate::buffer::{Batch, NStep, ReplayBuffer as Buffer};
use crate::config::{Config, Derived};
use crate::draws;
use crate::eval::derive_seed;
use crate::frozen::FrozenModel;
use crate::math;
use crate::optim::Adam;
use crate::planner::mcts::{self, GumbelConfig, QNorm, SearchConfig, SearchKind};
use crate::planner::mppi::{Mppi, MppiConfig};
use crate::world_model::{QParams, QReduce, WorldModel};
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
    fn json(&self) -> Value {
        json!({
            "consistency_loss": self.consistency_loss, "reward_loss": self.reward_loss,
            "value_loss": self.value_loss, "termination_loss": self.termination_loss, "total_loss": self.total_loss, "grad_norm": self.grad_norm,
            "pi_loss": self.pi_loss, "pi_grad_norm": self.pi_grad_norm, "pi_entropy": self.pi_entropy,
            "pi_scale": self.pi_scale, "pi_q_mean": self.pi_q_mean,
        })
    }
}

/// The TD-MPC2 agent (continuous actions in [-1, 1]^A).
pub struct TdMpc2 {
    pub cfg: Config,
    pub derived: Derived,
    /// The world model. Its parameters change in [`TdMpc2::update`] and `load`; code that
    /// changes them otherwise must call [`TdMpc2::model_changed`] before the next search.
    pub model: WorldModel,
    optim: Adam,
    pi_optim: Adam,
    /// The running scale S of Q values in the policy loss.
    scale: f64,
    pub buffer: Buffer,
    mppi_train: Mppi,
    mppi_eval: Mppi,
    seed: u64,
    /// Updates made so far.
    pub updates: u64,
    /// Random draws made so far (each act and update reseeds libtorch from it).
    draws: u64,
    /// Fractional updates owed (utd not an integer).
    update_credit: f64,
    env_steps: u64,
    episode_open: bool,
    obs_dim: i64,
    action_dim: i64,
    device: Device,
    /// Which agent this is: tdmpc2, told or told-zero.
    kind: AgentKind,
    /// TOLD-ZERO: the policy target of the last training-env search, stored with its transition.
    last_search_policy: Option<Vec<f32>>,
    /// TOLD-ZERO on the CPU: the frozen copy of the model the search runs on, and the update
    /// count it was copied at.
    frozen: Option<(u64, FrozenModel)>,
}

/// The three agents one implementation serves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AgentKind {
    /// Continuous actions, MPPI or the policy prior.
    Tdmpc2,
    /// Discrete actions, the categorical policy alone (the paper's "bare TOLD").
    Told,
    /// Discrete actions, tree search over the latent model.
    ToldZero,
}

impl AgentKind {
    pub fn name(self) -> &'static str {
        match self {
            AgentKind::Tdmpc2 => "tdmpc2",
            AgentKind::Told => "told",
            AgentKind::ToldZero => "told-zero",
        }
    }
    fn discrete(self) -> bool {
        self != AgentKind::Tdmpc2
    }
}

impl TdMpc2 {
    /// A fresh agent for a task with `obs_dim` observations, `action_dim` actions and
    /// episodes of `episode_length` steps.
    pub fn new(cfg: Config, obs_dim: usize, action_dim: usize, episode_length: usize, seed: u64, device: Device) -> Result<Self> {
        Self::build(AgentKind::Tdmpc2, cfg, obs_dim, action_dim, episode_length, seed, device)
    }

    /// The discrete-action agent (`AgentKind::Told` or `AgentKind::ToldZero`) over `n_actions` actions.
    pub fn new_discrete(kind: AgentKind, cfg: Config, obs_dim: usize, n_actions: usize, episode_length: usize, seed: u64, device: Device) -> Result<Self> {
        assert!(kind.discrete(), "new_discrete takes told or told-zero");
        Self::build(kind, cfg, obs_dim, n_actions, episode_length, seed, device)
    }

    fn build(kind: AgentKind, cfg: Config, obs_dim: usize, action_dim: usize, episode_length: usize, seed: u64, device: Device) -> Result<Self> {
        cfg.validate()?;
        if kind == AgentKind::ToldZero && cfg.visit_temperature_steps == 0 && cfg.visit_temperature_start != cfg.visit_temperature_end {
            return Err(Error::Config(format!(
                "visit_temperature_steps = 0 means the run's length, which this agent was not told (the temperature anneals from {} to {}): \
                 resolve the config with Config::resolve_run(steps) (told train does; in Python pass total_steps=) or set visit_temperature_steps",
                cfg.visit_temperature_start, cfg.visit_temperature_end
            )));
        }
        let derived = cfg.derive(episode_length, if kind.discrete() { 1 } else { action_dim });
        tch::manual_seed(derive_seed(&[seed, 0]) as i64);
        let model = WorldModel::new(&cfg, obs_dim as i64, action_dim as i64, kind.discrete(), device);
        let optim = Adam::new(
            vec![
                (shallow(model.encoder.params()), cfg.lr * cfg.enc_lr_scale),
                (
                    [model.dynamics.params(), model.reward.params(), model.qs.params()]
                        .into_iter()
                        .chain(model.termination.as_ref().map(|t| t.params()))
                        .flat_map(shallow)
                        .collect(),
                    cfg.lr,
                ),
            ],
            1e-8,
        );
        let pi_optim = Adam::new(vec![(shallow(model.pi.params()), cfg.lr)], 1e-5);
        let mppi_cfg = MppiConfig::from_config(&cfg, &derived);
        let buffer = if kind == AgentKind::ToldZero {
            Buffer::with_aux(obs_dim, action_dim, action_dim, cfg.buffer_size as usize)?
        } else {
            Buffer::new(obs_dim, action_dim, cfg.buffer_size as usize)?
        };
        Ok(TdMpc2 {
            mppi_train: Mppi::new(mppi_cfg.clone()),
            mppi_eval: Mppi::new(mppi_cfg),
            cfg,
            derived,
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
            obs_dim: obs_dim as i64,
            action_dim: action_dim as i64,
            device,
            kind,
            last_search_policy: None,
            frozen: None,
        })
    }

    /// Reseeds libtorch's generator for the next random draw, from the run seed and a
    /// counter kept in checkpoints, so a resumed run draws what an uninterrupted one would.
    fn reseed(&mut self) -> u64 {
        self.draws += 1;
        let s = derive_seed(&[self.seed, 1, self.draws]);
        tch::manual_seed(s as i64);
        s
    }

    fn obs_tensor(&self, obs: &[&[f32]]) -> Tensor {
        let flat: Vec<f32> = obs.iter().flat_map(|o| o.iter().copied()).collect();
        Tensor::from_slice(&flat).reshape([obs.len() as i64, self.obs_dim]).to_device(self.device)
    }

    /// One gradient update of the world model and the policy on a sampled batch
    /// (TD-MPC2's `update(buffer)`).
    pub fn update_once(&mut self) -> Result<UpdateInfo> {
        let seed = self.reseed();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (h, b) = (self.cfg.horizon, self.cfg.batch_size);
        let nstep = (self.cfg.td_steps > 1).then_some(NStep { steps: self.cfg.td_steps as usize, discount: self.derived.discount });
        let mut batch = Batch::default();
        self.buffer.sample_nstep_into(b as usize, h as usize, nstep, &mut rng, &mut batch)?;
        self.update_on(&batch)
    }

    /// One gradient update on `batch` (TD-MPC2's `_update`): the TD targets (`_td_target`),
    /// the world-model losses and step, the policy step (`update_pi`) and the target Polyak
    /// step. The batch holds `horizon + 1` observations and `horizon` transitions of
    /// `batch_size` slices (and the n-step fields when `td_steps > 1`). Its random draws go
    /// through [`crate::draws`]; the TD targets are noted there as `td_target` `[H, B, 1]`.
    pub fn update_on(&mut self, batch: &Batch) -> Result<UpdateInfo> {
        let (h, b) = (self.cfg.horizon, self.cfg.batch_size);
        if (batch.horizon, batch.batch) != (h as usize, b as usize) {
            return Err(Error::Config(format!("update_on: a batch of {} slices of horizon {}, the config has {b} and {h}", batch.batch, batch.horizon)));
        }
        let gamma = self.derived.discount;
        let nstep = self.cfg.td_steps > 1;
        let dev = self.device;
        let t = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).reshape(shape).to_device(dev);
        let obs = t(&batch.obs, &[h + 1, b, self.obs_dim]);
        let action = t(&batch.action, &[h, b, self.action_dim]);
        let reward = t(&batch.reward, &[h, b, 1]);
        let terminated = t(&batch.terminated, &[h, b, 1]);
        let m = &self.model;

        // Targets: next latents, and TD targets from the target ensemble: one-step
        // r + gamma (1 - terminated) V(z'), or n-step sum_k gamma^k r_k + w V(z_boot).
        let (next_z, td) = tch::no_grad(|| {
            let next_z = m.encode(&obs.narrow(0, 1, h));
            let (boot_z, returns, weight) = if nstep {
                (m.encode(&t(&batch.boot_obs, &[h, b, self.obs_dim])), t(&batch.nstep_reward, &[h, b, 1]), t(&batch.boot_discount, &[h, b, 1]))
            } else {
                (next_z.shallow_clone(), reward.shallow_clone(), (&terminated * -1.0 + 1.0) * gamma)
            };
            let q = if m.discrete {
                super::told::next_value(m, &boot_z, self.cfg.td_target == "max")
            } else {
                let a = m.pi(&boot_z).action;
                m.q(&boot_z, &a, QReduce::Min, QParams::Target, false)
            };
            let td: Tensor = returns + weight * q;
            draws::note("td_target", &td);
            (next_z, td)
        });

        // Latent rollout and the world-model losses.
        let rho: Vec<f64> = (0..=h).map(|i| self.cfg.rho.powi(i as i32)).collect();
        let rho_h = Tensor::from_slice(&rho[..h as usize]).to_kind(Kind::Float).to_device(dev);
        let mut z = m.encode(&obs.get(0));
        let mut zs = vec![z.shallow_clone()];
        let mut consistency = Tensor::zeros([], (Kind::Float, dev));
        for i in 0..h {
            z = m.next(&z, &action.get(i));
            consistency += (&z - next_z.get(i)).square().mean(Kind::Float) * rho[i as usize];
            zs.push(z.shallow_clone());
        }
        let zs = Tensor::stack(&zs, 0);
        let z_h = zs.narrow(0, 0, h);
        let q_logits = m.q_all(&z_h, &action, QParams::Online, true);
        let r_logits = m.reward_logits(&z_h, &action);
        let nq = q_logits.size()[0];
        let reward_loss = (math::soft_ce(&r_logits, &reward, &m.bins).mean_dim(&[1i64, 2][..], false, Kind::Float) * &rho_h).sum(Kind::Float) / h as f64;
        let td_q = td.unsqueeze(0).expand([nq, h, b, 1], false);
        let value_loss = (math::soft_ce(&q_logits, &td_q, &m.bins).mean_dim(&[2i64, 3][..], false, Kind::Float) * rho_h.unsqueeze(0)).sum(Kind::Float) / (h * nq) as f64;
        // Episodic tasks: P(terminated) at the latents the dynamics reached, against the flags.
        let termination_loss = match m.termination_logit(&zs.narrow(0, 1, h)) {
            Some(logit) => logit.binary_cross_entropy_with_logits::<Tensor>(&terminated, None, None, tch::Reduction::Mean),
            None => Tensor::zeros([], (Kind::Float, dev)),
        };
        let consistency = consistency / h as f64;
        let total = &consistency * self.cfg.consistency_coef
            + &reward_loss * self.cfg.reward_coef
            + &value_loss * self.cfg.value_coef
            + &termination_loss * self.cfg.termination_coef;
        let total_v = total.double_value(&[]);
        if !total_v.is_finite() {
            let (name, v) = [("consistency", &consistency), ("reward", &reward_loss), ("value", &value_loss), ("termination", &termination_loss)]
                .iter()
                .map(|(n, t)| (*n, t.double_value(&[])))
                .find(|(_, v)| !v.is_finite())
                .unwrap_or(("total", total_v));
            return Err(Error::NonFinite { loss: name.to_string(), value: v, step: self.env_steps });
        }
        self.optim.zero_grad();
        total.backward();
        let grad_norm = self.optim.clip_grad_norm(self.cfg.grad_clip_norm);
        self.optim.step();

        // Policy update on detached latents, Q from the detached ensemble.
        let m = &self.model;
        let zs = zs.detach();
        let teacher_mode = if self.kind == AgentKind::ToldZero { self.cfg.search_teacher.as_str() } else { "none" };
        let rho_pi = Tensor::from_slice(&rho).to_kind(Kind::Float).to_device(dev);
        // The TD-MPC2 objective. When the search teacher replaces it, it is computed only on
        // the updates that are logged (for pi_q_mean and the entropy), and the scale is not
        // updated (nothing uses it then).
        let logged = (self.updates + 1).is_multiple_of(self.cfg.log_every);
        let td_mpc2 = (teacher_mode != "replace" || logged).then(|| {
            // Continuous: Q of a sampled action and TD-MPC2's scaled entropy (`update_pi`).
            // Discrete: the exact expectation sum_a pi(a|z) Q(z, a) and the discrete entropy
            // (SPEC §3).
            let (q, entropy, scaled_entropy) = if m.discrete {
                let (v, h) = super::told::policy_terms(m, &zs);
                (v, h.shallow_clone(), h)
            } else {
                let pi = m.pi(&zs);
                (m.q(&zs, &pi.action, QReduce::Avg, QParams::Detached, true), pi.entropy, pi.scaled_entropy)
            };
            let q0 = q.get(0).detach().flatten(0, -1);
            let pi_q_mean = q0.mean(Kind::Float).double_value(&[]);
            if teacher_mode != "replace" {
                let pct = q0.quantile(&Tensor::from_slice(&[0.05f32, 0.95]).to_device(dev), 0, false, "linear");
                let spread = (pct.double_value(&[1]) - pct.double_value(&[0])).max(1.0);
                self.scale += self.cfg.tau * (spread - self.scale);
            }
            let objective = scaled_entropy * self.cfg.entropy_coef + q / self.scale;
            let loss = (-objective.mean_dim(&[1i64, 2][..], false, Kind::Float) * &rho_pi).mean(Kind::Float);
            (loss, entropy.mean(Kind::Float).double_value(&[]), pi_q_mean)
        });
        let (pi_entropy, pi_q_mean) = td_mpc2.as_ref().map_or((f64::NAN, f64::NAN), |t| (t.1, t.2));
        // Search as a teacher (TOLD-ZERO): cross-entropy of pi(.|z_t) to the stored search
        // policy at the slice's first H steps, rho-weighted; alone or added. Transitions of the
        // seed phase's random actions store no target (all zeros), as MuZero stores no search
        // policy for them: each step's cross-entropy is the mean over the slices that have one.
        let pi_loss = if teacher_mode != "none" {
            let target = t(&batch.aux, &[h, b, self.action_dim]);
            let has_target = target.sum_dim_intlist(-1, false, Kind::Float).sum_dim_intlist(1, false, Kind::Float).clamp_min(1.0);
            let log_pi = m.pi(&zs.narrow(0, 0, h)).log_pi;
            let ce = -(target * log_pi).sum_dim_intlist(-1, false, Kind::Float).sum_dim_intlist(1, false, Kind::Float) / has_target;
            let teacher = (ce * rho_pi.narrow(0, 0, h)).mean(Kind::Float) * self.cfg.teacher_coef;
            match td_mpc2 {
                Some((loss, ..)) if teacher_mode == "add" => loss + teacher,
                _ => teacher,
            }
        } else {
            td_mpc2.expect("computed unless the teacher replaces it").0
        };
        let pi_loss_v = pi_loss.double_value(&[]);
        if !pi_loss_v.is_finite() {
            return Err(Error::NonFinite { loss: "policy".into(), value: pi_loss_v, step: self.env_steps });
        }
        self.pi_optim.zero_grad();
        pi_loss.backward();
        let pi_grad_norm = self.pi_optim.clip_grad_norm(self.cfg.grad_clip_norm);
        self.pi_optim.step();
        self.model.soft_update_target(self.cfg.tau);
        self.updates += 1;
        Ok(UpdateInfo {
            consistency_loss: consistency.double_value(&[]),
            reward_loss: reward_loss.double_value(&[]),
            value_loss: value_loss.double_value(&[]),
            termination_loss: termination_loss.double_value(&[]),
            total_loss: total_v,
            grad_norm,
            pi_loss: pi_loss_v,
            pi_grad_norm,
            pi_entropy,
            pi_scale: self.scale,
            pi_q_mean,
        })
    }

    /// Actions for a batch of observations: MPPI or the policy prior (continuous, `[E, A]`);
    /// the policy's one-hot choice (discrete, `[E, n]`).
    pub fn act_tensor(&mut self, obs: &[&[f32]], t0: &[bool], eval: bool) -> Tensor {
        self.reseed();
        let o = self.obs_tensor(obs);
        tch::no_grad(|| {
            let z = self.model.encode(&o);
            if self.cfg.mpc && !self.model.discrete {
                let mppi = if eval { &mut self.mppi_eval } else { &mut self.mppi_train };
                mppi.plan(&self.model, &z, t0, eval)
            } else {
                let pi = self.model.pi(&z);
                if eval { pi.mean } else { pi.action }
            }
        })
    }

    /// The tree search's settings for this run.
    fn search_config(&self) -> SearchConfig {
        let kind = if self.cfg.search == "gumbel" {
            SearchKind::Gumbel(GumbelConfig {
                max_considered: self.cfg.max_considered_actions as usize,
                value_scale: self.cfg.gumbel_value_scale,
                ..GumbelConfig::default()
            })
        } else {
            SearchKind::Puct
        };
        SearchConfig {
            num_simulations: self.cfg.simulations as usize,
            c1: self.cfg.c1,
            c2: self.cfg.c2,
            discount: self.derived.discount,
            dirichlet_alpha: self.cfg.dirichlet_alpha,
            dirichlet_fraction: self.cfg.dirichlet_fraction,
            qnorm: if self.cfg.qnorm == "parent_and_siblings" { QNorm::ParentAndSiblings } else { QNorm::MinMax },
            kind,
        }
    }

    /// The visit-count temperature at the current env step (linear from start to end over
    /// `visit_temperature_steps`, resolved before the agent is built).
    pub fn visit_temperature(&self) -> f64 {
        let span = self.cfg.visit_temperature_steps.max(1) as f64;
        let frac = (self.env_steps as f64 / span).min(1.0);
        self.cfg.visit_temperature_start + frac * (self.cfg.visit_temperature_end - self.cfg.visit_temperature_start)
    }

    /// Drops the tree search's frozen copy of the model: the next search copies the model
    /// afresh. Call after changing the model's parameters outside `update` and `load`.
    pub fn model_changed(&mut self) {
        self.frozen = None;
    }

    /// TOLD-ZERO's actions: one batched search from every observation's latent; visit counts
    /// sampled with the scheduled temperature while collecting, the argmax in evaluation.
    /// Keeps the search policy (the teacher target) of the last training-env search.
    fn search_actions(&mut self, obs: &[&[f32]], eval: bool) -> Result<Tensor> {
        let seed = self.reseed();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let o = self.obs_tensor(obs);
        let cfg = self.search_config();
        let z = tch::no_grad(|| self.model.encode(&o));
        let rng_opt: Option<&mut dyn rand::RngCore> = if eval { None } else { Some(&mut rng) };
        let out = if self.device == Device::Cpu {
            // The search's small batches run on the frozen copy (crate::frozen), refreshed
            // after every update.
            if self.frozen.as_ref().is_none_or(|(u, _)| *u != self.updates) {
                self.frozen = Some((self.updates, FrozenModel::new(&self.model)));
            }
            let frozen = &self.frozen.as_ref().expect("just made").1;
            let zf = Vec::<f32>::try_from(z.to_kind(Kind::Float).contiguous().view([-1])).expect("float latents");
            mcts::search_frozen(frozen, &zf, &cfg, rng_opt, None)
        } else {
            tch::no_grad(|| mcts::search(&self.model, &z, &cfg, rng_opt, None))
        };
        let temperature = if eval { 0.0 } else { self.visit_temperature() };
        let actions = mcts::select_action(&out, temperature, &mut rng);
        if !eval {
            self.last_search_policy = Some(out.action_weights[..out.num_actions].iter().map(|&w| w as f32).collect());
        }
        Ok(Tensor::from_slice(&actions))
    }

    /// The running scale S of the policy loss's Q values (TD-MPC2's `RunningScale`).
    pub fn q_scale(&self) -> f64 {
        self.scale
    }

    /// Adam's moments of every online parameter, named as [`WorldModel::named_tensors`]
    /// names the parameter: `(name, first moment, second moment)`, in name order, both
    /// optimisers (world model and policy) together.
    pub fn named_moments(&self) -> Vec<(String, Tensor, Tensor)> {
        let vars = self.model.vs.variables();
        let mut out = Vec::new();
        for opt in [&self.optim, &self.pi_optim] {
            let (m, v) = opt.state();
            for (i, p) in opt.params().iter().enumerate() {
                let name = vars.iter().find(|(_, t)| t.data_ptr() == p.data_ptr()).map(|(n, _)| n.clone()).expect("every optimised tensor is a model variable");
                out.push((name, m[i].shallow_clone(), v[i].shallow_clone()));
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    /// Saves the agent's whole state (model, target, optimiser moments, scale, counters,
    /// replay buffer) into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| Error::Config(format!("{}: {e}", dir.display())))?;
        let mut named = self.model.named_tensors();
        for (prefix, opt) in [("optim", &self.optim), ("pi_optim", &self.pi_optim)] {
            let (m, v) = opt.state();
            named.extend(m.iter().enumerate().map(|(i, t)| (format!("{prefix}.m.{i}"), t.shallow_clone())));
            named.extend(v.iter().enumerate().map(|(i, t)| (format!("{prefix}.v.{i}"), t.shallow_clone())));
        }
        Tensor::save_multi(&named, dir.join("model.ot"))?;
        self.buffer.save(dir.join("buffer.bin"))?;
        let meta = json!({
            "scale": self.scale, "updates": self.updates, "draws": self.draws,
            "update_credit": self.update_credit, "env_steps": self.env_steps,
            "episode_open": self.episode_open,
            "optim_step": self.optim.step, "pi_optim_step": self.pi_optim.step,
        });
        crate::results::write_atomic(&dir.join("agent.json"), meta.to_string().as_bytes())?;
        Ok(())
    }

    /// Restores a state written by [`TdMpc2::save`] into an agent built with the same config.
    pub fn load(&mut self, dir: &Path) -> Result<()> {
        let named = Tensor::load_multi_with_device(dir.join("model.ot"), self.device)?;
        self.model.load_named(&named)?;
        let get = |k: &str| named.iter().find(|(n, _)| n == k).map(|(_, t)| t.shallow_clone());
        let text = std::fs::read_to_string(dir.join("agent.json")).map_err(|e| Error::Config(format!("{}: {e}", dir.display())))?;
        let meta: Value = serde_json::from_str(&text).map_err(|e| Error::Config(format!("agent.json: {e}")))?;
        for (prefix, step_key) in [("optim", "optim_step"), ("pi_optim", "pi_optim_step")] {
            let opt = if prefix == "optim" { &mut self.optim } else { &mut self.pi_optim };
            let n = opt.state().0.len();
            let collect = |kind: &str| (0..n).map(|i| get(&format!("{prefix}.{kind}.{i}"))).collect::<Option<Vec<_>>>();
            let (m, v) = collect("m").zip(collect("v")).ok_or_else(|| Error::Config(format!("checkpoint lacks the {prefix} moments")))?;
            opt.load_state(&m, &v, meta[step_key].as_i64().unwrap_or(0));
        }
        self.buffer = Buffer::load(dir.join("buffer.bin"))?;
        self.scale = meta["scale"].as_f64().unwrap_or(1.0);
        self.updates = meta["updates"].as_u64().unwrap_or(0);
        self.draws = meta["draws"].as_u64().unwrap_or(0);
        self.update_credit = meta["update_credit"].as_f64().unwrap_or(0.0);
        self.env_steps = meta["env_steps"].as_u64().unwrap_or(0);
        self.episode_open = meta["episode_open"].as_bool().unwrap_or(false);
        self.mppi_train.reset();
        self.mppi_eval.reset();
        self.model_changed();
        Ok(())
    }
}

impl Agent for TdMpc2 {
    fn name(&self) -> &str {
        self.kind.name()
    }

    fn act(&mut self, obs: &[&[f32]], t0: &[bool], eval: bool) -> Result<Vec<Action>> {
        if !eval && self.env_steps < self.derived.seed_steps && self.kind.discrete() {
            let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(&[self.seed, 2, self.env_steps]));
            let space = Space::Discrete { n: self.action_dim as usize };
            return Ok(obs.iter().map(|_| super::sample_space(&space, &mut rng)).collect());
        }
        if self.kind.discrete() {
            let idx = if self.kind == AgentKind::ToldZero { self.search_actions(obs, eval)? } else { self.act_tensor(obs, t0, eval).argmax(-1, false) };
            let idx = Vec::<i64>::try_from(idx.to_device(Device::Cpu)).map_err(Error::Torch)?;
            return Ok(idx.into_iter().map(|a| Action::Discrete(a as usize)).collect());
        }
        if !eval && self.env_steps < self.derived.seed_steps {
            // Seed phase: uniform random actions in [-1, 1].
            let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(&[self.seed, 2, self.env_steps]));
            let space = Space::uniform_box(-1.0, 1.0, &[self.action_dim as usize]);
            return Ok(obs.iter().map(|_| super::sample_space(&space, &mut rng)).collect());
        }
        let a = self.act_tensor(obs, t0, eval).to_device(Device::Cpu).to_kind(Kind::Float);
        let flat = Vec::<f32>::try_from(a.flatten(0, -1)).map_err(Error::Torch)?;
        Ok(flat.chunks(self.action_dim as usize).map(|c| Action::Continuous(c.to_vec())).collect())
    }

    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        check_finite(t, self.env_steps + 1)?;
        if !self.episode_open {
            self.buffer.start_episode(t.obs)?;
            self.episode_open = true;
        }
        let one_hot;
        let a: &[f32] = match t.action {
            Action::Continuous(a) => a,
            Action::Discrete(i) => {
                one_hot = (0..self.action_dim as usize).map(|k| if k == *i { 1.0 } else { 0.0 }).collect::<Vec<f32>>();
                &one_hot
            }
        };
        if self.kind == AgentKind::ToldZero {
            // The search policy of this step; none (zeros) for the seed phase's random actions.
            let n = self.action_dim as usize;
            let aux = self.last_search_policy.take().unwrap_or_else(|| vec![0.0; n]);
            self.buffer.push_with_aux(a, t.reward as f32, t.next_obs, t.terminated, &aux)?;
        } else {
            self.buffer.push(a, t.reward as f32, t.next_obs, t.terminated)?;
        }
        if t.terminated || t.truncated {
            self.episode_open = false;
        }
        self.env_steps += 1;
        Ok(())
    }

    fn update(&mut self, env_step: u64) -> Result<Option<Value>> {
        let seed_steps = self.derived.seed_steps;
        let n = if env_step < seed_steps {
            0
        } else if env_step == seed_steps {
            // The end of the seed phase: as many updates as seed steps, at once.
            seed_steps
        } else {
            self.update_credit += self.cfg.utd;
            let n = self.update_credit.floor();
            self.update_credit -= n;
            n as u64
        };
        let mut last = None;
        for _ in 0..n {
            let info = self.update_once()?;
            if self.updates.is_multiple_of(self.cfg.log_every) {
                let mut v = info.json();
                v["updates"] = json!(self.updates);
                last = Some(v);
            }
        }
        Ok(last)
    }

    fn save(&self, dir: &Path) -> Result<()> {
        TdMpc2::save(self, dir)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        TdMpc2::load(self, dir)
    }

    fn describe(&self) -> Value {
        json!({"config": self.cfg, "derived": self.derived, "num_params": self.model.num_params()})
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

#[cfg(test)]
mod tests {
    use super::*;

    fn small_zero() -> Config {
        let mut c = Config::preset("zero").unwrap();
        c.apply(&["enc_dim=16", "mlp_dim=16", "latent_dim=8", "batch_size=16"]).unwrap();
        c
    }

    #[test]
    fn an_annealed_visit_temperature_needs_the_run_length() {
        crate::test_util::in_own_process("agent::tdmpc2::tests::an_annealed_visit_temperature_needs_the_run_length", || {
            let mut c = small_zero();
            c.apply(&["visit_temperature_start=1.0", "visit_temperature_end=0.25"]).unwrap();
            assert_eq!(c.visit_temperature_steps, 0);
            let err = TdMpc2::new_discrete(AgentKind::ToldZero, c.clone(), 4, 2, 200, 0, Device::Cpu).err().expect("refused").to_string();
            assert!(err.contains("visit_temperature_steps = 0") && err.contains("resolve_run") && err.contains("total_steps="), "{err}");
            c.resolve_run(1000);
            let mut agent = TdMpc2::new_discrete(AgentKind::ToldZero, c, 4, 2, 200, 0, Device::Cpu).unwrap();
            agent.env_steps = 500;
            assert!((agent.visit_temperature() - 0.625).abs() < 1e-12, "{}", agent.visit_temperature());
            // A temperature held constant needs no length.
            TdMpc2::new_discrete(AgentKind::ToldZero, small_zero(), 4, 2, 200, 0, Device::Cpu).unwrap();
        });
    }

    #[test]
    fn the_seed_phase_gives_the_search_teacher_no_target() {
        crate::test_util::in_own_process("agent::tdmpc2::tests::the_seed_phase_gives_the_search_teacher_no_target", || {
            let mut agent = TdMpc2::new_discrete(AgentKind::ToldZero, small_zero(), 4, 2, 200, 0, Device::Cpu).unwrap();
            assert!(agent.env_steps < agent.derived.seed_steps);
            for k in 0..60 {
                let obs = [k as f32 * 0.01, 0.0, 0.0, 0.0];
                let next = [(k + 1) as f32 * 0.01, 0.0, 0.0, 0.0];
                let a = agent.act(&[&obs], &[k == 0], false).unwrap().pop().unwrap();
                agent.observe(&Transition { obs: &obs, action: &a, reward: 1.0, next_obs: &next, terminated: false, truncated: false }).unwrap();
            }
            // Every slice comes from the random seed phase: the teacher (replacing the TD-MPC2
            // policy loss in the zero preset) has nothing to teach. A uniform target would give
            // a cross-entropy of about ln 2.
            assert_eq!(agent.cfg.search_teacher, "replace");
            let info = agent.update_once().unwrap();
            assert_eq!(info.pi_loss, 0.0, "{info:?}");
        });
    }

    #[test]
    fn the_search_takes_its_settings_from_the_config() {
        // Building the agent draws its parameters from libtorch's global RNG.
        crate::test_util::in_own_process("agent::tdmpc2::tests::the_search_takes_its_settings_from_the_config", || {
            let mut c = Config::preset("zero").unwrap();
            c.apply(&["enc_dim=16", "mlp_dim=16", "latent_dim=8", "gumbel_value_scale=0.05", "max_considered_actions=3", "simulations=7"]).unwrap();
            let agent = TdMpc2::new_discrete(AgentKind::ToldZero, c, 4, 2, 200, 0, Device::Cpu).unwrap();
            let s = agent.search_config();
            assert_eq!((s.num_simulations, s.discount), (7, 0.997));
            match s.kind {
                SearchKind::Gumbel(g) => assert_eq!((g.value_scale, g.max_considered), (0.05, 3)),
                k => panic!("the zero preset searches with Gumbel, got {k:?}"),
            }
        });
    }
}

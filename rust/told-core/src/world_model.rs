//! TOLD, TD-MPC2's implicit world model: encoder h, latent dynamics d, reward R, a Q
//! ensemble, and a policy prior pi (SPEC §2). Names mirror the paper's symbols.
//!
//! Shapes: observations `[..., obs_dim]`, latents `[..., latent]`, actions `[..., A]`
//! (continuous actions in [-1, 1]; discrete actions one-hot), scalars `[..., 1]`.

use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::config::Config;
use crate::draws;
use crate::layers::{Act, Mlp, copied, detached, numel, polyak};
use crate::math::{self, Bins};

/// Which of the three Q parameter sets to run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QParams {
    /// The online parameters (gradients flow to them).
    Online,
    /// The online parameters detached: gradients flow to the inputs only (the policy loss).
    Detached,
    /// The Polyak-averaged target parameters.
    Target,
}

/// How two randomly chosen Q heads are combined.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QReduce {
    Min,
    Avg,
}

/// What the policy head returns for a batch of latents.
pub struct PiOut {
    /// The deterministic action: tanh(mean) (continuous); the argmax one-hot (discrete).
    pub mean: Tensor,
    /// A sampled action (continuous: tanh-squashed Gaussian; discrete: one-hot of a draw).
    pub action: Tensor,
    /// Continuous: log-density of `action` (squash-corrected), `[..., 1]`.
    /// Discrete: the log-probabilities of every action, `[..., A]`.
    pub log_pi: Tensor,
    /// The entropy estimate `[..., 1]`: -log_pi (continuous), -sum pi log pi (discrete).
    pub entropy: Tensor,
    /// The entropy term of the policy objective `[..., 1]`. Continuous: TD-MPC2's
    /// `scaled_entropy = -log_pi * (A * log_g) / (log_pi + 1e-8)` (`WorldModel.pi`), with
    /// `log_g` the Gaussian log-density before the tanh squash: in value and, up to the 1e-8,
    /// in gradient `-A * log_g`, so it has no term in the squash correction. Discrete: the
    /// entropy itself (SPEC §3).
    pub scaled_entropy: Tensor,
    /// Discrete only: pi(.|z), `[..., A]`.
    pub probs: Option<Tensor>,
}

/// The world model and its parameter sets.
pub struct WorldModel {
    /// Owns every online parameter (encoder, dynamics, reward, Q ensemble, policy).
    pub vs: VarStore,
    pub encoder: Mlp,
    pub dynamics: Mlp,
    pub reward: Mlp,
    pub pi: Mlp,
    pub qs: Mlp,
    /// Episodic tasks (`episodic = true`): the termination head, a logit of
    /// P(terminated) at the latent a transition reaches.
    pub termination: Option<Mlp>,
    /// Polyak-averaged copies of the Q ensemble's parameters.
    pub q_target: Vec<Tensor>,
    pub bins: Bins,
    pub action_dim: i64,
    pub latent_dim: i64,
    /// Categorical policy over `action_dim` actions (TOLD in discrete action spaces).
    pub discrete: bool,
    num_q: i64,
    log_std_min: f64,
    log_std_dif: f64,
}

impl WorldModel {
    /// Builds the model for `obs_dim`-dim observations and `action_dim` actions, initialised
    /// as TD-MPC2 does (N(0, 0.02) weights, zero biases, zero last layers of R and Q).
    pub fn new(cfg: &Config, obs_dim: i64, action_dim: i64, discrete: bool, device: Device) -> Self {
        let vs = VarStore::new(device);
        let root = vs.root();
        let enc_hidden = vec![cfg.enc_dim; (cfg.num_enc_layers.max(2) - 1) as usize];
        let mlp2 = [cfg.mlp_dim, cfg.mlp_dim];
        let za = cfg.latent_dim + action_dim;
        let encoder = Mlp::new(&(&root / "encoder"), obs_dim, &enc_hidden, cfg.latent_dim, Act::SimNorm(cfg.simnorm_dim), 0.0, None);
        let dynamics = Mlp::new(&(&root / "dynamics"), za, &mlp2, cfg.latent_dim, Act::SimNorm(cfg.simnorm_dim), 0.0, None);
        let mut reward = Mlp::new(&(&root / "reward"), za, &mlp2, cfg.num_bins, Act::Identity, 0.0, None);
        let pi_out = if discrete { action_dim } else { 2 * action_dim };
        let pi = Mlp::new(&(&root / "pi"), cfg.latent_dim, &mlp2, pi_out, Act::Identity, 0.0, None);
        let mut qs = Mlp::new(&(&root / "qs"), za, &mlp2, cfg.num_bins, Act::Identity, cfg.dropout, Some(cfg.num_q));
        let termination = cfg.episodic.then(|| Mlp::new(&(&root / "termination"), cfg.latent_dim, &mlp2, 1, Act::Identity, 0.0, None));
        reward.zero_last_weight();
        qs.zero_last_weight();
        let q_target = copied(qs.params());
        WorldModel {
            vs,
            encoder,
            dynamics,
            reward,
            pi,
            qs,
            termination,
            q_target,
            bins: Bins { num_bins: cfg.num_bins, vmin: cfg.vmin, vmax: cfg.vmax },
            action_dim,
            latent_dim: cfg.latent_dim,
            discrete,
            num_q: cfg.num_q,
            log_std_min: cfg.log_std_min,
            log_std_dif: cfg.log_std_max - cfg.log_std_min,
        }
    }

    /// Trainable parameters (the target set excluded).
    pub fn num_params(&self) -> i64 {
        [&self.encoder, &self.dynamics, &self.reward, &self.pi, &self.qs].iter().map(|m| numel(m.params())).sum::<i64>()
            + self.termination.as_ref().map_or(0, |t| numel(t.params()))
    }

    /// The termination head's logit of P(terminated) at latents `z`: `[..., 1]` (`None`
    /// without a termination head).
    pub fn termination_logit(&self, z: &Tensor) -> Option<Tensor> {
        self.termination.as_ref().map(|t| t.forward(z, false))
    }

    /// The number of Q heads in the ensemble.
    pub fn num_q(&self) -> i64 {
        self.num_q
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// h(o): `[..., obs_dim] -> [..., latent]`.
    pub fn encode(&self, obs: &Tensor) -> Tensor {
        self.encoder.forward(obs, false)
    }

    /// d(z, a): `[..., latent], [..., A] -> [..., latent]`.
    pub fn next(&self, z: &Tensor, a: &Tensor) -> Tensor {
        self.dynamics.forward(&Tensor::cat(&[z, a], -1), false)
    }

    /// R(z, a) as logits over the bins: `[..., num_bins]`.
    pub fn reward_logits(&self, z: &Tensor, a: &Tensor) -> Tensor {
        self.reward.forward(&Tensor::cat(&[z, a], -1), false)
    }

    /// The policy prior at `z`.
    pub fn pi(&self, z: &Tensor) -> PiOut {
        let out = self.pi.forward(z, false);
        if self.discrete {
            let log_probs = out.log_softmax(-1, Kind::Float);
            let probs = log_probs.exp();
            let draw = probs.reshape([-1, self.action_dim]).multinomial(1, true).reshape(&out.size()[..out.dim() - 1]);
            let action = draw.one_hot(self.action_dim).to_kind(Kind::Float);
            let mean = out.argmax(-1, false).one_hot(self.action_dim).to_kind(Kind::Float);
            let entropy = -(&probs * &log_probs).sum_dim_intlist(-1, true, Kind::Float);
            PiOut { mean, action, log_pi: log_probs, scaled_entropy: entropy.shallow_clone(), entropy, probs: Some(probs) }
        } else {
            let (mu, log_std, eps, sample) = self.gaussian_draw(&out);
            let log_g = math::gaussian_logprob(&eps, &log_std);
            let scaled_log_g = &log_g * self.action_dim as f64;
            let (mean, action, log_pi) = math::squash(&mu, &sample, &log_g);
            // As TD-MPC2 writes it (the ratio is not detached there either).
            let entropy_scale = scaled_log_g / (&log_pi + 1e-8);
            let entropy = -&log_pi;
            let scaled_entropy = &entropy * entropy_scale;
            PiOut { mean, action, log_pi, entropy, scaled_entropy, probs: None }
        }
    }

    /// A sampled action alone: the `action` of [`WorldModel::pi`], from the same draw (so the
    /// same value and the same generator state after), without the mean, log-density and
    /// entropy terms the planners and TD targets do not use.
    pub fn pi_action(&self, z: &Tensor) -> Tensor {
        if self.discrete {
            return self.pi(z).action;
        }
        self.gaussian_draw(&self.pi.forward(z, false)).3.tanh()
    }

    /// The continuous policy head's Gaussian from its output `[..., 2A]` and one draw from it:
    /// `(mu, log_std, eps, mu + eps exp(log_std))`, before the tanh squash.
    fn gaussian_draw(&self, out: &Tensor) -> (Tensor, Tensor, Tensor, Tensor) {
        let chunks = out.chunk(2, -1);
        let (mu, log_std) = (chunks[0].shallow_clone(), math::log_std(&chunks[1], self.log_std_min, self.log_std_dif));
        let eps = draws::randn_like("pi", &mu);
        let sample = &mu + &eps * log_std.exp();
        (mu, log_std, eps, sample)
    }

    /// Discrete policies: pi(.|z) alone, `[..., A]` (what the search and the TD target need,
    /// without the draw, argmax and entropy of [`WorldModel::pi`]).
    pub fn pi_probs(&self, z: &Tensor) -> Tensor {
        self.pi.forward(z, false).softmax(-1, Kind::Float)
    }

    /// All Q heads as logits: `[num_q, ..., num_bins]`. `train` enables the Q nets' dropout.
    pub fn q_all(&self, z: &Tensor, a: &Tensor, params: QParams, train: bool) -> Tensor {
        let za = Tensor::cat(&[z, a], -1);
        match params {
            QParams::Online => self.qs.forward(&za, train),
            QParams::Detached => self.qs.forward_with(&detached(self.qs.params()), &za, train),
            QParams::Target => self.qs.forward_with(&self.q_target, &za, false),
        }
    }

    /// Two randomly chosen Q heads, decoded and combined: `[..., 1]`. Only the two chosen
    /// members run (their weights are gathered from the stacked ensemble first).
    pub fn q(&self, z: &Tensor, a: &Tensor, reduce: QReduce, params: QParams, train: bool) -> Tensor {
        let source: Vec<Tensor> = match params {
            QParams::Online => self.qs.params().iter().map(Tensor::shallow_clone).collect(),
            QParams::Detached => detached(self.qs.params()),
            QParams::Target => self.q_target.iter().map(Tensor::shallow_clone).collect(),
        };
        // With two heads both are chosen, and min and mean do not depend on their order.
        let two: Vec<Tensor> = if self.num_q == 2 {
            if draws::recording() {
                draws::note("q_heads", &Tensor::from_slice(&[0i64, 1]));
            }
            source
        } else {
            let idx = draws::choose("q_heads", self.num_q, 2, z.device());
            source.iter().map(|p| p.index_select(0, &idx)).collect()
        };
        let za = Tensor::cat(&[z, a], -1);
        let logits = self.qs.forward_with(&two, &za, train && params != QParams::Target);
        let two = math::two_hot_inv(&logits, &self.bins);
        match reduce {
            QReduce::Min => two.amin(0, false),
            QReduce::Avg => two.mean_dim(0, false, Kind::Float),
        }
    }

    /// Moves the target Q parameters toward the online ones: `target += tau (online - target)`.
    pub fn soft_update_target(&mut self, tau: f64) {
        let online = detached(self.qs.params());
        polyak(&mut self.q_target, &online, tau);
    }

    /// Every tensor of the model's state, named, for checkpoints (online and target).
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let mut v: Vec<(String, Tensor)> = self.vs.variables().into_iter().collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v.extend(self.q_target.iter().enumerate().map(|(i, t)| (format!("q_target.{i}"), t.shallow_clone())));
        v
    }

    /// Restores tensors saved from [`WorldModel::named_tensors`] of a model of the same shape.
    pub fn load_named(&mut self, saved: &[(String, Tensor)]) -> crate::Result<()> {
        let map: std::collections::HashMap<&str, &Tensor> = saved.iter().map(|(k, t)| (k.as_str(), t)).collect();
        let mut vars = self.vs.variables();
        tch::no_grad(|| -> crate::Result<()> {
            for (name, var) in vars.iter_mut() {
                let src = map.get(name.as_str()).ok_or_else(|| crate::Error::Config(format!("checkpoint lacks the model tensor '{name}'")))?;
                if src.size() != var.size() {
                    return Err(crate::Error::Config(format!("checkpoint tensor '{name}' has shape {:?}, the model {:?} (another config?)", src.size(), var.size())));
                }
                var.copy_(src);
            }
            for (i, t) in self.q_target.iter_mut().enumerate() {
                let name = format!("q_target.{i}");
                let src = map.get(name.as_str()).ok_or_else(|| crate::Error::Config(format!("checkpoint lacks '{name}'")))?;
                t.copy_(src);
            }
            Ok(())
        })
    }
}

/// The world model as the planners see it (no gradient, eval mode).
impl crate::planner::LatentModel for WorldModel {
    fn next(&self, z: &Tensor, a: &Tensor) -> Tensor {
        WorldModel::next(self, z, a)
    }
    fn reward(&self, z: &Tensor, a: &Tensor) -> Tensor {
        math::two_hot_inv(&self.reward_logits(z, a), &self.bins)
    }
    fn pi_sample(&self, z: &Tensor) -> Tensor {
        self.pi_action(z)
    }
    fn q_avg(&self, z: &Tensor, a: &Tensor) -> Tensor {
        self.q(z, a, QReduce::Avg, QParams::Online, false)
    }
    fn continuation(&self, z: &Tensor) -> Option<Tensor> {
        self.termination_logit(z).map(|l| (-l).sigmoid())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Config {
        let mut c = Config::preset("1").unwrap();
        c.enc_dim = 32;
        c.mlp_dim = 32;
        c.latent_dim = 16;
        c
    }

    #[test]
    fn shapes_and_simnorm_latents() {
        let m = WorldModel::new(&small(), 5, 2, false, Device::Cpu);
        let obs = Tensor::randn([7, 5], (Kind::Float, Device::Cpu));
        let z = m.encode(&obs);
        assert_eq!(z.size(), [7, 16]);
        // SimNorm: every group of 8 sums to 1.
        let sums = z.reshape([7, 2, 8]).sum_dim_intlist(-1, false, Kind::Float);
        assert!((sums - 1.0).abs().max().double_value(&[]) < 1e-5);
        let a = Tensor::zeros([7, 2], (Kind::Float, Device::Cpu));
        assert_eq!(m.next(&z, &a).size(), [7, 16]);
        assert_eq!(m.q_all(&z, &a, QParams::Online, false).size(), [2, 7, 101]);
        assert_eq!(m.q(&z, &a, QReduce::Min, QParams::Target, false).size(), [7, 1]);
        let p = m.pi(&z);
        assert_eq!(p.action.size(), [7, 2]);
        assert!(p.action.abs().max().double_value(&[]) <= 1.0);
    }

    /// The planners' sampled action is the full policy's, from the same draw, and leaves the
    /// generator where the full policy does.
    #[test]
    fn pi_action_is_the_policys_sampled_action() {
        crate::test_util::in_own_process("world_model::tests::pi_action_is_the_policys_sampled_action", || {
            let m = WorldModel::new(&small(), 5, 2, false, Device::Cpu);
            let z = m.encode(&Tensor::randn([9, 5], (Kind::Float, Device::Cpu)));
            tch::manual_seed(3);
            let full = m.pi(&z).action;
            let after_full = Tensor::randn([4], (Kind::Float, Device::Cpu));
            tch::manual_seed(3);
            let alone = m.pi_action(&z);
            let after_alone = Tensor::randn([4], (Kind::Float, Device::Cpu));
            assert!(full.equal(&alone), "{full:?} vs {alone:?}");
            assert!(after_full.equal(&after_alone));
            assert!(full.abs().max().double_value(&[]) > 0.0);
        });
    }

    #[test]
    fn reward_and_q_start_at_zero() {
        let m = WorldModel::new(&small(), 5, 2, false, Device::Cpu);
        let z = m.encode(&Tensor::randn([4, 5], (Kind::Float, Device::Cpu)));
        let a = Tensor::ones([4, 2], (Kind::Float, Device::Cpu));
        let r = crate::planner::LatentModel::reward(&m, &z, &a);
        assert!(r.abs().max().double_value(&[]) < 1e-6);
        assert!(m.q(&z, &a, QReduce::Avg, QParams::Online, false).abs().max().double_value(&[]) < 1e-6);
    }

    #[test]
    fn discrete_policy_is_a_distribution_with_exact_entropy() {
        let m = WorldModel::new(&small(), 4, 3, true, Device::Cpu);
        let z = m.encode(&Tensor::randn([6, 4], (Kind::Float, Device::Cpu)));
        let p = m.pi(&z);
        let probs = p.probs.unwrap();
        assert!((probs.sum_dim_intlist(-1, false, Kind::Float) - 1.0).abs().max().double_value(&[]) < 1e-5);
        assert_eq!(p.action.sum_dim_intlist(-1, false, Kind::Float).min().double_value(&[]), 1.0);
        // Near-uniform at init: entropy close to ln 3.
        assert!((p.entropy.mean(Kind::Float).double_value(&[]) - 3f64.ln()).abs() < 0.05);
    }

    #[test]
    fn checkpoint_tensors_round_trip() {
        let a = WorldModel::new(&small(), 5, 2, false, Device::Cpu);
        tch::manual_seed(99);
        let mut b = WorldModel::new(&small(), 5, 2, false, Device::Cpu);
        b.load_named(&a.named_tensors()).unwrap();
        let obs = Tensor::randn([3, 5], (Kind::Float, Device::Cpu));
        assert_eq!(Vec::<f32>::try_from(a.encode(&obs).flatten(0, -1)).unwrap(), Vec::<f32>::try_from(b.encode(&obs).flatten(0, -1)).unwrap());
    }
}

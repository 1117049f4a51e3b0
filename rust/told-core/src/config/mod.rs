//! One typed configuration for every agent, with TD-MPC2's defaults, named presets,
//! `key=value` overrides, validation, and the values derived from the task.

use serde::{Deserialize, Serialize};

use crate::Error;

mod choices;
mod parse;
mod resolved;

pub use choices::{Choice, QNorm, SearchRule, TdHeads, TdTarget, Teacher};
pub use resolved::{Derived, Resolved, Task};

/// Every hyperparameter. Defaults are TD-MPC2's (nicklashansen/tdmpc2 `config.yaml`, model size 5).
///
/// A run.json written before a key existed lacks it; reading it gives that key its default
/// (the behaviour such runs had).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    // ---- architecture ----
    /// The model-size preset the dimensions below came from (millions of parameters: 1, 5, 19, 48, 317);
    /// informational once the dimensions are set.
    pub model_size: u32,
    /// Encoder layers: obs -> enc_dim x (num_enc_layers - 1) -> latent.
    pub num_enc_layers: u32,
    /// Width of the encoder's hidden layers.
    pub enc_dim: i64,
    /// Width of the hidden layers of dynamics, reward, Q and policy.
    pub mlp_dim: i64,
    /// Latent state size (a multiple of simnorm_dim).
    pub latent_dim: i64,
    /// Q-functions in the ensemble.
    pub num_q: i64,
    /// SimNorm group size.
    pub simnorm_dim: i64,
    /// Dropout after the first Linear of each Q network.
    pub dropout: f64,
    /// Bins of the two-hot regression of rewards and values.
    pub num_bins: i64,
    /// Lower end of the bins, in symlog space.
    pub vmin: f64,
    /// Upper end of the bins, in symlog space.
    pub vmax: f64,
    /// The policy's smallest log-std.
    pub log_std_min: f64,
    /// The policy's largest log-std.
    pub log_std_max: f64,

    // ---- optimisation ----
    /// Adam learning rate of the world model and the policy.
    pub lr: f64,
    /// The encoder's learning rate as a fraction of lr.
    pub enc_lr_scale: f64,
    /// Gradient norm clip, world model and policy.
    pub grad_clip_norm: f64,
    /// Polyak rate of the target Q ensemble, and lerp rate of the running Q scale.
    pub tau: f64,
    /// Slices per update.
    pub batch_size: i64,
    /// Per-step weight decay of the losses over the horizon (rho^t).
    pub rho: f64,
    /// Weight of the latent consistency loss.
    pub consistency_coef: f64,
    /// Weight of the reward loss.
    pub reward_coef: f64,
    /// Weight of the value loss.
    pub value_coef: f64,
    /// Episodic task: learn a termination head (binary cross-entropy to the terminated flags,
    /// from the latents the dynamics predicts) that MPPI and the tree search use to stop
    /// counting rewards and values past a predicted episode end (newer TD-MPC2's `episodic`).
    pub episodic: bool,
    /// Weight of the termination loss.
    pub termination_coef: f64,
    /// Weight of the policy's entropy bonus.
    pub entropy_coef: f64,
    /// Discount; null derives it from the episode length T as clip((T/d - 1)/(T/d), min, max).
    pub discount: Option<f64>,
    /// d in the derived discount.
    pub discount_denom: f64,
    /// Lower clip of the derived discount.
    pub discount_min: f64,
    /// Upper clip of the derived discount.
    pub discount_max: f64,
    /// Replay capacity in transitions.
    pub buffer_size: u64,
    /// Random-action steps before learning; null derives max(1000, 5 T).
    pub seed_steps: Option<u64>,
    /// Updates per environment step after the seed phase (update-to-data ratio). The `zero`
    /// preset does 0.25 updates of batch 256: on CartPole-v0 (5 seeds) it learned as 1 update
    /// of 64 and as 0.5 of 256 did, with shallower dips, at about 0.7x the wall time of 0.5.
    pub utd: f64,
    /// Steps n of the TD target: the discounted sum of n real rewards, then gamma^n times the
    /// target value at the n-th next observation (fewer steps at an episode's end; none past a
    /// termination). 1 is TD-MPC2's one-step target. The `zero` preset uses 5: on CartPole-v0
    /// TOLD-ZERO with 1 step never reached 195 in 2,000 env steps (3 seeds), with 5 steps it
    /// reached 200 by 250-500 steps and held it (2 seeds, eval every 250 steps x 10 episodes).
    pub td_steps: i64,

    // ---- planning (MPPI) ----
    /// Plan with MPPI; false acts with the policy prior alone.
    pub mpc: bool,
    /// Planning and training horizon H.
    pub horizon: i64,
    /// Include gamma^H Q(z_H, pi(z_H)) in a planned trajectory's value.
    pub terminal_q: bool,
    /// MPPI iterations (2 more are added when action_dim >= 20).
    pub iterations: i64,
    /// Trajectories per iteration, policy rollouts included.
    pub num_samples: i64,
    /// Elite trajectories the moments are fitted to.
    pub num_elites: i64,
    /// Trajectories rolled out with the policy prior.
    pub num_pi_trajs: i64,
    /// Lower bound of the sampling std.
    pub min_std: f64,
    /// Upper bound (and initial value) of the sampling std.
    pub max_std: f64,
    /// Elite weights are exp(temperature * (value - max value)).
    pub temperature: f64,
    /// Evaluation acts with the first step of MPPI's final weighted mean; false (TD-MPC2's
    /// code) draws one elite by weight, without exploration noise.
    pub mppi_eval_mean: bool,
    /// Episodic tasks: MPPI weights a trajectory's later rewards and terminal value by the
    /// product of the termination head's continuation probabilities. False (TD-MPC2's rule):
    /// a trajectory ends at the first latent whose P(terminated) exceeds 0.5.
    pub mppi_soft_termination: bool,

    // ---- evaluation and bookkeeping ----
    /// Evaluate every this many env steps.
    pub eval_every: u64,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Write a checkpoint every this many env steps (0: only at the end).
    pub checkpoint_every: u64,
    /// Log training metrics every this many updates.
    pub log_every: u64,

    // ---- discrete actions: TOLD and TOLD-ZERO (SPEC §3) ----
    /// The TD target's action choice at z': "expect" (sum_a pi(a|z') Q(z', a)) or "max".
    pub td_target: TdTarget,
    /// How the discrete TD target combines the two target Q heads at z': "min" (TD-MPC2's
    /// clipped double Q) or "avg" (their mean). TD-MPC2 itself (continuous actions) always
    /// takes the minimum.
    pub td_heads: TdHeads,
    /// TOLD-ZERO's root selection: "puct" (MuZero) or "gumbel" (Gumbel MuZero).
    pub search: SearchRule,
    /// Simulations per search.
    pub simulations: i64,
    /// How pUCT normalises Q values: "minmax" (MuZero: by the min and max seen in this
    /// search's tree) or "parent_and_siblings" (mctx's default: by the node's value and its
    /// visited children's Q, so that the children's Q spans [0, 1] at every node).
    pub qnorm: QNorm,
    /// pUCT's c1.
    pub c1: f64,
    /// pUCT's c2.
    pub c2: f64,
    /// Dirichlet noise concentration at the root while collecting.
    pub dirichlet_alpha: f64,
    /// Weight of the Dirichlet noise in the root prior while collecting (0: none).
    pub dirichlet_fraction: f64,
    /// Visit-count temperature at the start of training (acting samples a ∝ N^(1/T)). The
    /// `zero` preset holds it at 0.25 (LightZero's fixed value): on CartPole-v0 (5 seeds, 2,000
    /// env steps, batch 256) the last evaluations were 200/200/200/102/200 with 0.25 against
    /// 182/200/200/134/193 annealed from 1.
    pub visit_temperature_start: f64,
    /// Visit-count temperature at the end of training (linear in env steps in between).
    pub visit_temperature_end: f64,
    /// Env steps over which the visit temperature goes from start to end (0: the run's steps).
    pub visit_temperature_steps: u64,
    /// Gumbel search: the most actions considered at the root.
    pub max_considered_actions: i64,
    /// Gumbel search: the scale c in sigma(q) = (50 + max_a N(a)) c q of the min-max scaled
    /// completed Q values (mctx's `value_scale`). With two actions the scaled Q values are
    /// always 0 and 1, so c sets how far the improved policy and the chosen action lean to
    /// the better one: with 25 simulations, 0.1 gives a 6.2 logit gap, 0.02 a 1.2 one. On
    /// CartPole-v0, 0.02 held 195 by 1,500 env steps in 4 of 5 seeds (0.1: 1 of 5); on v1 it
    /// held no sooner (results/told_zero_cartpole_v0/README.md).
    pub gumbel_value_scale: f64,
    /// Collection holds its exploration noise for this many env steps: the seed phase's random
    /// actions and the Gumbel search's root noise are drawn afresh only every `explore_hold`
    /// steps (counted from the run's start), so each step's noise has the same distribution as
    /// with 1 but consecutive steps share it. 1 (the default) draws every step, as Gumbel MuZero
    /// and TD-MPC2 do. A pUCT search's Dirichlet noise and visit sampling are not held (it
    /// needs 1). On Acrobot-v1 uniform random actions reach the goal in 1.8% of 400 episodes
    /// (500 steps), held for 4 to 8 steps in 48-56% (scripts/acrobot_held_random.py); the
    /// Acrobot runs use 8 (results/told_zero_acrobot).
    pub explore_hold: u64,
    /// Search as a teacher: "none" (the TD-MPC2 policy loss alone), "replace" (cross-entropy
    /// to the search policy instead, MuZero's way; the default: on CartPole-v0 the policy loss
    /// alone collapsed the prior to one action, eval 9.8 at 1,000 steps, against 113.8 at 500
    /// with the teacher), or "add" (both).
    pub search_teacher: Teacher,
    /// Weight of the search-teacher cross-entropy.
    pub teacher_coef: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            model_size: 5,
            num_enc_layers: 2,
            enc_dim: 256,
            mlp_dim: 512,
            latent_dim: 512,
            num_q: 5,
            simnorm_dim: 8,
            dropout: 0.01,
            num_bins: 101,
            vmin: -10.0,
            vmax: 10.0,
            log_std_min: -10.0,
            log_std_max: 2.0,
            lr: 3e-4,
            enc_lr_scale: 0.3,
            grad_clip_norm: 20.0,
            tau: 0.01,
            batch_size: 256,
            rho: 0.5,
            consistency_coef: 20.0,
            reward_coef: 0.1,
            value_coef: 0.1,
            episodic: false,
            termination_coef: 1.0,
            entropy_coef: 1e-4,
            discount: None,
            discount_denom: 5.0,
            discount_min: 0.95,
            discount_max: 0.995,
            buffer_size: 1_000_000,
            seed_steps: None,
            utd: 1.0,
            td_steps: 1,
            mpc: true,
            horizon: 3,
            terminal_q: true,
            iterations: 6,
            num_samples: 512,
            num_elites: 64,
            num_pi_trajs: 24,
            min_std: 0.05,
            max_std: 2.0,
            temperature: 0.5,
            mppi_eval_mean: false,
            mppi_soft_termination: false,
            eval_every: 1000,
            eval_episodes: 10,
            checkpoint_every: 5000,
            log_every: 100,
            td_target: TdTarget::Expect,
            td_heads: TdHeads::Min,
            search: SearchRule::Puct,
            simulations: 25,
            qnorm: QNorm::MinMax,
            c1: 1.25,
            c2: 19652.0,
            dirichlet_alpha: 0.3,
            dirichlet_fraction: 0.25,
            visit_temperature_start: 1.0,
            visit_temperature_end: 0.25,
            visit_temperature_steps: 0,
            max_considered_actions: 16,
            gumbel_value_scale: 0.1,
            explore_hold: 1,
            search_teacher: Teacher::Replace,
            teacher_coef: 1.0,
        }
    }
}

/// The named presets, with what each is.
pub const PRESETS: &[(&str, &str)] = &[
    ("tdmpc2", "TD-MPC2's defaults (model size 5)"),
    ("paper", "the seed paper's Table 1 (Appendix C): encoder lr 1e-4, 32 policy trajectories, discount 0.99, entropy 1e-3"),
    ("1", "TD-MPC2 model size 1 (enc 256, mlp 384, latent 128, 2 Q)"),
    ("5", "TD-MPC2 model size 5 (enc 256, mlp 512, latent 512, 5 Q)"),
    ("19", "TD-MPC2 model size 19 (enc 1024, mlp 1024, latent 768, 5 Q, 3 encoder layers)"),
    ("48", "TD-MPC2 model size 48 (enc 1792, mlp 1792, latent 768, 5 Q, 4 encoder layers)"),
    ("317", "TD-MPC2 model size 317 (enc 4096, mlp 4096, latent 1376, 8 Q, 5 encoder layers)"),
    ("cpu", "sized for one CPU core: enc 128, mlp 256, latent 64, 2 Q, batch 64; MPPI 128 samples, 16 elites, 8 policy trajectories, 4 iterations (README: measurements)"),
    ("zero", "the cpu preset with the settings measured for TOLD-ZERO on CartPole: Gumbel search with value scale 0.02, discount 0.997, 250 seed steps, tau 0.1, 5-step TD targets, batch 256 at 0.25 updates per env step, visit temperature 0.25 throughout"),
];

impl Config {
    /// The configuration of a named preset.
    pub fn preset(name: &str) -> crate::Result<Self> {
        let mut c = Config::default();
        match name {
            "tdmpc2" | "5" => {}
            "paper" => {
                c.enc_lr_scale = 1.0 / 3.0;
                c.num_pi_trajs = 32;
                c.discount = Some(0.99);
                c.entropy_coef = 1e-3;
            }
            "1" | "19" | "48" | "317" => c.set_model_size(name.parse().expect("a number"))?,
            "cpu" => {
                c.set_model_size(1)?;
                c.enc_dim = 128;
                c.mlp_dim = 256;
                c.latent_dim = 64;
                c.batch_size = 64;
                c.num_samples = 128;
                c.num_elites = 16;
                c.num_pi_trajs = 8;
                c.iterations = 4;
            }
            "zero" => {
                c = Config::preset("cpu")?;
                c.seed_steps = Some(250);
                c.tau = 0.1;
                c.td_steps = 5;
                c.batch_size = 256;
                c.utd = 0.25;
                c.visit_temperature_start = 0.25;
                // Gumbel MuZero's root search and LightZero's CartPole discount. With pUCT and the
                // derived discount (0.99 on CartPole-v1) seed 3 never passed 152 in 15k steps (its
                // prior collapsed onto one action) and seeds 3 and 4 with Gumbel kept dipping to
                // 400-470 (their shortest evaluation episodes ended after 150-330 steps; an end 300
                // steps away costs about 5% of the value at 0.99, 41% at 0.997). With Gumbel at
                // 0.997 both held 500 from 3,500 and 2,500 steps, and 4 of 5 seeds met the hold bar
                // over 30k steps. On CartPole-v0 it learns later than pUCT at 0.975 did (README).
                c.search = SearchRule::Gumbel;
                c.discount = Some(0.997);
                // mctx's value scale 0.1 adds (50 + max N) * 0.1 = 6.2 to the logit of the action
                // the search values higher (two actions: min-max scaled Q values are 0 and 1), so
                // the prior's target is 99.8% one action and collection greedy. At 0.02 (a 78/22
                // target) all five CartPole-v0 seeds held 195 from 750-1,500 env steps over 30k
                // (0.1: one seed by 1,500); on CartPole-v1 four seeds met the bar, as at 0.1, and
                // four held 475 by 5,000 steps (0.1: two) (results/told_zero_cartpole_v*/README.md).
                c.gumbel_value_scale = 0.02;
            }
            _ => {
                let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
                return Err(Error::Config(format!("unknown preset '{name}'; the presets are {}", names.join(", "))));
            }
        }
        Ok(c)
    }

    /// Sets the dimensions of one of TD-MPC2's model sizes.
    pub fn set_model_size(&mut self, size: u32) -> crate::Result<()> {
        let (enc_layers, enc, mlp, latent, q) = match size {
            1 => (2, 256, 384, 128, 2),
            5 => (2, 256, 512, 512, 5),
            19 => (3, 1024, 1024, 768, 5),
            48 => (4, 1792, 1792, 768, 5),
            317 => (5, 4096, 4096, 1376, 8),
            _ => return Err(Error::Config(format!("model_size must be one of 1, 5, 19, 48, 317, got {size}"))),
        };
        self.model_size = size;
        self.num_enc_layers = enc_layers;
        self.enc_dim = enc;
        self.mlp_dim = mlp;
        self.latent_dim = latent;
        self.num_q = q;
        Ok(())
    }
}

//! One typed configuration for every agent, with TD-MPC2's defaults, named presets,
//! `key=value` overrides, validation, and the values derived from the task.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::Error;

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
    pub td_target: String,
    /// TOLD-ZERO's root selection: "puct" (MuZero) or "gumbel" (Gumbel MuZero).
    pub search: String,
    /// Simulations per search.
    pub simulations: i64,
    /// How pUCT normalises Q values: "minmax" (MuZero: by the min and max seen in this
    /// search's tree) or "parent_and_siblings" (mctx's default: by the node's value and its
    /// visited children's Q, so that the children's Q spans [0, 1] at every node).
    pub qnorm: String,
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
    /// Search as a teacher: "none" (the TD-MPC2 policy loss alone), "replace" (cross-entropy
    /// to the search policy instead, MuZero's way; the default: on CartPole-v0 the policy loss
    /// alone collapsed the prior to one action, eval 9.8 at 1,000 steps, against 113.8 at 500
    /// with the teacher), or "add" (both).
    pub search_teacher: String,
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
            td_target: "expect".into(),
            search: "puct".into(),
            simulations: 25,
            qnorm: "minmax".into(),
            c1: 1.25,
            c2: 19652.0,
            dirichlet_alpha: 0.3,
            dirichlet_fraction: 0.25,
            visit_temperature_start: 1.0,
            visit_temperature_end: 0.25,
            visit_temperature_steps: 0,
            max_considered_actions: 16,
            gumbel_value_scale: 0.1,
            search_teacher: "replace".into(),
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
                c.search = "gumbel".into();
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

    /// The valid keys, in declaration order.
    pub fn keys() -> Vec<String> {
        match serde_json::to_value(Config::default()) {
            Ok(Value::Object(m)) => m.keys().cloned().collect(),
            _ => unreachable!("Config serialises to an object"),
        }
    }

    /// A preset with `key=value` overrides applied on top (see [`Config::apply`]).
    pub fn from_preset<S: AsRef<str>>(name: &str, overrides: &[S]) -> crate::Result<Self> {
        let mut c = Config::preset(name)?;
        c.apply(overrides)?;
        Ok(c)
    }

    /// Applies one `key=value` override and validates. Setting `model_size` sets its dimensions too.
    pub fn set(&mut self, assignment: &str) -> crate::Result<()> {
        self.apply(&[assignment])
    }

    /// Applies `key=value` overrides in order, then validates the result once (so related
    /// keys such as num_samples and num_elites can change together). On error the config
    /// is left as it was.
    pub fn apply<S: AsRef<str>>(&mut self, assignments: &[S]) -> crate::Result<()> {
        let mut next = self.clone();
        for a in assignments {
            next.assign(a.as_ref())?;
        }
        next.validate()?;
        *self = next;
        Ok(())
    }

    fn assign(&mut self, assignment: &str) -> crate::Result<()> {
        let (key, raw) = assignment
            .split_once('=')
            .ok_or_else(|| Error::Config(format!("--set expects key=value, got '{assignment}'")))?;
        let (key, raw) = (key.trim(), raw.trim());
        let mut map: Map<String, Value> = match serde_json::to_value(&*self) {
            Ok(Value::Object(m)) => m,
            _ => unreachable!("Config serialises to an object"),
        };
        let Some(current) = map.get(key) else {
            return Err(Error::Config(format!("unknown config key '{key}'{}; the keys are: {}", key_hint(key), Config::keys().join(", "))));
        };
        let bad = |what: &str| Error::Config(format!("bad value '{raw}' for {key}: expected {what}"));
        let optional = serde_json::to_value(Config::default()).ok().and_then(|d| d.get(key).cloned()) == Some(Value::Null);
        let current = if optional { &Value::Null } else { current };
        let value = match current {
            Value::Bool(_) => Value::Bool(raw.parse().map_err(|_| bad("true or false"))?),
            Value::Number(n) if n.is_u64() || n.is_i64() => Value::from(raw.parse::<i64>().map_err(|_| bad("an integer"))?),
            Value::Number(_) => Value::from(finite(raw.parse::<f64>().map_err(|_| bad("a number"))?).ok_or_else(|| bad("a finite number"))?),
            Value::String(_) => Value::String(raw.to_string()),
            // Optional keys: null (derive it) or a number.
            Value::Null | Value::Array(_) | Value::Object(_) => {
                if raw == "null" || raw == "auto" {
                    Value::Null
                } else if let Ok(i) = raw.parse::<u64>() {
                    Value::from(i)
                } else {
                    let x = raw.parse::<f64>().map_err(|_| bad("a number, or null to derive it"))?;
                    Value::from(finite(x).ok_or_else(|| bad("a finite number, or null to derive it"))?)
                }
            }
        };
        map.insert(key.to_string(), value);
        let mut next: Config = serde_json::from_value(Value::Object(map)).map_err(|e| {
            // Unsigned keys (buffer_size, eval_every, ...): serde's "expected u64" is not for users.
            if raw.parse::<i64>().is_ok_and(|i| i < 0) { bad("a non-negative integer") } else { bad(&e.to_string()) }
        })?;
        if key == "model_size" {
            next.set_model_size(next.model_size)?;
        }
        *self = next;
        Ok(())
    }

    /// Resolves the keys that depend on the run's length (`steps` env steps): a
    /// `visit_temperature_steps` of 0 becomes `steps` (the temperature anneals over the whole
    /// run). `told train`, `told sweep` and the Python agent (`total_steps=`) call it; an agent
    /// built from an unresolved config whose temperature would anneal refuses to start.
    pub fn resolve_run(&mut self, steps: u64) {
        if self.visit_temperature_steps == 0 {
            self.visit_temperature_steps = steps;
        }
    }

    /// Checks every key's range; the error names the key and its valid range.
    pub fn validate(&self) -> crate::Result<()> {
        let err = |key: &str, range: &str, v: &dyn std::fmt::Display| Err(Error::Config(format!("{key} = {v} is out of range: {range}")));
        let pos_i = [
            ("enc_dim", self.enc_dim),
            ("mlp_dim", self.mlp_dim),
            ("latent_dim", self.latent_dim),
            ("num_q", self.num_q),
            ("simnorm_dim", self.simnorm_dim),
            ("batch_size", self.batch_size),
            ("horizon", self.horizon),
            ("iterations", self.iterations),
            ("num_samples", self.num_samples),
            ("num_elites", self.num_elites),
            ("td_steps", self.td_steps),
        ];
        for (k, v) in pos_i {
            if v < 1 {
                return err(k, "at least 1", &v);
            }
        }
        if self.num_enc_layers < 1 {
            return err("num_enc_layers", "at least 1", &self.num_enc_layers);
        }
        if self.latent_dim % self.simnorm_dim != 0 {
            return err("latent_dim", &format!("a multiple of simnorm_dim ({})", self.simnorm_dim), &self.latent_dim);
        }
        if self.num_q < 2 {
            return err("num_q", "at least 2 (Q min/avg use two heads)", &self.num_q);
        }
        if self.num_bins < 2 {
            return err("num_bins", "at least 2", &self.num_bins);
        }
        if self.vmin >= self.vmax {
            return err("vmin", &format!("below vmax ({})", self.vmax), &self.vmin);
        }
        if self.log_std_min >= self.log_std_max {
            return err("log_std_min", &format!("below log_std_max ({})", self.log_std_max), &self.log_std_min);
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return err("dropout", "[0, 1)", &self.dropout);
        }
        for (k, v) in [("lr", self.lr), ("enc_lr_scale", self.enc_lr_scale), ("grad_clip_norm", self.grad_clip_norm), ("temperature", self.temperature), ("discount_denom", self.discount_denom)] {
            if !(v > 0.0 && v.is_finite()) {
                return err(k, "a positive number", &v);
            }
        }
        for (k, v) in [("tau", self.tau), ("rho", self.rho)] {
            if !(v > 0.0 && v <= 1.0) {
                return err(k, "(0, 1]", &v);
            }
        }
        for (k, v) in [("consistency_coef", self.consistency_coef), ("reward_coef", self.reward_coef), ("value_coef", self.value_coef), ("termination_coef", self.termination_coef), ("entropy_coef", self.entropy_coef)] {
            if !(v >= 0.0 && v.is_finite()) {
                return err(k, "a number >= 0", &v);
            }
        }
        if let Some(d) = self.discount
            && !(d > 0.0 && d <= 1.0)
        {
            return err("discount", "(0, 1], or null to derive it", &d);
        }
        if !(self.discount_min > 0.0 && self.discount_min <= self.discount_max && self.discount_max <= 1.0) {
            return err("discount_min", &format!("(0, discount_max = {}] with discount_max <= 1", self.discount_max), &self.discount_min);
        }
        if !(self.utd > 0.0 && self.utd.is_finite()) {
            return err("utd", "a positive number of updates per env step", &self.utd);
        }
        if self.num_pi_trajs < 0 || self.num_pi_trajs >= self.num_samples {
            return err("num_pi_trajs", &format!("[0, num_samples = {})", self.num_samples), &self.num_pi_trajs);
        }
        if self.num_elites > self.num_samples {
            return err("num_elites", &format!("at most num_samples = {}", self.num_samples), &self.num_elites);
        }
        if !(self.min_std > 0.0 && self.min_std <= self.max_std) {
            return err("min_std", &format!("(0, max_std = {}]", self.max_std), &self.min_std);
        }
        for (k, v) in [("eval_every", self.eval_every), ("eval_episodes", self.eval_episodes as u64), ("log_every", self.log_every)] {
            if v < 1 {
                return err(k, "at least 1", &v);
            }
        }
        if self.buffer_size < 1 {
            return err("buffer_size", "at least 1", &self.buffer_size);
        }
        for (k, v, allowed) in [
            ("td_target", &self.td_target, &["expect", "max"][..]),
            ("search", &self.search, &["puct", "gumbel"][..]),
            ("qnorm", &self.qnorm, &["minmax", "parent_and_siblings"][..]),
            ("search_teacher", &self.search_teacher, &["none", "replace", "add"][..]),
        ] {
            if !allowed.contains(&v.as_str()) {
                return err(k, &format!("one of {}", allowed.join(", ")), v);
            }
        }
        if !(self.gumbel_value_scale > 0.0 && self.gumbel_value_scale.is_finite()) {
            return err("gumbel_value_scale", "a positive number", &self.gumbel_value_scale);
        }
        for (k, v) in [("simulations", self.simulations), ("max_considered_actions", self.max_considered_actions)] {
            if v < 1 {
                return err(k, "at least 1", &v);
            }
        }
        if !(0.0..=1.0).contains(&self.dirichlet_fraction) {
            return err("dirichlet_fraction", "[0, 1]", &self.dirichlet_fraction);
        }
        for (k, v) in [("dirichlet_alpha", self.dirichlet_alpha), ("c1", self.c1), ("c2", self.c2)] {
            if !(v > 0.0) {
                return err(k, "a positive number", &v);
            }
        }
        for (k, v) in [("visit_temperature_start", self.visit_temperature_start), ("visit_temperature_end", self.visit_temperature_end), ("teacher_coef", self.teacher_coef)] {
            if !(v >= 0.0) {
                return err(k, "a number >= 0", &v);
            }
        }
        Ok(())
    }

    /// The values derived from the task (shown at start, saved in run.json).
    pub fn derive(&self, episode_length: usize, action_dim: usize) -> Derived {
        let t = episode_length as f64;
        let frac = t / self.discount_denom;
        let discount = self.discount.unwrap_or_else(|| ((frac - 1.0) / frac).clamp(self.discount_min, self.discount_max));
        let seed_steps = self.seed_steps.unwrap_or_else(|| 1000.max(5 * episode_length as u64));
        let iterations = self.iterations + if action_dim >= 20 { 2 } else { 0 };
        Derived { discount, seed_steps, iterations, episode_length, action_dim }
    }
}

/// `x` if it is finite (JSON, and so a Config, has no NaN or infinity).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// " (did you mean 'horizon'?)" for a misspelt config key, or nothing when no key is close.
fn key_hint(key: &str) -> String {
    let keys = Config::keys();
    let close = told_envs::closest(key, keys.iter().map(String::as_str), |k| 1.max(k.len() / 3));
    if close.is_empty() {
        String::new()
    } else {
        let quoted: Vec<String> = close.iter().map(|k| format!("'{k}'")).collect();
        format!(" (did you mean {}?)", quoted.join(" or "))
    }
}

/// Values computed from the configuration and the task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Derived {
    /// gamma: `discount`, or derived from the episode length.
    pub discount: f64,
    /// Random-action steps before learning (and updates made at their end).
    pub seed_steps: u64,
    /// MPPI iterations, 2 more for action spaces of 20 dims or more.
    pub iterations: i64,
    /// The task's episode length T (its time limit).
    pub episode_length: usize,
    /// The agent's action dimension (1 for a discrete action: one choice among n, which
    /// never adds MPPI iterations).
    pub action_dim: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn defaults_are_valid_and_every_preset_builds() {
        Config::default().validate().unwrap();
        for (name, _) in PRESETS {
            Config::preset(name).unwrap().validate().unwrap();
        }
        assert_eq!(Config::preset("19").unwrap().num_enc_layers, 3);
        assert_eq!(Config::preset("paper").unwrap().discount, Some(0.99));
        let e = Config::preset("huge").unwrap_err().to_string();
        assert!(e.contains("tdmpc2") && e.contains("cpu"), "{e}");
    }

    #[test]
    fn a_config_lacking_newer_keys_reads_with_their_defaults() {
        let mut v = serde_json::to_value(Config::preset("zero").unwrap()).unwrap();
        let m = v.as_object_mut().unwrap();
        m.remove("qnorm");
        m.remove("td_steps");
        let c: Config = serde_json::from_value(v.clone()).unwrap();
        assert_eq!((c.qnorm.as_str(), c.td_steps, c.batch_size), ("minmax", 1, 256));
        v.as_object_mut().unwrap().insert("qnrom".into(), json!("minmax"));
        assert!(serde_json::from_value::<Config>(v).is_err(), "unknown keys are still refused");
        let mut c = Config::default();
        let e = c.set("qnorm=siblings").unwrap_err().to_string();
        assert!(e.contains("parent_and_siblings"), "{e}");
        c.set("qnorm=parent_and_siblings").unwrap();
    }

    #[test]
    fn set_parses_by_type_and_rejects_bad_input() {
        let mut c = Config::default();
        c.set("horizon=5").unwrap();
        c.set("mpc=false").unwrap();
        c.set("lr=1e-3").unwrap();
        c.set("discount=0.99").unwrap();
        assert_eq!((c.horizon, c.mpc, c.lr, c.discount), (5, false, 1e-3, Some(0.99)));
        c.set("discount=null").unwrap();
        assert_eq!(c.discount, None);
        c.set("model_size=1").unwrap();
        assert_eq!((c.mlp_dim, c.latent_dim, c.num_q), (384, 128, 2));

        let e = c.set("horizn=5").unwrap_err().to_string();
        assert!(e.contains("unknown config key 'horizn'") && e.contains("horizon"), "{e}");
        let e = c.set("horizon=abc").unwrap_err().to_string();
        assert!(e.contains("expected an integer"), "{e}");
        let e = c.set("horizon=0").unwrap_err().to_string();
        assert!(e.contains("horizon = 0 is out of range"), "{e}");
        let e = c.set("tau=2").unwrap_err().to_string();
        assert!(e.contains("(0, 1]"), "{e}");
        let e = c.set("gumbel_value_scale=0").unwrap_err().to_string();
        assert!(e.contains("gumbel_value_scale") && e.contains("positive"), "{e}");
        c.set("gumbel_value_scale=0.02").unwrap();
        assert_eq!(c.gumbel_value_scale, 0.02);
        let e = c.set("model_size=7").unwrap_err().to_string();
        assert!(e.contains("1, 5, 19, 48, 317"), "{e}");
        let e = c.set("horizon").unwrap_err().to_string();
        assert!(e.contains("key=value"), "{e}");
        // A failed set leaves the config as it was.
        assert_eq!(c.horizon, 5);
    }

    #[test]
    fn derived_values_follow_tdmpc2() {
        let c = Config::default();
        // Pendulum: T = 200 -> (40 - 1) / 40 = 0.975; seed steps max(1000, 1000).
        let d = c.derive(200, 1);
        assert!((d.discount - 0.975).abs() < 1e-12);
        assert_eq!((d.seed_steps, d.iterations), (1000, 6));
        // dog-run: T = 500 (action repeat 2), 38 action dims -> clipped 0.99, 2500 seed steps, 8 iterations.
        let d = c.derive(500, 38);
        assert!((d.discount - 0.99).abs() < 1e-12);
        assert_eq!((d.seed_steps, d.iterations), (2500, 8));
        // Long episodes clip at 0.995; short ones at 0.95.
        assert_eq!(c.derive(1600, 4).discount, 0.995);
        assert_eq!(c.derive(10, 1).discount, 0.95);
    }

    #[test]
    fn non_finite_numbers_are_refused_naming_the_key() {
        let mut c = Config::default();
        for (set, key) in [("lr=nan", "lr"), ("lr=inf", "lr"), ("vmin=-inf", "vmin"), ("c1=1e400", "c1"), ("tau=NaN", "tau")] {
            let e = c.set(set).unwrap_err().to_string();
            assert!(e.contains(&format!("for {key}: expected a finite number")) && !e.contains("invalid type"), "{set}: {e}");
        }
        let e = c.set("discount=nan").unwrap_err().to_string();
        assert!(e.contains("for discount: expected a finite number, or null to derive it"), "{e}");
        let e = c.set("eval_every=-1").unwrap_err().to_string();
        assert!(e.contains("for eval_every: expected a non-negative integer"), "{e}");
        assert_eq!(c, Config::default());
    }

    #[test]
    fn unknown_keys_get_a_did_you_mean() {
        let mut c = Config::default();
        let e = c.set("horizn=5").unwrap_err().to_string();
        assert!(e.contains("unknown config key 'horizn' (did you mean 'horizon'?); the keys are:"), "{e}");
        let e = c.set("Simulation=5").unwrap_err().to_string();
        assert!(e.contains("(did you mean 'simulations'?)"), "{e}");
        let e = c.set("learning_rate=1e-3").unwrap_err().to_string();
        assert!(e.contains("unknown config key 'learning_rate'; the keys are:") && !e.contains("did you mean"), "{e}");
    }

    #[test]
    fn range_errors_name_one_key_and_its_value() {
        let mut c = Config::preset("zero").unwrap();
        let e = c.set("simulations=-1").unwrap_err().to_string();
        assert_eq!(e, "simulations = -1 is out of range: at least 1");
        let e = c.set("max_considered_actions=0").unwrap_err().to_string();
        assert!(e.contains("max_considered_actions = 0 is out of range: at least 1") && !e.contains("simulations"), "{e}");
        // eval_every=0 with eval_episodes=1: the message is about eval_every alone.
        let e = c.apply(&["eval_episodes=1", "eval_every=0"]).unwrap_err().to_string();
        assert!(e.contains("eval_every = 0 is out of range: at least 1") && !e.contains("eval_episodes") && !e.contains("10"), "{e}");
        let e = c.set("eval_episodes=0").unwrap_err().to_string();
        assert!(e.contains("eval_episodes = 0 is out of range: at least 1"), "{e}");
        let e = c.set("log_every=0").unwrap_err().to_string();
        assert!(e.contains("log_every = 0 is out of range: at least 1"), "{e}");
        let e = c.set("teacher_coef=-1").unwrap_err().to_string();
        assert!(e.contains("teacher_coef = -1 is out of range: a number >= 0"), "{e}");
        let e = c.set("c2=0").unwrap_err().to_string();
        assert!(e.contains("c2 = 0 is out of range: a positive number"), "{e}");
        let e = c.set("dirichlet_alpha=0").unwrap_err().to_string();
        assert!(e.contains("dirichlet_alpha = 0 is out of range: a positive number"), "{e}");
    }
}

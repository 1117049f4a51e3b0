//! Reading a config: `key=value` overrides parsed by each key's type, every key's range
//! checked, and errors that name the key, its valid range or the close key names.

use serde_json::{Map, Value};

use super::{Choice, Config, QNorm, SearchRule, TdHeads, TdTarget, Teacher};
use crate::Error;

impl Config {
    /// The valid keys, in declaration order.
    pub fn keys() -> Vec<String> {
        match serde_json::to_value(Config::default()) {
            Ok(Value::Object(m)) => m.keys().cloned().collect(),
            _ => unreachable!("Config serialises to an object"),
        }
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
            if let Some(names) = choice_names(key) {
                bad(&format!("one of {names}"))
            } else if raw.parse::<i64>().is_ok_and(|i| i < 0) {
                // Unsigned keys (buffer_size, eval_every, ...): serde's "expected u64" is not for users.
                bad("a non-negative integer")
            } else {
                bad(&e.to_string())
            }
        })?;
        if key == "model_size" {
            next.set_model_size(next.model_size)?;
        }
        *self = next;
        Ok(())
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
        if !(self.gumbel_value_scale > 0.0 && self.gumbel_value_scale.is_finite()) {
            return err("gumbel_value_scale", "a positive number", &self.gumbel_value_scale);
        }
        for (k, v) in [("simulations", self.simulations), ("max_considered_actions", self.max_considered_actions)] {
            if v < 1 {
                return err(k, "at least 1", &v);
            }
        }
        if self.explore_hold < 1 {
            return err("explore_hold", "at least 1 (1: fresh noise every step)", &self.explore_hold);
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
}

/// The names a choice key takes, or `None` for a key that is not a choice.
fn choice_names(key: &str) -> Option<String> {
    match key {
        "td_target" => Some(TdTarget::names()),
        "td_heads" => Some(TdHeads::names()),
        "search" => Some(SearchRule::names()),
        "qnorm" => Some(QNorm::names()),
        "search_teacher" => Some(Teacher::names()),
        _ => None,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PRESETS;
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
        assert_eq!((c.qnorm, c.td_steps, c.batch_size), (QNorm::MinMax, 1, 256));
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


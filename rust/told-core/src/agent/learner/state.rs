//! The learner's whole state in a checkpoint, and its optimisers' moments.

use std::path::Path;

use serde_json::{Value, json};
use tch::Tensor;

use super::Learner;
use crate::buffer::ReplayBuffer as Buffer;
use crate::{Error, Result};

impl Learner {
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

    /// Saves the whole state (model, target, optimiser moments, scale, counters, replay
    /// buffer) into `dir`.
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

    /// Restores a state written by [`Learner::save`] into a learner built with the same config.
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
        self.cpu_model = None;
        Ok(())
    }
}

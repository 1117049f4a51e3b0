//! The configuration of one run, resolved once: the preset, the `key=value` overrides and the
//! keys that depend on the run's length ([`Config::for_run`]), then what the task adds
//! ([`Resolved::new`]): the derived discount, seed steps and MPPI iterations, and the
//! planner's and the search's settings. `told train`, `told sweep`, `told bench` and the
//! Python agent all build their agents from a [`Resolved`]; nothing else has defaults.

use serde::{Deserialize, Serialize};

use super::{Config, SearchRule};
use crate::planner::mcts::{GumbelConfig, SearchConfig, SearchKind};
use crate::planner::mppi::{CPU_CHUNK_ROWS, MppiConfig};
use crate::{Error, Result};

/// What an agent needs to know of its task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Task {
    /// The flat observation size.
    pub obs_dim: usize,
    /// The action dimension A (continuous) or the number of actions n (discrete).
    pub action_dim: usize,
    /// Discrete actions (one of `action_dim`), or a box of `action_dim` in [-1, 1].
    pub discrete: bool,
    /// The episode length T (the task's time limit).
    pub episode_length: usize,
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

impl Derived {
    /// TD-MPC2's derived values: `discount = clip((T/d - 1) / (T/d), min, max)`, seed steps
    /// `max(1000, 5 T)`, and 2 more MPPI iterations for 20 or more action dimensions.
    pub fn new(cfg: &Config, episode_length: usize, action_dim: usize) -> Self {
        let t = episode_length as f64;
        let frac = t / cfg.discount_denom;
        let discount = cfg.discount.unwrap_or_else(|| ((frac - 1.0) / frac).clamp(cfg.discount_min, cfg.discount_max));
        let seed_steps = cfg.seed_steps.unwrap_or_else(|| 1000.max(5 * episode_length as u64));
        let iterations = cfg.iterations + if action_dim >= 20 { 2 } else { 0 };
        Derived { discount, seed_steps, iterations, episode_length, action_dim }
    }
}

impl Config {
    /// The configuration a run of `steps` env steps uses: `preset`, the `key=value`
    /// `overrides` in order, then the keys that depend on the run's length (a
    /// `visit_temperature_steps` of 0 becomes `steps`). `None` for a run of unknown length
    /// (such keys stay unresolved; [`Resolved::new`] refuses them where they matter).
    pub fn for_run<S: AsRef<str>>(preset: &str, overrides: &[S], steps: Option<u64>) -> Result<Self> {
        let mut c = Config::preset(preset)?;
        c.apply(overrides)?;
        if let Some(steps) = steps {
            c.resolve_run(steps);
        }
        Ok(c)
    }

    /// Resolves the keys that depend on the run's length (`steps` env steps): a
    /// `visit_temperature_steps` of 0 becomes `steps` (the temperature anneals over the whole
    /// run).
    pub fn resolve_run(&mut self, steps: u64) {
        if self.visit_temperature_steps == 0 {
            self.visit_temperature_steps = steps;
        }
    }
}

/// A run's configuration and what the task adds to it, fixed for the agent's life.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolved {
    config: Config,
    derived: Derived,
    task: Task,
}

impl Resolved {
    /// Validates `config` for `task` and derives what depends on the task. A discrete task
    /// whose visit temperature anneals over an unresolved length (`visit_temperature_steps
    /// = 0`) is refused: build the config with [`Config::for_run`] and the run's steps.
    pub fn new(config: Config, task: Task) -> Result<Self> {
        config.validate()?;
        if task.obs_dim == 0 || task.action_dim == 0 || task.episode_length == 0 {
            return Err(Error::Config(format!("a task needs a positive obs_dim, action_dim and episode_length, got {task:?}")));
        }
        if task.discrete && config.visit_temperature_steps == 0 && config.visit_temperature_start != config.visit_temperature_end {
            return Err(Error::Config(format!(
                "visit_temperature_steps = 0 means the run's length, which this agent was not told (the temperature anneals from {} to {}): \
                 resolve the config with Config::for_run(.., Some(steps)) (told train does; in Python pass total_steps=) or set visit_temperature_steps",
                config.visit_temperature_start, config.visit_temperature_end
            )));
        }
        let derived = Derived::new(&config, task.episode_length, if task.discrete { 1 } else { task.action_dim });
        Ok(Resolved { config, derived, task })
    }

    /// Every hyperparameter.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The values derived from the task.
    pub fn derived(&self) -> &Derived {
        &self.derived
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// MPPI's settings: the MPPI keys, the derived discount, iterations and action dimension.
    pub fn mppi(&self) -> MppiConfig {
        let (c, d) = (&self.config, &self.derived);
        MppiConfig {
            horizon: c.horizon,
            iterations: d.iterations,
            num_samples: c.num_samples,
            num_elites: c.num_elites,
            num_pi_trajs: c.num_pi_trajs,
            min_std: c.min_std,
            max_std: c.max_std,
            temperature: c.temperature,
            discount: d.discount,
            terminal_q: c.terminal_q,
            action_dim: d.action_dim as i64,
            eval_mean: c.mppi_eval_mean,
            soft_termination: c.mppi_soft_termination,
            chunk_rows: CPU_CHUNK_ROWS,
        }
    }

    /// The tree search's settings: the search keys and the derived discount.
    pub fn search(&self) -> SearchConfig {
        let c = &self.config;
        let kind = match c.search {
            SearchRule::Gumbel => SearchKind::Gumbel(GumbelConfig {
                max_considered: c.max_considered_actions as usize,
                value_scale: c.gumbel_value_scale,
                ..GumbelConfig::MCTX
            }),
            SearchRule::Puct => SearchKind::Puct,
        };
        SearchConfig {
            num_simulations: c.simulations as usize,
            c1: c.c1,
            c2: c.c2,
            discount: self.derived.discount,
            dirichlet_alpha: c.dirichlet_alpha,
            dirichlet_fraction: c.dirichlet_fraction,
            qnorm: c.qnorm,
            kind,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(discrete: bool, episode_length: usize, action_dim: usize) -> Task {
        Task { obs_dim: 4, action_dim, discrete, episode_length }
    }

    #[test]
    fn derived_values_follow_tdmpc2() {
        let c = Config::default();
        // Pendulum: T = 200 -> (40 - 1) / 40 = 0.975; seed steps max(1000, 1000).
        let d = Derived::new(&c, 200, 1);
        assert!((d.discount - 0.975).abs() < 1e-12);
        assert_eq!((d.seed_steps, d.iterations), (1000, 6));
        // dog-run: T = 500 (action repeat 2), 38 action dims -> clipped 0.99, 2500 seed steps, 8 iterations.
        let d = Derived::new(&c, 500, 38);
        assert!((d.discount - 0.99).abs() < 1e-12);
        assert_eq!((d.seed_steps, d.iterations), (2500, 8));
        // Long episodes clip at 0.995; short ones at 0.95.
        assert_eq!(Derived::new(&c, 1600, 4).discount, 0.995);
        assert_eq!(Derived::new(&c, 10, 1).discount, 0.95);
        // A discrete task is one choice: 38 actions add no MPPI iterations.
        let r = Resolved::new(Config::for_run("tdmpc2", &[] as &[&str], Some(1000)).unwrap(), task(true, 500, 38)).unwrap();
        assert_eq!((r.derived().iterations, r.derived().action_dim), (6, 1));
    }

    #[test]
    fn the_planner_and_the_search_take_every_setting_from_the_config() {
        let c = Config::for_run("zero", &["gumbel_value_scale=0.05", "max_considered_actions=3", "simulations=7", "qnorm=parent_and_siblings"], Some(100)).unwrap();
        let r = Resolved::new(c, task(true, 500, 2)).unwrap();
        let s = r.search();
        assert_eq!((s.num_simulations, s.discount, s.qnorm), (7, 0.997, super::super::QNorm::ParentAndSiblings));
        match s.kind {
            SearchKind::Gumbel(g) => assert_eq!((g.value_scale, g.max_considered), (0.05, 3)),
            k => panic!("the zero preset searches with Gumbel, got {k:?}"),
        }
        let c = Config::for_run("cpu", &["horizon=5", "terminal_q=false", "discount=0.9"], None).unwrap();
        let m = Resolved::new(c, task(false, 200, 3)).unwrap().mppi();
        assert_eq!((m.horizon, m.terminal_q, m.discount, m.action_dim, m.num_samples, m.iterations), (5, false, 0.9, 3, 128, 4));
    }

    #[test]
    fn an_annealed_visit_temperature_needs_the_run_length() {
        let anneal = ["visit_temperature_start=1.0", "visit_temperature_end=0.25"];
        let c = Config::for_run("zero", &anneal, None).unwrap();
        assert_eq!(c.visit_temperature_steps, 0);
        let err = Resolved::new(c.clone(), task(true, 200, 2)).unwrap_err().to_string();
        assert!(err.contains("visit_temperature_steps = 0") && err.contains("for_run") && err.contains("total_steps="), "{err}");
        // Continuous agents have no visit temperature.
        Resolved::new(c, task(false, 200, 2)).unwrap();
        let c = Config::for_run("zero", &anneal, Some(1000)).unwrap();
        assert_eq!(Resolved::new(c, task(true, 200, 2)).unwrap().config().visit_temperature_steps, 1000);
        // A temperature held constant needs no length.
        Resolved::new(Config::for_run("zero", &[] as &[&str], None).unwrap(), task(true, 200, 2)).unwrap();
    }
}

//! TOLD-ZERO (SPEC §3): TD-MPC2's world model and learner in a discrete action space, acting
//! by MuZero-style tree search over the latent model ([`SearchActor`]: pUCT or Gumbel), and
//! teaching the policy prior with the search's policy ([`SearchTeacher`]).
//!
//! Per env step: `act` (uniform random in the seed phase; then one search, the action sampled
//! from the visit counts at the scheduled temperature), `observe` (the transition and that
//! search's policy into the buffer: the teacher's target), `update` (as TD-MPC2's).

use std::path::Path;

use serde_json::Value;
use tch::Device;
use told_envs::Action;

use super::actor::SearchActor;
use super::learner::{Learner, UpdateInfo};
use super::objective::{Expectation, SearchTeacher};
use super::{Agent, Transition};
use crate::config::{Resolved, SearchRule};
use crate::probe::StepProbe;
use crate::{Error, Result};

/// The TOLD-ZERO agent.
pub struct ToldZero {
    learner: Learner,
    objective: SearchTeacher,
    search: SearchActor,
}

impl ToldZero {
    /// A fresh agent for a discrete task.
    pub fn new(cfg: Resolved, seed: u64, device: Device) -> Result<Self> {
        if !cfg.task().discrete {
            return Err(Error::Config("told-zero needs discrete actions: use tdmpc2 for a continuous task".into()));
        }
        let c = cfg.config();
        if c.explore_hold > 1 && c.search == SearchRule::Puct {
            return Err(Error::Config(format!(
                "explore_hold = {} holds the Gumbel search's root noise, but search = puct (its Dirichlet noise and visit sampling are drawn every step): set search=gumbel, or explore_hold=1",
                c.explore_hold
            )));
        }
        let objective = SearchTeacher { expectation: Expectation { td_target: c.td_target, td_heads: c.td_heads }, mode: c.search_teacher, coef: c.teacher_coef };
        let n = cfg.task().action_dim;
        let learner = Learner::new(cfg, seed, device, Some(n))?;
        let search = SearchActor::new(&learner);
        Ok(ToldZero { learner, objective, search })
    }

    pub fn learner(&self) -> &Learner {
        &self.learner
    }

    /// One update on a sampled batch.
    pub fn update_once(&mut self) -> Result<UpdateInfo> {
        self.learner.update_once(&self.objective)
    }

    /// The visit-count temperature at the current env step: linear from start to end over
    /// `visit_temperature_steps` (resolved before the agent is built).
    pub fn visit_temperature(&self) -> f64 {
        let c = self.learner.resolved().config();
        let span = c.visit_temperature_steps.max(1) as f64;
        let frac = (self.learner.env_steps() as f64 / span).min(1.0);
        c.visit_temperature_start + frac * (c.visit_temperature_end - c.visit_temperature_start)
    }
}

impl Agent for ToldZero {
    fn name(&self) -> &str {
        "told-zero"
    }

    fn act(&mut self, obs: &[&[f32]], _t0: &[bool], eval: bool) -> Result<Vec<Action>> {
        if let Some(random) = self.learner.seed_actions(obs.len(), eval) {
            return Ok(random);
        }
        let temperature = self.visit_temperature();
        let idx = self.search.act(&mut self.learner, obs, eval, temperature)?;
        super::discrete_actions(&idx)
    }

    /// Stores the transition with the search policy of its step (zeros for the seed phase's
    /// random actions: no target).
    fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        let n = self.learner.resolved().task().action_dim;
        let policy = self.search.take_policy().unwrap_or_else(|| vec![0.0; n]);
        self.learner.observe(t, Some(&policy))
    }

    fn update(&mut self, env_step: u64) -> Result<Option<Value>> {
        self.learner.update(env_step, &self.objective)
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        self.learner.load(dir)
    }

    fn enable_probe(&mut self) -> bool {
        self.search.probe = true;
        true
    }

    fn probe(&mut self, live: &[usize], obs: &[&[f32]], actions: &[Action], next_obs: &[&[f32]]) -> Result<Vec<StepProbe>> {
        let model = super::discrete::model_probe(&self.learner, obs, actions, next_obs)?;
        let Some(view) = self.search.last_eval() else {
            return Ok(model);
        };
        let n = view.num_actions;
        Ok(live
            .iter()
            .zip(model)
            .map(|(&b, m)| {
                let row = |x: &[f64]| x[b * n..(b + 1) * n].to_vec();
                StepProbe { root_value: view.root_value[b], prior: row(&view.prior), policy: row(&view.policy), visits: view.visits[b * n..(b + 1) * n].to_vec(), q: row(&view.q), ..m }
            })
            .collect())
    }

    learner_methods!();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, Task, Teacher};

    fn small_zero(extra: &[&str], steps: Option<u64>) -> Resolved {
        let mut set = vec!["enc_dim=16", "mlp_dim=16", "latent_dim=8", "batch_size=16"];
        set.extend_from_slice(extra);
        let c = Config::for_run("zero", &set, steps).unwrap();
        Resolved::new(c, Task { obs_dim: 4, action_dim: 2, discrete: true, episode_length: 200 }).unwrap()
    }

    #[test]
    fn the_visit_temperature_anneals_over_the_resolved_length() {
        crate::test_util::in_own_process("agent::told_zero::tests::the_visit_temperature_anneals_over_the_resolved_length", || {
            let cfg = small_zero(&["visit_temperature_start=1.0", "visit_temperature_end=0.25"], Some(1000));
            let mut agent = ToldZero::new(cfg, 0, Device::Cpu).unwrap();
            assert_eq!(agent.visit_temperature(), 1.0);
            for k in 0..500 {
                let obs = [0.0f32; 4];
                let a = Action::Discrete(k % 2);
                agent.learner.observe(&Transition { obs: &obs, action: &a, reward: 1.0, next_obs: &obs, terminated: false, truncated: false }, Some(&[0.0, 0.0])).unwrap();
            }
            assert!((agent.visit_temperature() - 0.625).abs() < 1e-12, "{}", agent.visit_temperature());
        });
    }

    #[test]
    fn the_seed_phase_gives_the_search_teacher_no_target() {
        crate::test_util::in_own_process("agent::told_zero::tests::the_seed_phase_gives_the_search_teacher_no_target", || {
            let mut agent = ToldZero::new(small_zero(&[], Some(1000)), 0, Device::Cpu).unwrap();
            assert!(agent.learner.env_steps() < agent.learner.derived().seed_steps);
            for k in 0..60 {
                let obs = [k as f32 * 0.01, 0.0, 0.0, 0.0];
                let next = [(k + 1) as f32 * 0.01, 0.0, 0.0, 0.0];
                let a = agent.act(&[&obs], &[k == 0], false).unwrap().pop().unwrap();
                agent.observe(&Transition { obs: &obs, action: &a, reward: 1.0, next_obs: &next, terminated: false, truncated: false }).unwrap();
            }
            // Every slice comes from the random seed phase: the teacher (replacing the TD-MPC2
            // policy loss in the zero preset) has nothing to teach. A uniform target would give
            // a cross-entropy of about ln 2.
            assert_eq!(agent.learner.resolved().config().search_teacher, Teacher::Replace);
            let info = agent.update_once().unwrap();
            assert_eq!(info.pi_loss, 0.0, "{info:?}");
        });
    }

    fn three_actions(extra: &[&str]) -> Resolved {
        let mut set = vec!["enc_dim=16", "mlp_dim=16", "latent_dim=8", "batch_size=16", "simulations=4", "seed_steps=16"];
        set.extend_from_slice(extra);
        let c = Config::for_run("zero", &set, Some(1000)).unwrap();
        Resolved::new(c, Task { obs_dim: 4, action_dim: 3, discrete: true, episode_length: 200 }).unwrap()
    }

    /// Steps the agent `n` times on one observation (no updates); the actions it took.
    fn collect(agent: &mut ToldZero, n: usize) -> Vec<usize> {
        let obs = [0.1f32, 0.0, 0.0, 0.0];
        (0..n)
            .map(|k| {
                let a = agent.act(&[&obs], &[k == 0], false).unwrap().pop().unwrap();
                agent.observe(&Transition { obs: &obs, action: &a, reward: -1.0, next_obs: &obs, terminated: false, truncated: false }).unwrap();
                match a {
                    Action::Discrete(i) => i,
                    other => panic!("a discrete action, got {other:?}"),
                }
            })
            .collect()
    }

    #[test]
    fn explore_hold_holds_the_seed_actions_and_the_gumbel_noise_for_its_blocks() {
        crate::test_util::in_own_process("agent::told_zero::tests::explore_hold_holds_the_seed_actions_and_the_gumbel_noise_for_its_blocks", || {
            // the seed phase: 16 random actions, constant over each block of 4, not all alike
            let mut held = ToldZero::new(three_actions(&["explore_hold=4"]), 0, Device::Cpu).unwrap();
            let a = collect(&mut held, 16);
            assert!(a.chunks(4).all(|b| b.iter().all(|&x| x == b[0])), "{a:?}");
            assert!(a.chunks(4).any(|b| b[0] != a[0]), "{a:?}");
            let mut fresh = ToldZero::new(three_actions(&[]), 0, Device::Cpu).unwrap();
            let f = collect(&mut fresh, 16);
            assert!(f.chunks(4).any(|b| b.iter().any(|&x| x != b[0])), "{f:?}");
            // after it: the root noise is one draw per block, scaled Gumbel, one row per root
            assert!(fresh.search.held_gumbel(&fresh.learner, 2).is_none());
            let mut noises = Vec::new();
            for _ in 0..8 {
                noises.push(held.search.held_gumbel(&held.learner, 2).unwrap());
                collect(&mut held, 1);
            }
            assert_eq!(noises[0].len(), 6);
            assert!(noises[0][..3] != noises[0][3..], "{:?}", noises[0]);
            assert!(noises[..4].iter().all(|n| *n == noises[0]) && noises[4..].iter().all(|n| *n == noises[4]));
            assert_ne!(noises[0], noises[4]);
            // and the search acts on it: within a block, on one observation and unchanged
            // parameters, the collecting action is the same
            let acts = collect(&mut held, 8);
            assert!(acts.chunks(4).all(|b| b.iter().all(|&x| x == b[0])), "{acts:?}");
        });
    }

    #[test]
    fn explore_hold_needs_the_gumbel_search() {
        let err = ToldZero::new(three_actions(&["explore_hold=2", "search=puct"]), 0, Device::Cpu).err().unwrap().to_string();
        assert!(err.contains("explore_hold = 2") && err.contains("search=gumbel"), "{err}");
        let zero = Config::for_run("zero", &["explore_hold=0"], Some(100)).unwrap_err().to_string();
        assert!(zero.contains("explore_hold"), "{zero}");
    }
}

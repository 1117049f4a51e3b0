//! `NativeAgent`: told-core's agents (tdmpc2, told, told-zero) for Python, through the
//! `Agent` trait the `told train` loop drives.

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use told_core::agent::{self, Agent, Algo, Learner, Transition};
use told_core::config::{Config, Resolved, Task};
use told_envs::Action;

/// A told-core error as the Python exception that fits it: configuration and input
/// errors as ValueError, the rest (libtorch, a non-finite loss) as RuntimeError.
fn to_py(e: told_core::Error) -> PyErr {
    match e {
        told_core::Error::Config(_) | told_core::Error::NonFiniteData { .. } | told_core::Error::Buffer(_) => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

/// A told agent: `tdmpc2` (continuous actions in [-1, 1]^A), `told` or `told-zero`
/// (discrete actions 0..n).
///
/// The methods are the `Agent` trait's, in the order `told train` calls them: `act`,
/// then per env step `observe` and `update(env_step)`. The agent keeps its own replay
/// buffer, seed phase and update schedule (`utd` updates per env step after
/// `seed_steps` random steps, and `seed_steps` updates at once at their end).
#[pyclass(module = "lightzero_adapter._native", unsendable)]
pub struct NativeAgent {
    agent: Box<dyn Agent + Send>,
    algo: &'static str,
    obs_dim: usize,
    n_actions: usize,
    discrete: bool,
    /// The environment's id, for errors about its data ("" until told).
    env_id: String,
}

impl NativeAgent {
    fn learner(&self) -> &Learner {
        self.agent.learner().expect("NativeAgent holds a TOLD agent")
    }

    fn rows<'a>(&self, obs: &'a PyReadonlyArray2<'_, f32>) -> PyResult<Vec<&'a [f32]>> {
        if obs.shape()[1] != self.obs_dim {
            return Err(PyValueError::new_err(format!(
                "{}: observations must have shape (batch, {}), got {:?}",
                self.algo,
                self.obs_dim,
                obs.shape()
            )));
        }
        let flat = obs.as_slice().map_err(|_| PyValueError::new_err("observations must be a C-contiguous float32 array"))?;
        Ok(flat.chunks(self.obs_dim.max(1)).collect())
    }

    fn action(&self, action: &Bound<'_, PyAny>) -> PyResult<Action> {
        let bad = |got: String| {
            let want = if self.discrete {
                format!("an integer in [0, {})", self.n_actions)
            } else {
                format!("{} floats in [-1, 1]", self.n_actions)
            };
            PyValueError::new_err(format!("{}: bad action {got}: expected {want}", self.algo))
        };
        let repr = || action.repr().map(|r| r.to_string()).unwrap_or_default();
        if self.discrete {
            let np = action.py().import("numpy")?;
            let flat: Vec<i64> = np.call_method1("ravel", (action,))?.call_method0("tolist")?.extract().map_err(|_| bad(repr()))?;
            match flat.as_slice() {
                [a] if *a >= 0 && (*a as usize) < self.n_actions => Ok(Action::Discrete(*a as usize)),
                _ => Err(bad(repr())),
            }
        } else {
            let np = action.py().import("numpy")?;
            let flat: Vec<f32> = np
                .call_method1("ravel", (np.call_method1("asarray", (action, "float32")).map_err(|_| bad(repr()))?,))?
                .call_method0("tolist")?
                .extract()
                .map_err(|_| bad(repr()))?;
            if flat.len() != self.n_actions {
                return Err(bad(format!("{} ({} values)", repr(), flat.len())));
            }
            Ok(Action::Continuous(flat))
        }
    }
}

#[pymethods]
impl NativeAgent {
    /// `NativeAgent(algo, obs_dim, n_actions, episode_length, seed, preset="cpu", overrides=(),
    /// device="cpu", total_steps=None, env_id="")`.
    ///
    /// `n_actions`: the action dimension (tdmpc2) or the number of discrete actions (told,
    /// told-zero). `overrides`: `key=value` strings, as `told train --set` takes them.
    /// `total_steps`: the run's length in env steps, for the keys that depend on it
    /// (`visit_temperature_steps = 0`, told-zero). `env_id`: named in errors about the data.
    /// Unknown algorithms, presets, keys or bad values raise ValueError naming the valid ones.
    #[new]
    #[pyo3(signature = (algo, obs_dim, n_actions, episode_length, seed, preset="cpu", overrides=Vec::new(), device="cpu", total_steps=None, env_id=""))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        algo: &str,
        obs_dim: usize,
        n_actions: usize,
        episode_length: usize,
        seed: u64,
        preset: &str,
        overrides: Vec<String>,
        device: &str,
        total_steps: Option<u64>,
        env_id: &str,
    ) -> PyResult<Self> {
        let kind = match Algo::parse(algo).map_err(to_py)? {
            Algo::Random => return Err(PyValueError::new_err("unknown algorithm 'random' for NativeAgent: use tdmpc2 (continuous actions), told or told-zero (discrete actions)")),
            a => a,
        };
        if obs_dim == 0 || n_actions == 0 || episode_length == 0 {
            return Err(PyValueError::new_err(format!(
                "{algo}: obs_dim, n_actions and episode_length must be positive (got {obs_dim}, {n_actions}, {episode_length})"
            )));
        }
        let discrete = kind.discrete() == Some(true);
        let cfg = Config::for_run(preset, &overrides, total_steps).map_err(to_py)?;
        let task = Task { obs_dim, action_dim: n_actions, discrete, episode_length };
        let device = told_core::device(device).map_err(to_py)?;
        let agent = agent::build(kind, Resolved::new(cfg, task).map_err(to_py)?, seed, device).map_err(to_py)?;
        Ok(NativeAgent { agent, algo: kind.name(), obs_dim, n_actions, discrete, env_id: env_id.to_string() })
    }

    /// `tdmpc2`, `told` or `told-zero`.
    #[getter]
    fn name(&self) -> &'static str {
        self.algo
    }

    /// True for told and told-zero (discrete actions).
    #[getter]
    fn discrete(&self) -> bool {
        self.discrete
    }

    /// The observation width.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The action dimension (tdmpc2) or the number of discrete actions.
    #[getter]
    fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// Gradient updates made so far.
    #[getter]
    fn updates(&self) -> u64 {
        self.learner().updates()
    }

    /// Random-action steps before learning (derived from the episode length unless set).
    #[getter]
    fn seed_steps(&self) -> u64 {
        self.learner().derived().seed_steps
    }

    /// Updates per env step after the seed phase.
    #[getter]
    fn utd(&self) -> f64 {
        self.learner().resolved().config().utd
    }

    /// Transitions in the agent's replay buffer (the open episode's included).
    #[getter]
    fn buffer_len(&self) -> usize {
        self.learner().buffer().len()
    }

    /// Episodes in the agent's replay buffer (the open one included).
    #[getter]
    fn buffer_episodes(&self) -> usize {
        self.learner().buffer().num_episodes()
    }

    /// One action per row of `obs` (float32, shape `(batch, obs_dim)`); `t0[i]`: row i is
    /// the first step of an episode. With `eval`, the deterministic action. Returns float32
    /// `(batch, n_actions)` in [-1, 1] (tdmpc2) or int64 `(batch,)` (told, told-zero).
    #[pyo3(signature = (obs, t0, eval=false))]
    fn act<'py>(&mut self, py: Python<'py>, obs: PyReadonlyArray2<'py, f32>, t0: Vec<bool>, eval: bool) -> PyResult<Bound<'py, PyAny>> {
        let rows = self.rows(&obs)?;
        if t0.len() != rows.len() {
            return Err(PyValueError::new_err(format!("{}: t0 has {} flags for {} observations", self.algo, t0.len(), rows.len())));
        }
        // libtorch's autograd engine refuses to run while the caller holds the GIL (it is
        // the torch wheel's, Python-aware): every call into the agent releases it.
        let agent = &mut self.agent;
        let actions = py.detach(|| agent.act(&rows, &t0, eval)).map_err(to_py)?;
        if self.discrete {
            let v: Vec<i64> = actions.iter().map(|a| if let Action::Discrete(i) = a { *i as i64 } else { -1 }).collect();
            Ok(PyArray1::from_vec(py, v).into_any())
        } else {
            let v: Vec<Vec<f32>> = actions.into_iter().map(|a| if let Action::Continuous(v) = a { v } else { Vec::new() }).collect();
            Ok(PyArray2::from_vec2(py, &v).map_err(|e| PyRuntimeError::new_err(e.to_string()))?.into_any())
        }
    }

    /// Stores one training-env transition (call once per env step, in order). `action` is
    /// what `act` returned for it (a row of floats in [-1, 1], or an integer).
    fn observe(
        &mut self,
        obs: PyReadonlyArray2<'_, f32>,
        action: &Bound<'_, PyAny>,
        reward: f64,
        next_obs: PyReadonlyArray2<'_, f32>,
        terminated: bool,
        truncated: bool,
    ) -> PyResult<()> {
        let o = self.rows(&obs)?;
        let n = self.rows(&next_obs)?;
        if o.len() != 1 || n.len() != 1 {
            return Err(PyValueError::new_err(format!("{}: observe takes one transition (obs of shape (1, {}))", self.algo, self.obs_dim)));
        }
        let action = self.action(action)?;
        self.agent
            .observe(&Transition { obs: o[0], action: &action, reward, next_obs: n[0], terminated, truncated })
            .map_err(|e| to_py(e.in_env(&self.env_id)))
    }

    /// The updates owed at training env step `env_step` (1-based, after its `observe`);
    /// returns the last update's metrics as a JSON string when one was logged.
    fn update(&mut self, py: Python<'_>, env_step: u64) -> PyResult<Option<String>> {
        let agent = &mut self.agent;
        Ok(py.detach(|| agent.update(env_step)).map_err(to_py)?.map(|v| v.to_string()))
    }

    /// Writes the agent's whole state (model, optimisers, buffer, counters) into `dir`.
    fn save(&self, dir: PathBuf) -> PyResult<()> {
        std::fs::create_dir_all(&dir).map_err(|e| PyRuntimeError::new_err(format!("{}: {e}", dir.display())))?;
        self.agent.save(&dir).map_err(to_py)
    }

    /// Restores a state written by `save`.
    fn load(&mut self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        let agent = &mut self.agent;
        py.detach(|| agent.load(&dir)).map_err(to_py)
    }

    /// The resolved config, derived values and parameter count, as a JSON string.
    fn describe(&self) -> String {
        self.agent.describe().to_string()
    }

    fn __repr__(&self) -> String {
        format!("NativeAgent('{}', obs_dim={}, n_actions={}, updates={})", self.algo, self.obs_dim, self.n_actions, self.learner().updates())
    }
}

/// The config keys `overrides` may set.
#[pyfunction]
pub fn config_keys() -> Vec<String> {
    Config::keys()
}

/// The resolved config of a preset (with overrides applied) as a JSON string.
#[pyfunction]
#[pyo3(signature = (preset="cpu", overrides=Vec::new()))]
pub fn preset_config(preset: &str, overrides: Vec<String>) -> PyResult<String> {
    let cfg = Config::for_run(preset, &overrides, None).map_err(to_py)?;
    serde_json::to_string(&cfg).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

//! `NativeEnv`: a `told_envs::Env` for Python.

use std::sync::{Mutex, MutexGuard};

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyNotImplementedError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use told_envs::{Action, Env, EnvError, EnvOptions, Space};

/// An `EnvError` as the Python exception that fits it.
fn to_py(e: EnvError) -> PyErr {
    let msg = e.to_string();
    match e {
        EnvError::UnknownId { .. }
        | EnvError::BadAction { .. }
        | EnvError::BadActionFor { .. }
        | EnvError::BadState { .. }
        | EnvError::BadOption { .. } => PyValueError::new_err(msg),
        EnvError::Unsupported { .. } => PyNotImplementedError::new_err(msg),
        EnvError::NotReset { .. } | EnvError::Python(_) => PyRuntimeError::new_err(msg),
    }
}

/// A told environment, made by `told_envs::make(id)`.
///
/// `reset(seed)` / `step(action)` follow gymnasium's semantics (`terminated` and
/// `truncated` apart; the time limit is the env's own). Observations are float32
/// arrays of the observation space's shape.
#[pyclass(module = "lightzero_adapter._native", frozen)]
pub struct NativeEnv {
    // `Env` is Send, not Sync; a Python object may be shared between threads.
    env: Mutex<Box<dyn Env>>,
    id: String,
    obs_space: Space,
    act_space: Space,
    max_steps: Option<usize>,
    backend: &'static str,
}

impl NativeEnv {
    /// The env, or a RuntimeError when another thread is using it (never blocks while
    /// holding the interpreter, which could deadlock).
    fn env(&self) -> PyResult<MutexGuard<'_, Box<dyn Env>>> {
        match self.env.try_lock() {
            Ok(g) => Ok(g),
            Err(std::sync::TryLockError::WouldBlock) => {
                Err(PyRuntimeError::new_err(format!("{}: the env is in use by another thread", self.id)))
            }
            Err(std::sync::TryLockError::Poisoned(p)) => Ok(p.into_inner()),
        }
    }

    fn bad_action(&self, got: String) -> PyErr {
        to_py(EnvError::BadActionFor { env: self.id.clone(), expected: self.act_space.to_string(), got })
    }

    /// A Python action as an `Action` of this env's action space.
    fn action(&self, py: Python<'_>, action: &Bound<'_, PyAny>) -> PyResult<Action> {
        let repr = || action.repr().map(|r| r.to_string()).unwrap_or_else(|_| "<action>".into());
        match &self.act_space {
            Space::Discrete { n } => {
                // int, numpy integer, 0-d integer array (what gymnasium's Discrete accepts)
                let ok = !action.is_instance_of::<pyo3::types::PyFloat>();
                match action.extract::<i64>() {
                    Ok(a) if ok && a >= 0 && (a as u64) < *n as u64 => Ok(Action::Discrete(a as usize)),
                    _ => Err(self.bad_action(repr())),
                }
            }
            Space::Box { shape, .. } => {
                if action.is_none() {
                    return Err(self.bad_action(repr()));
                }
                let np = py.import("numpy")?;
                let arr = np
                    .call_method1("asarray", (action, "float32"))
                    .map_err(|_| self.bad_action(repr()))?;
                let arr = arr.cast_into::<PyArrayDyn<f32>>().map_err(|_| self.bad_action(repr()))?;
                let n: usize = shape.iter().product();
                let same_shape = arr.shape() == shape.as_slice();
                if arr.len() != n || !(same_shape || arr.ndim() <= 1) {
                    return Err(self.bad_action(format!("{} of shape {:?}", repr(), arr.shape())));
                }
                let v: Vec<f32> = arr.readonly().as_array().iter().copied().collect();
                Ok(Action::Continuous(v))
            }
        }
    }

    fn obs<'py>(&self, py: Python<'py>, obs: Vec<f32>) -> PyResult<Bound<'py, PyAny>> {
        let a = PyArray1::from_vec(py, obs);
        match &self.obs_space {
            Space::Box { shape, .. } if shape.len() != 1 => Ok(a.reshape(shape.as_slice())?.into_any()),
            _ => Ok(a.into_any()),
        }
    }
}

fn space_dict<'py>(py: Python<'py>, space: &Space) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match space {
        Space::Discrete { n } => {
            d.set_item("kind", "discrete")?;
            d.set_item("n", *n)?;
        }
        Space::Box { low, high, shape } => {
            // the bounds are float32 values held as f64: the cast back is exact
            let f32s = |v: &[f64]| -> PyResult<Bound<'py, PyAny>> {
                let a = PyArray1::from_vec(py, v.iter().map(|x| *x as f32).collect());
                Ok(a.reshape(shape.as_slice())?.into_any())
            };
            d.set_item("kind", "box")?;
            d.set_item("low", f32s(low)?)?;
            d.set_item("high", f32s(high)?)?;
            d.set_item("shape", PyTuple::new(py, shape)?)?;
            d.set_item("dtype", "float32")?;
        }
    }
    Ok(d)
}

#[pymethods]
impl NativeEnv {
    /// `NativeEnv(id, action_repeat=None, gym_kwargs=None)`: `told_envs::make(id)`.
    ///
    /// `action_repeat` is for `dmc:` tasks, `gym_kwargs` (a JSON-serialisable dict)
    /// for `gym:` tasks. Unknown ids raise ValueError with the registry's suggestions.
    #[new]
    #[pyo3(signature = (id, action_repeat=None, gym_kwargs=None))]
    fn new(py: Python<'_>, id: &str, action_repeat: Option<usize>, gym_kwargs: Option<Bound<'_, PyDict>>) -> PyResult<Self> {
        let gym_kwargs = match gym_kwargs {
            None => None,
            Some(d) => {
                let text: String = py.import("json")?.call_method1("dumps", (d,))?.extract()?;
                let v: serde_json::Value =
                    serde_json::from_str(&text).map_err(|e| PyValueError::new_err(format!("gym_kwargs: {e}")))?;
                match v {
                    serde_json::Value::Object(m) => Some(m),
                    _ => return Err(PyValueError::new_err("gym_kwargs must be a dict")),
                }
            }
        };
        let env = told_envs::make(id, &EnvOptions { action_repeat, gym_kwargs }).map_err(to_py)?;
        Ok(NativeEnv {
            id: env.id().to_string(),
            obs_space: env.observation_space().clone(),
            act_space: env.action_space().clone(),
            max_steps: env.max_episode_steps(),
            backend: env.backend(),
            env: Mutex::new(env),
        })
    }

    /// The env's id (e.g. `CartPole-v1`, `gym:Ant-v5`, `dmc:dog-run`).
    #[getter]
    fn id(&self) -> &str {
        &self.id
    }

    /// `native`, `gymnasium` or `dm_control`.
    #[getter]
    fn backend(&self) -> &'static str {
        self.backend
    }

    /// The time limit (None: none); `step` sets `truncated` when it is reached.
    #[getter]
    fn max_episode_steps(&self) -> Option<usize> {
        self.max_steps
    }

    /// `{"kind": "discrete", "n": n}` or
    /// `{"kind": "box", "low": float32 array, "high": ..., "shape": tuple, "dtype": "float32"}`.
    #[getter]
    fn observation_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        space_dict(py, &self.obs_space)
    }

    /// The action space, as `observation_space` describes spaces.
    #[getter]
    fn action_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        space_dict(py, &self.act_space)
    }

    /// Starts an episode; `seed` reseeds as gymnasium's `reset(seed=seed)` does.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&self, py: Python<'py>, seed: Option<Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyAny>> {
        let seed = match seed {
            None => None,
            Some(s) if s.is_none() => None,
            Some(s) => Some(s.extract::<u64>().map_err(|_| {
                let r = s.repr().map(|r| r.to_string()).unwrap_or_default();
                PyValueError::new_err(format!("{}: seed must be a non-negative integer below 2**64, got {r}", self.id))
            })?),
        };
        let obs = self.env()?.reset(seed).map_err(to_py)?;
        self.obs(py, obs)
    }

    /// One step: `(obs, reward, terminated, truncated)`. Discrete actions: an int
    /// (or numpy integer); Box actions: an array-like of the space's shape.
    fn step<'py>(&self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<(Bound<'py, PyAny>, f64, bool, bool)> {
        let action = self.action(py, action)?;
        let s = self.env()?.step(&action).map_err(to_py)?;
        Ok((self.obs(py, s.obs)?, s.reward, s.terminated, s.truncated))
    }

    /// The simulator state as float64 (NotImplementedError where the env has none).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = self.env()?.state().map_err(to_py)?;
        Ok(PyArray1::from_vec(py, s))
    }

    /// Sets the simulator state (an array-like of `len(state())` numbers).
    fn set_state(&self, py: Python<'_>, state: &Bound<'_, PyAny>) -> PyResult<()> {
        let arr = py
            .import("numpy")?
            .call_method1("asarray", (state, "float64"))
            .and_then(|a| a.call_method0("ravel"))
            .map_err(|e| PyValueError::new_err(format!("{}: bad state: {e}", self.id)))?;
        let arr = arr.cast_into::<PyArray1<f64>>().map_err(|e| PyValueError::new_err(e.to_string()))?;
        let v = arr.readonly().as_array().to_vec();
        self.env()?.set_state(&v).map_err(to_py)
    }

    fn __repr__(&self) -> String {
        format!("NativeEnv('{}', backend='{}', obs={}, action={})", self.id, self.backend, self.obs_space, self.act_space)
    }
}

/// Every named env id: `[(id, backend), ...]`, native ones first.
#[pyfunction]
pub fn registry() -> Vec<(&'static str, &'static str)> {
    told_envs::registry().into_iter().map(|e| (e.id, e.backend)).collect()
}

/// Named ids close to `id`, closest first.
#[pyfunction]
pub fn suggest(id: &str) -> Vec<&'static str> {
    told_envs::suggest(id)
}

//! gymnasium and dm_control environments through Python (pyo3).
//!
//! Both backends drive a small helper module (the Python source in `HELPER`)
//! that owns the Python-side env; data crosses the boundary as `bytes`
//! (observations as float32, bounds and states as float64), so each step is
//! one Python call.
//!
//! # The interpreter
//!
//! In a host Python (the `lightzero_adapter._native` extension) the running
//! interpreter is used. Embedded (the `told` binary, the integration tests) the
//! interpreter is started on first use, and the site-packages of the told
//! virtual environment are added with `site.addsitedir`: `$VIRTUAL_ENV` first,
//! then `$TOLD_VENV`, then the environment whose `python` the crate was built
//! against (pyo3's build configuration). A missing package becomes an
//! [`EnvError::Python`] that says to run `scripts/bootstrap.sh`.
//!
//! # dm_control seeding
//!
//! A suite task draws everything random from `task.random`, a
//! `numpy.random.RandomState`; `suite.load(domain, task, task_kwargs={"random": seed})`
//! creates it as `RandomState(seed)`. [`DmcEnv`]'s `reset(Some(seed))` reseeds that
//! generator in place (`task.random.seed(seed)`, which sets the same state as
//! `RandomState(seed)`) and then calls `env.reset()`: the episode is the very one a
//! freshly loaded `suite.load(..., task_kwargs={"random": seed})` gives on its first
//! reset, without recompiling the model (about a second for dog). `reset(None)`
//! continues the generator's stream; a new env starts from OS entropy, as dm_control
//! does with `random=None`. Seeds must be below 2^32 (numpy's `RandomState`).

use std::ffi::CStr;
use std::sync::OnceLock;

use pyo3::exceptions::PyImportError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyModule, PyTuple};

use crate::{Action, Env, EnvError, Result, Space, Step};

/// What to do when a Python package is missing.
const BOOTSTRAP_HINT: &str = "run scripts/bootstrap.sh to install the told virtual environment (gymnasium, Box2D, dm_control), \
then `eval \"$(scripts/bootstrap.sh --env)\"` so that VIRTUAL_ENV (or TOLD_VENV) points at it";

/// Interpreter set-up and error reporting (standard library only: it runs before the
/// told venv is on `sys.path`).
const SETUP: &CStr = cr#"
import os
import sys
import traceback


def setup(embedded, venvs, unset_home):
    """Prepares the interpreter; embedded, adds the told venv's site-packages."""
    if not embedded:
        return []
    if unset_home:
        os.environ.pop("PYTHONHOME", None)
    if not getattr(sys, "argv", None):
        sys.argv = ["told"]
    import site

    ver = "python%d.%d" % sys.version_info[:2]
    sites = []
    for venv in venvs:
        if not venv:
            continue
        venv = os.path.abspath(venv)
        if os.path.isfile(venv) or os.path.basename(os.path.dirname(venv)) == "bin":
            # a python executable: its environment is two levels up
            venv = os.path.dirname(os.path.dirname(venv))
        sp = os.path.join(venv, "lib", ver, "site-packages")
        if os.path.isdir(sp) and sp not in sys.path and sp not in sites:
            sites.append(sp)
    if not sites:
        return []
    before = list(sys.path)
    for sp in sites:
        site.addsitedir(sp)
    added = [p for p in sys.path if p not in before]
    # the venv goes before the base interpreter's own site-packages
    at = next((i for i, p in enumerate(before) if p.rstrip("/").endswith(("site-packages", "dist-packages"))), len(before))
    sys.path[:] = before[:at] + added + before[at:]
    return sites


def describe(exc):
    """`Type: message (at file:line in function)` for an exception."""
    name = type(exc).__name__
    msg = str(exc)
    text = name + (": " + msg if msg else "")
    tb = traceback.extract_tb(exc.__traceback__)
    if tb:
        fr = tb[-1]
        text += " (at %s:%d in %s)" % (fr.filename, fr.lineno, fr.name)
    return text


def is_missing_package(exc):
    mod = type(exc).__module__ or ""
    return isinstance(exc, ImportError) or (type(exc).__name__ == "DependencyNotInstalled" and mod.startswith("gymnasium"))


def context():
    return "Python %d.%d.%d at %s, VIRTUAL_ENV=%s" % (
        sys.version_info[0], sys.version_info[1], sys.version_info[2], sys.prefix,
        os.environ.get("VIRTUAL_ENV", "(unset)"))


"#;

/// The Python side of both backends.
const HELPER: &CStr = cr#"
import json
import math
import warnings

import numpy as np


def _flat32(x):
    return np.ascontiguousarray(x, dtype=np.float32).ravel().tobytes()


def _f64(x):
    return np.ascontiguousarray(x, dtype=np.float64).ravel().tobytes()


def _space(sp):
    from gymnasium import spaces

    if isinstance(sp, spaces.Discrete):
        return ("discrete", int(sp.n), int(sp.start), "")
    if isinstance(sp, spaces.Box):
        return ("box", _f64(sp.low), _f64(sp.high), tuple(int(d) for d in sp.shape))
    return ("other", repr(sp), 0, "")


class Gym:
    def __init__(self, env_id, kwargs_json):
        import gymnasium

        kwargs = json.loads(kwargs_json) if kwargs_json else {}
        self.env = gymnasium.make(env_id, **kwargs)
        self.obs_space = _space(self.env.observation_space)
        self.act_space = _space(self.env.action_space)
        spec = self.env.spec
        self.max_steps = None if spec is None or spec.max_episode_steps is None else int(spec.max_episode_steps)
        asp = self.env.action_space
        self.act_dtype = getattr(asp, "dtype", None)
        self.act_shape = getattr(asp, "shape", None)

    def reset(self, seed):
        obs, _info = self.env.reset() if seed is None else self.env.reset(seed=seed)
        return _flat32(obs)

    def _out(self, out):
        obs, reward, terminated, truncated, _info = out
        return (_flat32(obs), float(reward), bool(terminated), bool(truncated))

    def step_discrete(self, a):
        return self._out(self.env.step(int(a)))

    def step_box(self, buf):
        a = np.frombuffer(buf, dtype=np.float32).astype(self.act_dtype).reshape(self.act_shape)
        return self._out(self.env.step(a))

    def get_state(self):
        u = self.env.unwrapped
        if not hasattr(u, "state"):
            return ("unsupported", None)
        if u.state is None:
            return ("notreset", None)
        try:
            return ("ok", _f64(u.state))
        except (TypeError, ValueError):
            return ("unsupported", None)

    def state_len(self):
        u = self.env.unwrapped
        if not hasattr(u, "state"):
            return -1
        if u.state is None:
            return -2
        try:
            return int(np.asarray(u.state, dtype=np.float64).size)
        except (TypeError, ValueError):
            return -1

    def set_state(self, buf):
        u = self.env.unwrapped
        old = np.asarray(u.state)
        new = np.frombuffer(buf, dtype=np.float64).copy()
        u.state = new.astype(old.dtype if old.dtype.kind == "f" else np.float64).reshape(old.shape)


def _import_suite():
    with warnings.catch_warnings():
        # importing dm_control probes OpenGL backends (glfw warns without a display)
        warnings.simplefilter("ignore")
        from dm_control import suite
    return suite


def dmc_tasks(domain):
    suite = _import_suite()
    return [t for d, t in suite.ALL_TASKS if d == domain]


class Dmc:
    def __init__(self, domain, task, action_repeat):
        suite = _import_suite()
        if (domain, task) not in suite.ALL_TASKS:
            raise LookupError(domain, task)
        self.env = suite.load(domain, task)
        self.repeat = int(action_repeat)
        spec = self.env.action_spec()
        self.act_shape = tuple(int(d) for d in spec.shape)
        self.act_low = _f64(np.broadcast_to(spec.minimum, spec.shape))
        self.act_high = _f64(np.broadcast_to(spec.maximum, spec.shape))
        self.obs_dim = int(sum(int(np.prod(s.shape)) for s in self.env.observation_spec().values()))
        # the env's own time limit, in env steps (suite default: 1000)
        limit = getattr(self.env, "_step_limit", 1000)
        self.step_limit = None if limit is None or math.isinf(limit) else int(round(limit))
        self.max_steps = None if self.step_limit is None else -(-self.step_limit // self.repeat)

    def _obs(self, ts):
        return np.concatenate([np.asarray(v, dtype=np.float32).ravel() for v in ts.observation.values()]).tobytes()

    def reset(self, seed):
        if seed is not None:
            self.env.task.random.seed(seed)
        return self._obs(self.env.reset())

    def step(self, buf):
        a = np.frombuffer(buf, dtype=np.float32).astype(np.float64).reshape(self.act_shape)
        total = 0.0
        for _ in range(self.repeat):
            ts = self.env.step(a)
            total += float(ts.reward) if ts.reward is not None else 0.0
            if ts.last():
                break
        terminated = truncated = False
        if ts.last():
            e = self.env
            if hasattr(e, "_step_count") and self.step_limit is not None:
                truncated = e._step_count >= e._step_limit
            else:
                truncated = ts.discount is not None and float(ts.discount) > 0.0
            terminated = not truncated
        return (self._obs(ts), total, terminated, truncated)

    def get_state(self):
        return _f64(self.env.physics.get_state())

    def state_len(self):
        return int(self.env.physics.get_state().size)

    def set_state(self, buf):
        p = self.env.physics
        p.set_state(np.frombuffer(buf, dtype=np.float64).copy())
        p.forward()
"#;

// ---------------------------------------------------------------------------
// The interpreter and the helper module.

static INIT: OnceLock<std::result::Result<(), String>> = OnceLock::new();
static SETUP_MODULE: PyOnceLock<Py<PyModule>> = PyOnceLock::new();
static MODULE: PyOnceLock<Py<PyModule>> = PyOnceLock::new();

/// The set-up module, compiled once per interpreter.
fn setup_module(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    let m = SETUP_MODULE.get_or_try_init(py, || {
        PyModule::from_code(py, SETUP, c"<told_envs.python.setup>", c"told_envs_python_setup").map(Bound::unbind)
    })?;
    Ok(m.bind(py))
}

/// The helper module (needs numpy), compiled once per interpreter, after the set-up.
fn helper(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    let m = MODULE.get_or_try_init(py, || {
        PyModule::from_code(py, HELPER, c"<told_envs.python>", c"told_envs_python").map(Bound::unbind)
    })?;
    Ok(m.bind(py))
}

/// Starts (embedded) or joins (host) the interpreter, once; every Python-backed env
/// calls it. A program embedding Python may call it first thing in `main`, before it
/// starts threads (it may set `PYTHONHOME` for a moment, see [`set_python_home`]).
pub fn init() -> Result<()> {
    INIT.get_or_init(|| {
        // Not yet initialized: we are embedded (no host Python in this process).
        let embedded = Python::try_attach(|_| ()).is_none();
        let set_home = embedded && set_python_home();
        if embedded {
            Python::initialize();
        }
        let venvs: Vec<String> = [
            std::env::var("VIRTUAL_ENV").ok(),
            std::env::var("TOLD_VENV").ok(),
            option_env!("TOLD_ENVS_BUILD_PYTHON").map(str::to_string),
        ]
        .into_iter()
        .flatten()
        .filter(|s| !s.is_empty())
        .collect();
        Python::attach(|py| {
            setup_module(py)
                .and_then(|m| m.call_method1("setup", (embedded, venvs, set_home)).map(drop))
                .map_err(|e| e.to_string())
        })
    })
    .clone()
    .map_err(|e| EnvError::Python(format!("could not set up the Python interpreter: {e}")))
}

/// Embedded, before the interpreter starts: points `PYTHONHOME` at the installation
/// whose libpython this crate links (unless `PYTHONHOME` is set), so that the standard
/// library matches libpython whatever `python3` comes first on `PATH` (Python would
/// otherwise derive its home from that). The helper's `setup` removes it again, so
/// child processes do not inherit it. Returns whether it was set.
fn set_python_home() -> bool {
    let (Some(home), Some(ver)) = (option_env!("TOLD_ENVS_PYTHON_HOME"), option_env!("TOLD_ENVS_PYTHON_VERSION")) else {
        return false;
    };
    if std::env::var_os("PYTHONHOME").is_some()
        || !std::path::Path::new(home).join("lib").join(format!("python{ver}")).join("os.py").is_file()
    {
        return false;
    }
    #[allow(unsafe_code)]
    // SAFETY: runs once (inside `INIT`), before the interpreter exists. The hazard is
    // another thread reading the environment at the same moment; `told` makes its
    // envs before it starts threads, and a program that embeds told-envs and starts
    // threads first can call [`init`] at the top of `main`.
    unsafe {
        std::env::set_var("PYTHONHOME", home);
    }
    true
}

/// Runs `f` with the interpreter attached; Python exceptions become [`EnvError::Python`].
fn with_py<R>(f: impl for<'py> FnOnce(Python<'py>, &Bound<'py, PyModule>) -> PyResult<R>) -> Result<R> {
    init()?;
    Python::attach(|py| {
        let s = setup_module(py).map_err(|e| EnvError::Python(e.to_string()))?;
        let h = helper(py).map_err(|e| py_error(py, s, &e))?;
        f(py, h).map_err(|e| py_error(py, s, &e))
    })
}

/// The exception's text, with the bootstrap hint when a package is missing
/// (`s`: the set-up module).
fn py_error(py: Python<'_>, s: &Bound<'_, PyModule>, e: &PyErr) -> EnvError {
    let value = e.value(py);
    if let Some(tb) = e.traceback(py) {
        let _ = value.setattr("__traceback__", tb);
    }
    let text = s
        .call_method1("describe", (value,))
        .and_then(|s| s.extract::<String>())
        .unwrap_or_else(|_| e.to_string());
    let missing = e.is_instance_of::<PyImportError>(py)
        || s.call_method1("is_missing_package", (value,)).and_then(|b| b.extract::<bool>()).unwrap_or(false);
    if missing {
        let ctx = s.call_method0("context").and_then(|c| c.extract::<String>()).unwrap_or_default();
        EnvError::Python(format!("{text}; a Python package is missing ({ctx}): {BOOTSTRAP_HINT}"))
    } else {
        EnvError::Python(text)
    }
}

// ---------------------------------------------------------------------------
// Conversions.

fn f32s(b: &Bound<'_, PyBytes>) -> Vec<f32> {
    b.as_bytes().chunks_exact(4).map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn f64s(b: &[u8]) -> Vec<f64> {
    b.chunks_exact(8).map(|c| f64::from_ne_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect()
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_ne_bytes()).collect()
}

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_ne_bytes()).collect()
}

/// A gymnasium space, as the helper's `_space` describes it.
fn to_space(env: &str, what: &str, t: &Bound<'_, PyAny>) -> PyResult<std::result::Result<Space, EnvError>> {
    let kind: String = t.get_item(0)?.extract()?;
    Ok(match kind.as_str() {
        "discrete" => {
            let n: usize = t.get_item(1)?.extract()?;
            let start: i64 = t.get_item(2)?.extract()?;
            if start != 0 {
                Err(EnvError::Unsupported { env: env.into(), what: format!("a Discrete {what} space with start={start}") })
            } else {
                Ok(Space::Discrete { n })
            }
        }
        "box" => {
            let low = f64s(t.get_item(1)?.cast::<PyBytes>()?.as_bytes());
            let high = f64s(t.get_item(2)?.cast::<PyBytes>()?.as_bytes());
            let shape: Vec<usize> = t.get_item(3)?.extract()?;
            Ok(Space::Box { low, high, shape })
        }
        _ => {
            let repr: String = t.get_item(1)?.extract()?;
            Err(EnvError::Unsupported { env: env.into(), what: format!("the {what} space {repr} (only Box and Discrete)") })
        }
    })
}

fn to_step(t: &Bound<'_, PyAny>) -> PyResult<Step> {
    let t = t.cast::<PyTuple>()?;
    Ok(Step {
        obs: f32s(t.get_item(0)?.cast::<PyBytes>()?),
        reward: t.get_item(1)?.extract()?,
        terminated: t.get_item(2)?.extract()?,
        truncated: t.get_item(3)?.extract()?,
    })
}

fn opt_usize(v: &Bound<'_, PyAny>) -> PyResult<Option<usize>> {
    v.extract()
}

// ---------------------------------------------------------------------------
// gymnasium.

/// A gymnasium env made by `gymnasium.make(id, **kwargs)` (with gymnasium's own
/// wrappers, `TimeLimit` included), so `reset(Some(seed))` gives the very episode
/// that `gymnasium.make(id).reset(seed=seed)` gives.
pub struct GymEnv {
    id: String,
    handle: Py<PyAny>,
    obs_space: Space,
    act_space: Space,
    max_steps: Option<usize>,
    reset_done: bool,
}

impl GymEnv {
    /// `gymnasium.make(id, **kwargs)`; `id` may carry the `gym:` prefix.
    pub fn new(id: &str, kwargs: Option<serde_json::Map<String, serde_json::Value>>) -> Result<Self> {
        let gym_id = id.strip_prefix("gym:").unwrap_or(id);
        let named = crate::registry().iter().any(|e| e.id == gym_id && e.backend == "gymnasium");
        let env_id = if named { gym_id.to_string() } else { format!("gym:{gym_id}") };
        let kwargs_json = kwargs.map(|m| serde_json::Value::Object(m).to_string());
        let (handle, obs_space, act_space, max_steps) = with_py(|_, h| {
            let handle = h.getattr("Gym")?.call1((gym_id, kwargs_json))?;
            let obs_space = to_space(&env_id, "observation", &handle.getattr("obs_space")?)?;
            let act_space = to_space(&env_id, "action", &handle.getattr("act_space")?)?;
            let max_steps = opt_usize(&handle.getattr("max_steps")?)?;
            Ok((handle.unbind(), obs_space, act_space, max_steps))
        })?;
        Ok(GymEnv { id: env_id, handle, obs_space: obs_space?, act_space: act_space?, max_steps, reset_done: false })
    }
}

impl Env for GymEnv {
    fn id(&self) -> &str {
        &self.id
    }
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.max_steps
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        let obs = with_py(|py, _| {
            let b = self.handle.bind(py).call_method1("reset", (seed,))?;
            Ok(f32s(b.cast::<PyBytes>()?))
        })?;
        self.reset_done = true;
        Ok(obs)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        self.act_space.check_action(action).map_err(|e| e.for_env(&self.id))?;
        if !self.reset_done {
            return Err(EnvError::NotReset { env: self.id.clone() });
        }
        with_py(|py, _| {
            let env = self.handle.bind(py);
            let out = match action {
                Action::Discrete(a) => env.call_method1("step_discrete", (*a,))?,
                Action::Continuous(v) => env.call_method1("step_box", (PyBytes::new(py, &f32_bytes(v)),))?,
            };
            to_step(&out)
        })
    }
    fn state(&self) -> Result<Vec<f64>> {
        let (code, data) = with_py(|py, _| {
            let t = self.handle.bind(py).call_method0("get_state")?;
            let code: String = t.get_item(0)?.extract()?;
            let data: Option<Vec<u8>> = t.get_item(1)?.extract::<Option<Bound<'_, PyBytes>>>()?.map(|b| b.as_bytes().to_vec());
            Ok((code, data))
        })?;
        match (code.as_str(), data) {
            ("ok", Some(d)) => Ok(f64s(&d)),
            ("notreset", _) => Err(EnvError::NotReset { env: self.id.clone() }),
            _ => Err(EnvError::Unsupported { env: self.id.clone(), what: "state() (env.unwrapped has no `state` vector)".into() }),
        }
    }
    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        let n: i64 = with_py(|py, _| self.handle.bind(py).call_method0("state_len")?.extract())?;
        match n {
            -2 => Err(EnvError::NotReset { env: self.id.clone() }),
            n if n < 0 => Err(EnvError::Unsupported {
                env: self.id.clone(),
                what: "set_state() (env.unwrapped has no `state` vector)".into(),
            }),
            n if n as usize != state.len() => {
                Err(EnvError::BadState { env: self.id.clone(), expected: n as usize, got: state.len() })
            }
            _ => with_py(|py, _| {
                self.handle.bind(py).call_method1("set_state", (PyBytes::new(py, &f64_bytes(state)),))?;
                Ok(())
            }),
        }
    }
    fn backend(&self) -> &'static str {
        "gymnasium"
    }
}

// ---------------------------------------------------------------------------
// dm_control.

/// A dm_control suite task with a flattened observation (the observation dict's
/// values, flattened, concatenated in dict order, as float32) and an action repeat.
///
/// Each `step` repeats the action `action_repeat` times (summing the rewards,
/// stopping early when the episode ends), so `max_episode_steps` is
/// `ceil(time limit in env steps / action_repeat)` (dog-run: 500 for the default
/// 1000 and repeat 2). An end at the time limit (discount 1) is `truncated`, any other
/// end `terminated`. After an episode ends, `step` fails until `reset`. Seeding: see
/// the module docs.
pub struct DmcEnv {
    id: String,
    handle: Py<PyAny>,
    obs_space: Space,
    act_space: Space,
    max_steps: Option<usize>,
    action_repeat: usize,
    needs_reset: bool,
}

impl DmcEnv {
    /// `dm_control.suite.load(domain, task)` for `"domain-task"` (the `dmc:` prefix is
    /// optional): the split is at the first '-', and '-' in the task becomes '_'
    /// (`dog-run` → `("dog", "run")`, `ball_in_cup-catch`, `cartpole-swingup-sparse`).
    pub fn new(task: &str, action_repeat: usize) -> Result<Self> {
        let task = task.strip_prefix("dmc:").unwrap_or(task);
        let id = format!("dmc:{task}");
        if action_repeat == 0 {
            return Err(EnvError::BadOption { env: id, msg: "action_repeat must be at least 1".into() });
        }
        let Some((domain, name)) = task.split_once('-') else {
            return Err(EnvError::UnknownId {
                id,
                hint: "; dm_control ids are dmc:<domain>-<task>, e.g. dmc:dog-run".into(),
            });
        };
        let name = name.replace('-', "_");
        let made = with_py(|py, h| match h.getattr("Dmc")?.call1((domain, name.as_str(), action_repeat)) {
            Ok(handle) => Ok(Ok(handle.unbind())),
            Err(e) if e.is_instance_of::<pyo3::exceptions::PyLookupError>(py) => {
                let tasks: Vec<String> = h.call_method1("dmc_tasks", (domain,))?.extract()?;
                Ok(Err(tasks))
            }
            Err(e) => Err(e),
        })?;
        let handle = match made {
            Ok(h) => h,
            Err(tasks) => {
                let hint = if tasks.is_empty() {
                    format!("; dm_control.suite has no domain '{domain}'")
                } else {
                    format!("; dm_control.suite's domain '{domain}' has no task '{name}' (its tasks: {})", tasks.join(", "))
                };
                return Err(EnvError::UnknownId { id, hint });
            }
        };
        with_py(|py, _| {
            let env = handle.bind(py);
            let obs_dim: usize = env.getattr("obs_dim")?.extract()?;
            let shape: Vec<usize> = env.getattr("act_shape")?.extract()?;
            let low = f64s(env.getattr("act_low")?.cast::<PyBytes>()?.as_bytes());
            let high = f64s(env.getattr("act_high")?.cast::<PyBytes>()?.as_bytes());
            let max_steps = opt_usize(&env.getattr("max_steps")?)?;
            Ok(DmcEnv {
                id: id.clone(),
                handle: handle.clone_ref(py),
                obs_space: Space::uniform_box(f64::NEG_INFINITY, f64::INFINITY, &[obs_dim]),
                act_space: Space::Box { low, high, shape },
                max_steps,
                action_repeat,
                needs_reset: true,
            })
        })
    }

    /// Environment steps per agent step.
    pub fn action_repeat(&self) -> usize {
        self.action_repeat
    }
}

impl Env for DmcEnv {
    fn id(&self) -> &str {
        &self.id
    }
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.max_steps
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        if let Some(s) = seed
            && s > u64::from(u32::MAX)
        {
            return Err(EnvError::BadOption {
                env: self.id.clone(),
                msg: format!("seed {s} is too large: dm_control seeds numpy's RandomState, which takes seeds below 2^32"),
            });
        }
        let obs = with_py(|py, _| {
            let b = self.handle.bind(py).call_method1("reset", (seed,))?;
            Ok(f32s(b.cast::<PyBytes>()?))
        })?;
        self.needs_reset = false;
        Ok(obs)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        self.act_space.check_action(action).map_err(|e| e.for_env(&self.id))?;
        if self.needs_reset {
            return Err(EnvError::NotReset { env: self.id.clone() });
        }
        let Action::Continuous(v) = action else {
            return Err(EnvError::BadActionFor { env: self.id.clone(), expected: self.act_space.to_string(), got: action.describe() });
        };
        let step = with_py(|py, _| {
            let out = self.handle.bind(py).call_method1("step", (PyBytes::new(py, &f32_bytes(v)),))?;
            to_step(&out)
        })?;
        if step.terminated || step.truncated {
            self.needs_reset = true;
        }
        Ok(step)
    }
    fn state(&self) -> Result<Vec<f64>> {
        with_py(|py, _| {
            let b = self.handle.bind(py).call_method0("get_state")?;
            Ok(f64s(b.cast::<PyBytes>()?.as_bytes()))
        })
    }
    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        let n: usize = with_py(|py, _| self.handle.bind(py).call_method0("state_len")?.extract())?;
        if n != state.len() {
            return Err(EnvError::BadState { env: self.id.clone(), expected: n, got: state.len() });
        }
        with_py(|py, _| {
            self.handle.bind(py).call_method1("set_state", (PyBytes::new(py, &f64_bytes(state)),))?;
            Ok(())
        })
    }
    fn backend(&self) -> &'static str {
        "dm_control"
    }
}

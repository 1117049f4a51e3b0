//! gymnasium and dm_control environments through Python (pyo3).
//! (Placeholder until the backend lands.)

use crate::{Action, Env, EnvError, Result, Space, Step};

/// A gymnasium env made by `gymnasium.make(id, **kwargs)`.
pub struct GymEnv;

impl GymEnv {
    pub fn new(id: &str, _kwargs: Option<serde_json::Map<String, serde_json::Value>>) -> Result<Self> {
        Err(EnvError::Unsupported { env: format!("gym:{id}"), what: "the Python backend".into() })
    }
}

/// A dm_control suite task with a flattened observation.
pub struct DmcEnv;

impl DmcEnv {
    pub fn new(task: &str, _action_repeat: usize) -> Result<Self> {
        Err(EnvError::Unsupported { env: format!("dmc:{task}"), what: "the Python backend".into() })
    }
}

macro_rules! unsupported_env {
    ($t:ty) => {
        impl Env for $t {
            fn id(&self) -> &str { unreachable!() }
            fn observation_space(&self) -> &Space { unreachable!() }
            fn action_space(&self) -> &Space { unreachable!() }
            fn max_episode_steps(&self) -> Option<usize> { unreachable!() }
            fn reset(&mut self, _: Option<u64>) -> Result<Vec<f32>> { unreachable!() }
            fn step(&mut self, _: &Action) -> Result<Step> { unreachable!() }
            fn state(&self) -> Result<Vec<f64>> { unreachable!() }
            fn set_state(&mut self, _: &[f64]) -> Result<()> { unreachable!() }
            fn backend(&self) -> &'static str { unreachable!() }
        }
    };
}
unsupported_env!(GymEnv);
unsupported_env!(DmcEnv);

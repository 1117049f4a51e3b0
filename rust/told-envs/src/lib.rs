//! Environments for told.
//!
//! Every task is an [`Env`]: gymnasium's API in Rust, with `terminated` and
//! `truncated` kept apart. Native environments ([`native`]) reproduce gymnasium
//! 1.4 exactly (dynamics, rewards, flags, and the seeding of `reset(seed)`);
//! other tasks run in gymnasium or dm_control through Python ([`python`]).
//! [`make`] builds any of them from an id; [`registry`] lists the named ones.

pub mod native;
pub mod pyscript;
#[cfg(feature = "python")]
pub mod python;
mod registry;
mod space;
mod wrappers;

pub use registry::{EnvInfo, EnvOptions, closest, make, registry, suggest};
pub use space::{Action, Space};
pub use wrappers::UnitActions;

/// The outcome of one environment step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub obs: Vec<f32>,
    pub reward: f64,
    /// The episode reached a terminal state of the MDP (do not bootstrap).
    pub terminated: bool,
    /// The episode was cut by the time limit (bootstrap from `obs`).
    pub truncated: bool,
}

/// Errors from environments. Each names the problem and, where there is one, the fix.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("unknown env id '{id}'{hint}; `told envs` lists the native and named ids; any gymnasium id works as gym:<ID>, any dm_control task as dmc:<domain>-<task>")]
    UnknownId { id: String, hint: String },
    #[error("bad action for {env}: expected an element of {expected}, got {got}")]
    BadActionFor { env: String, expected: String, got: String },
    #[error("bad action: expected an element of {expected}, got {got}")]
    BadAction { expected: String, got: String },
    #[error("bad state for {env}: expected {expected} values, got {got}")]
    BadState { env: String, expected: usize, got: usize },
    #[error("{env}: step() called before reset()")]
    NotReset { env: String },
    #[error("{what} is not supported by {env}")]
    Unsupported { env: String, what: String },
    #[error("bad option for {env}: {msg}")]
    BadOption { env: String, msg: String },
    #[error("Python backend: {0}")]
    Python(String),
}

impl EnvError {
    /// Attach the env id to a [`EnvError::BadAction`].
    pub fn for_env(self, env: &str) -> Self {
        match self {
            EnvError::BadAction { expected, got } => EnvError::BadActionFor { env: env.to_string(), expected, got },
            e => e,
        }
    }
}

pub type Result<T, E = EnvError> = std::result::Result<T, E>;

/// A reinforcement-learning environment with gymnasium's semantics.
///
/// `reset(Some(seed))` reseeds the env's generator exactly as gymnasium's
/// `env.reset(seed=seed)` does (for native envs: the same initial state as
/// gymnasium for that seed); `reset(None)` continues the generator's stream.
/// Time limits are part of the env: `step` sets `truncated` when the episode
/// reaches [`Env::max_episode_steps`], as gymnasium's `TimeLimit` wrapper does.
pub trait Env: Send {
    /// The id this env was made from (e.g. `CartPole-v1`, `gym:BipedalWalker-v3`, `dmc:dog-run`).
    fn id(&self) -> &str;
    fn observation_space(&self) -> &Space;
    /// The action space as the task defines it (continuous tasks: the task's own bounds).
    fn action_space(&self) -> &Space;
    /// The time limit, as gymnasium's registry gives it (None: no limit).
    fn max_episode_steps(&self) -> Option<usize>;
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>>;
    fn step(&mut self, action: &Action) -> Result<Step>;
    /// The simulator state: the vector gymnasium's `env.unwrapped.state` holds.
    fn state(&self) -> Result<Vec<f64>>;
    /// Sets the simulator state (the time-limit counter is left as it is).
    fn set_state(&mut self, state: &[f64]) -> Result<()>;
    /// Which backend runs it: `native`, `gymnasium` or `dm_control`.
    fn backend(&self) -> &'static str;
}

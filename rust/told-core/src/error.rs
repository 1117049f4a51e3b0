//! The errors of told-core. Each names the problem and, where there is one, the fix.

/// Any failure of a run.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Env(#[from] told_envs::EnvError),
    #[error(transparent)]
    Results(#[from] crate::results::ResultsError),
    #[error(transparent)]
    Buffer(#[from] crate::buffer::BufferError),
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("{0}")]
    Config(String),
    #[error("the {loss} loss is {value} at env step {step}; the run stopped (the last good checkpoint is kept)")]
    NonFinite { loss: String, value: f64, step: u64 },
    /// What an environment returned (or an action given to it) is NaN or infinite. `env`
    /// names the environment (empty until the caller that knows it fills it in, see
    /// [`Error::in_env`]).
    #[error("{}: the {what} at env step {step} is {value}; the run stopped before storing it (the last good checkpoint is kept)", env_label(.env))]
    NonFiniteData { env: String, what: String, value: f64, step: u64 },
    /// A stop was requested (SIGINT, SIGTERM); the run checkpointed at env step `step`.
    #[error("interrupted at env step {step} (checkpointed there; --resume goes on)")]
    Interrupted { step: u64 },
}

fn env_label(env: &str) -> &str {
    if env.is_empty() { "the environment" } else { env }
}

impl Error {
    /// Names the environment `id` in a [`Error::NonFiniteData`] that does not name one yet.
    pub fn in_env(self, id: &str) -> Self {
        match self {
            Error::NonFiniteData { env, what, value, step } if env.is_empty() => Error::NonFiniteData { env: id.to_string(), what, value, step },
            e => e,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

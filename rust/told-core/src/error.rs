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
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

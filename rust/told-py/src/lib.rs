//! `lightzero_adapter._native`: the Rust envs (and later agents) for Python.
//!
//! [`NativeEnv`] wraps any env `told_envs::make` builds (native Rust ports, and, through
//! the host interpreter, gymnasium and dm_control tasks). `lightzero_adapter.envs`
//! puts a `gymnasium.Env` face on it.
use pyo3::prelude::*;

mod env;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<env::NativeEnv>()?;
    m.add_function(wrap_pyfunction!(env::registry, m)?)?;
    m.add_function(wrap_pyfunction!(env::suggest, m)?)?;
    Ok(())
}

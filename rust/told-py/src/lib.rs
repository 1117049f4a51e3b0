//! `lightzero_adapter._native`: the Rust envs and agents for Python.
//!
//! [`NativeEnv`] wraps any env `told_envs::make` builds (native Rust ports, and, through
//! the host interpreter, gymnasium and dm_control tasks). `lightzero_adapter.envs`
//! puts a `gymnasium.Env` face on it. [`NativeAgent`](agent::NativeAgent) wraps told-core's
//! agents (tdmpc2, told, told-zero) behind the `Agent` trait; `lightzero_adapter.policy`
//! puts a DI-engine policy face on it. libtorch is not linked with an rpath: the package's
//! `__init__` imports torch first, which loads the wheel's libtorch into the process.
use pyo3::prelude::*;

mod agent;
mod env;
mod results;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<env::NativeEnv>()?;
    m.add_function(wrap_pyfunction!(env::registry, m)?)?;
    m.add_function(wrap_pyfunction!(env::suggest, m)?)?;
    m.add_class::<agent::NativeAgent>()?;
    m.add_function(wrap_pyfunction!(agent::config_keys, m)?)?;
    m.add_function(wrap_pyfunction!(agent::preset_config, m)?)?;
    m.add_class::<results::RunWriter>()?;
    m.add_function(wrap_pyfunction!(cli, m)?)?;
    Ok(())
}

/// The `told` command line on `argv` (the program name first), in this process: what the
/// package's `told` console script (`lightzero_adapter.cli`) runs. Returns the exit status.
/// The GIL is released for the whole command (runs and sweeps take minutes to hours).
#[pyfunction]
fn cli(py: Python<'_>, argv: Vec<String>) -> u8 {
    let args: Vec<std::ffi::OsString> = argv.into_iter().map(Into::into).collect();
    py.detach(|| told_cli::main_with_args(args))
}

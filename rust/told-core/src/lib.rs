//! The told algorithms: agents, the training loop, evaluation, and the result format.

pub mod agent;
pub mod buffer;
pub mod config;
mod error;
pub mod eval;
pub mod layers;
pub mod math;
pub mod optim;
pub mod planner;
pub mod progress;
pub mod results;
pub mod train;
pub mod world_model;

pub use error::{Error, Result};

/// The libtorch device for a `--device` name (`cpu`, `cuda`, `cuda:N`).
pub fn device(name: &str) -> Result<tch::Device> {
    let err = |m: String| Err(Error::Config(m));
    match name {
        "cpu" => Ok(tch::Device::Cpu),
        "cuda" if tch::Cuda::is_available() => Ok(tch::Device::Cuda(0)),
        "cuda" => err("--device cuda: no CUDA device is visible to libtorch (use --device cpu)".into()),
        s => match s.strip_prefix("cuda:").and_then(|n| n.parse::<usize>().ok()) {
            Some(i) if (i as i64) < tch::Cuda::device_count() => Ok(tch::Device::Cuda(i)),
            Some(i) => err(format!("--device cuda:{i}: only {} CUDA devices are visible", tch::Cuda::device_count())),
            None => err(format!("unknown device '{s}': use cpu, cuda or cuda:N")),
        },
    }
}

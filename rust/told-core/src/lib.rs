//! The told algorithms. The libtorch link is checked here; the agents build on it.

pub mod results;

/// The libtorch device for a `--device` name (`cpu`, `cuda`, `cuda:N`).
pub fn device(name: &str) -> Result<tch::Device, String> {
    match name {
        "cpu" => Ok(tch::Device::Cpu),
        "cuda" => {
            if tch::Cuda::is_available() { Ok(tch::Device::Cuda(0)) } else { Err("--device cuda: no CUDA device is visible to libtorch (use --device cpu)".into()) }
        }
        s => match s.strip_prefix("cuda:").and_then(|n| n.parse::<usize>().ok()) {
            Some(i) if (i as i64) < tch::Cuda::device_count() => Ok(tch::Device::Cuda(i)),
            Some(i) => Err(format!("--device cuda:{i}: only {} CUDA devices are visible", tch::Cuda::device_count())),
            None => Err(format!("unknown device '{s}': use cpu, cuda or cuda:N")),
        },
    }
}

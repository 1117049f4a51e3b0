//! The told algorithms: TD-MPC2, bare TOLD and TOLD-ZERO on the TOLD world model, their
//! planners, the training loop and the run folder (see `docs/architecture.md`).
//!
//! | module | what |
//! |---|---|
//! | [`config`] | every hyperparameter, presets, `key=value` overrides; [`Resolved`]: a run's config and what the task adds |
//! | [`agent`] | the [`Agent`] trait and the agents, composed of a [`Learner`], a policy objective and an actor |
//! | [`world_model`], [`layers`], [`math`] | TOLD: encoder, latent dynamics, reward, Q ensemble, policy; NormedLinear, SimNorm; symlog, two-hot |
//! | [`planner`] | MPPI ([`planner::mppi`]) and the batched tree search ([`planner::mcts`]) |
//! | [`inference`] | the search's CPU path: a plain-Rust copy of the model ([`inference::FrozenModel`]), fused kernels |
//! | [`buffer`] | the replay buffer: episodes, slices of H+1, n-step fields |
//! | [`train`], [`eval`], [`probe`] | the training loop and evaluation; what an evaluation's search and model saw |
//! | [`results`], [`checkpoint`], [`lock`], [`progress`] | the run folder: run.json, eval.csv, train.jsonl, checksummed checkpoints, the writer's lock; the progress line |
//! | [`draws`] | a tape of every random draw, for the tests against the official code |
//! | [`flops`] | the matmul arithmetic the layers run, counted for the benchmarks |
//!
//! The names most code needs are re-exported here.

pub mod agent;
pub mod buffer;
pub mod checkpoint;
pub mod config;
pub mod draws;
mod error;
pub mod eval;
pub mod flops;
pub mod inference;
pub mod layers;
pub mod lock;
pub mod math;
mod optim;
pub mod planner;
pub mod probe;
pub mod progress;
pub mod results;
pub mod train;
pub mod world_model;

pub use agent::{Agent, Algo, Learner, RandomAgent, TdMpc2, Told, ToldZero, Transition, UpdateInfo};
pub use config::{Config, Resolved, Task};
pub use train::{TrainOptions, train};

#[cfg(test)]
pub(crate) mod test_util {
    /// Runs `check` in a child process that runs only the test `name`, so no test on another
    /// thread draws from libtorch's global generator in between (tests share it).
    pub fn in_own_process(name: &str, check: impl FnOnce()) {
        const CHILD: &str = "TOLD_TEST_OWN_PROCESS";
        if std::env::var_os(CHILD).is_some() {
            return check();
        }
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args([name, "--exact", "--test-threads=1"])
            .env(CHILD, "1")
            .output()
            .unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success() && text.contains("1 passed"), "{text}");
    }
}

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

//! Live rerun recordings: `told train --rerun FILE.rrd` (or `--rerun-connect ADDR`) starts the
//! sink `told_harness/rerun_sink.py` (compiled into the binary, run by the project's Python
//! as `python -c`, so it needs rerun-sdk but not the package) and the run's writer pipes its
//! records to it as JSON lines (`told_core::results::RunWriter::stream_to`). The sink must say
//! `ready` before training starts, so a missing or broken rerun fails the command at once.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};

use anyhow::{Context, bail};

/// Where the recording goes.
#[derive(Clone, Debug)]
pub enum Target {
    /// An `.rrd` file.
    Save(PathBuf),
    /// A running viewer (`rerun`), e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
}

impl Target {
    /// `--rerun FILE` / `--rerun-connect ADDR` (at most one of them).
    pub fn from_args(save: Option<PathBuf>, connect: Option<String>) -> anyhow::Result<Option<Self>> {
        match (save, connect) {
            (Some(_), Some(_)) => bail!("give --rerun FILE.rrd or --rerun-connect ADDR, not both"),
            (Some(p), None) => Ok(Some(Target::Save(p))),
            (None, Some(a)) => Ok(Some(Target::Connect(a))),
            (None, None) => Ok(None),
        }
    }

    /// The arguments that pass this target on to another `told train`.
    pub fn train_args(&self) -> Vec<String> {
        match self {
            Target::Save(p) => vec!["--rerun".into(), p.display().to_string()],
            Target::Connect(a) => vec!["--rerun-connect".into(), a.clone()],
        }
    }
}

/// The sink's source, `told_harness/rerun_sink.py` (also used by `scripts/to_rrd.py`).
const SINK: &str = include_str!("../../../told_harness/rerun_sink.py");

/// The running sink process.
pub struct Sink {
    child: Child,
}

/// A run's name in a recording: `algo/env/variant/seed_N`, the variant being the folder that
/// holds the run folder when that is called `seed_<...>` (a sweep's `<out>/<variant>/seed_N`),
/// else the run folder's own name. `told_harness.rerun_sink.run_name` follows the same rule, so
/// a live stream and `scripts/to_rrd.py` name a run alike.
pub fn run_name(algo: &str, env: &str, out: &std::path::Path, seed: u64) -> String {
    let abs = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    let own = abs.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let variant = if own.starts_with("seed_") {
        abs.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    } else {
        own
    };
    let variant = if variant.is_empty() { "run".to_string() } else { variant };
    format!("{algo}/{}/{variant}/seed_{seed}", env.replace(':', "_"))
}

/// Starts the sink for a recording called `name` (one entity tree per run inside it) and
/// returns it with the pipe to write records into.
pub fn start(target: &Target, name: &str) -> anyhow::Result<(Sink, ChildStdin)> {
    let py = told_envs::pyscript::project_python();
    let mut cmd = Command::new(&py);
    cmd.args(["-c", SINK, "--name", name]);
    match target {
        Target::Save(p) => cmd.arg("--save").arg(p),
        Target::Connect(a) => cmd.arg("--connect").arg(a),
    };
    let hint = "the rerun stream needs the project's Python environment (eval \"$(scripts/bootstrap.sh --env)\")";
    let mut child = cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start the rerun sink with `{}`; {hint}", py.display()))?;
    let stdout = child.stdout.take().expect("piped stdout");
    let mut line = String::new();
    let ready = BufReader::new(stdout).read_line(&mut line).is_ok() && line.trim() == "ready";
    if !ready {
        let _ = child.kill();
        let status = child.wait().ok();
        bail!("the rerun sink (told_harness/rerun_sink.py on `{}`) did not start (exit {status:?}, said {:?}); {hint}", py.display(), line.trim());
    }
    let stdin = child.stdin.take().expect("piped stdin");
    Ok((Sink { child }, stdin))
}

impl Sink {
    /// Waits for the sink to write out the recording (call after the stream is closed).
    pub fn finish(mut self) -> anyhow::Result<()> {
        let status = self.child.wait().context("waiting for the rerun sink")?;
        if !status.success() {
            bail!("the rerun sink failed ({status}); the run's files are complete");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::run_name;
    use std::path::Path;

    #[test]
    fn a_run_is_named_by_algo_env_variant_and_seed() {
        assert_eq!(run_name("tdmpc2", "Pendulum-v1", Path::new("results/fig5/mppi/seed_3"), 3), "tdmpc2/Pendulum-v1/mppi/seed_3");
        assert_eq!(run_name("tdmpc2", "dmc:dog-run", Path::new("/tmp/x/my_run"), 0), "tdmpc2/dmc_dog-run/my_run/seed_0");
        assert_ne!(run_name("random", "CartPole-v1", Path::new("a/seed_0"), 0), run_name("random", "CartPole-v1", Path::new("b/seed_0"), 0));
    }
}

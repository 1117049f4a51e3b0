//! `told`: the command-line tool of the told benchmark harness.

mod bench;
mod regress;
mod stream;
mod sweep;
mod verify;

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;
use told_core::agent::{self, Agent, RandomAgent};
use told_core::config::{Config, Resolved, Task};
use told_core::progress::Progress;
use told_core::results::RunWriter;
use told_core::train::{LoopState, TrainOptions, train};
use told_envs::{Action, Env, EnvOptions};

/// Model-based RL with planning: TD-MPC2, TOLD and TOLD-ZERO on gymnasium-exact tasks.
#[derive(Parser)]
#[command(
    name = "told",
    version,
    about = "Model-based RL with planning: TD-MPC2 (MPPI), TOLD and TOLD-ZERO (tree search) on gymnasium-exact tasks",
    long_about = None
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the named tasks: id, backend, spaces, episode length.
    Envs {
        /// Only the native (Rust) envs; do not start Python for the others.
        #[arg(long)]
        native: bool,
    },
    /// Step an env with a policy and print the episodes (or every transition as JSON).
    Rollout {
        /// Env id (`told envs`), `gym:<gymnasium id>` or `dmc:<domain>-<task>`.
        #[arg(long)]
        env: String,
        /// Seed of the first reset (later episodes continue the env's generator) and of the policy.
        #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = parse_seed)]
        seed: u64,
        /// Environment steps to take.
        #[arg(long, default_value_t = 1000)]
        steps: u64,
        /// The policy that acts.
        #[arg(long, value_enum, default_value_t = Policy::Random)]
        policy: Policy,
        /// Print one JSON object per transition instead of a summary per episode.
        #[arg(long)]
        jsonl: bool,
        #[command(flatten)]
        env_opts: EnvArgs,
    },
    /// Train an agent and write a run folder (run.json, eval.csv, train.jsonl).
    Train {
        /// The algorithm.
        #[arg(long, value_enum)]
        algo: Algo,
        /// Env id (`told envs`), `gym:<gymnasium id>` or `dmc:<domain>-<task>`.
        #[arg(long)]
        env: String,
        /// Run seed (training env, agent, evaluation episodes).
        #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = parse_seed)]
        seed: u64,
        /// Environment steps to train for.
        #[arg(long)]
        steps: u64,
        /// Config preset (`told presets` lists them); `--set` overrides apply on top. Default:
        /// `zero` (the CPU-sized TOLD-ZERO model) for told-zero and told, `tdmpc2` (TD-MPC2's
        /// official 5M-parameter default) for tdmpc2 and random.
        #[arg(long)]
        preset: Option<String>,
        /// Override config keys, e.g. `--set mpc=false horizon=5` or `--set mpc=false --set horizon=5`.
        #[arg(long = "set", value_name = "KEY=VALUE", num_args = 1..)]
        set: Vec<String>,
        /// Stop right after the evaluation at this env step (0, a multiple of --eval-every, or
        /// --steps): the run's first evaluations exactly as the whole run of --steps makes them
        /// (`told sweep --verify` uses it). run.json's status says where it stopped.
        #[arg(long, value_name = "STEP")]
        until: Option<u64>,
        /// Evaluate every this many env steps (the config key eval_every).
        #[arg(long)]
        eval_every: Option<u64>,
        /// Episodes per evaluation (the config key eval_episodes).
        #[arg(long)]
        eval_episodes: Option<usize>,
        /// libtorch device: cpu, cuda or cuda:N.
        #[arg(long, default_value = "cpu")]
        device: String,
        /// libtorch intra-op threads (1 is fastest on a shared 2-core machine; see README).
        #[arg(long, default_value_t = 1)]
        threads: i32,
        /// The run folder. Default: results/runs/<algo>/<env>/seed_<seed>.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the run in --out from its last checkpoint instead of refusing an existing
        /// one. The folder must hold the same run (algorithm, env, seed, config, env options,
        /// device, build); what differs is named. A folder with no checkpoint yet starts over.
        #[arg(long)]
        resume: bool,
        /// With --resume: run to a different --steps than the folder's run was started with
        /// (a finished run goes on as one run of the new length would; fewer steps than done
        /// are refused). Recorded in run.json's `history`.
        #[arg(long, requires = "resume")]
        extend: bool,
        /// With --resume: load the previous checkpoint (checkpoint.prev), for when the newest
        /// is damaged.
        #[arg(long, requires = "resume")]
        previous_checkpoint: bool,
        /// Checkpoint at the first episode end after this many minutes since the last
        /// checkpoint (besides after every evaluation and every checkpoint_every env steps).
        #[arg(long, default_value_t = told_core::train::CHECKPOINT_MINUTES)]
        checkpoint_minutes: f64,
        /// No progress line (the first line, naming the run and its preset, is still printed).
        #[arg(long)]
        quiet: bool,
        /// Also stream eval returns and losses live to this rerun recording (`rerun FILE.rrd` opens it).
        #[arg(long, value_name = "FILE.rrd")]
        rerun: Option<PathBuf>,
        /// Also stream them live to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
        #[arg(long, value_name = "ADDR")]
        rerun_connect: Option<String>,
        /// At every evaluation, also record what the search and the model saw at each step,
        /// set against the episodes' true discounted returns, into the run folder's probe.jsonl
        /// (told-zero and told; one line per evaluation: value error, prior and search-policy
        /// entropy, visits, Q gap, reward and next-latent prediction error, over each episode
        /// and its last 20 steps, and how each episode ended). It changes none of the run's numbers.
        #[arg(long)]
        probe: bool,
        #[command(flatten)]
        env_opts: EnvArgs,
    },
    /// Run every (algorithm, task, setting, seed) of experiment specs (benchmarks/*.toml), one process a run.
    ///
    /// Runs already complete are skipped, interrupted ones resume from their checkpoints. A run
    /// folder another live process is writing (its run.lock: a second sweep, a `told train`) is
    /// left alone and reported as not run.
    Sweep {
        /// Experiment spec files.
        #[arg(required = true)]
        specs: Vec<PathBuf>,
        /// `full`: the spec's [run] table (the paper's settings; the default); `quick`: with its
        /// [quick] table on top (the committed CPU-sized runs; the default of --verify); `fresh`:
        /// with its [fresh] table on top of those (a from-scratch reproduction into runs/fresh/).
        #[arg(long, value_enum)]
        profile: Option<sweep::Profile>,
        /// Rerun the first --evals evaluations of every run the specs point at with this build,
        /// one thread, and compare them with the run's eval.csv exactly: per run, reproduced,
        /// differs from step S, or cannot be checked (and why). Writes results/verify/<spec>.json
        /// (see --verify-out). A changed number is reported, not a failure.
        #[arg(long)]
        verify: bool,
        /// With --verify: the evaluations to compare a run (the first one is at step 0).
        #[arg(long, default_value_t = 2, requires = "verify", value_parser = parse_at_least_one)]
        evals: usize,
        /// With --verify: only the first N runs of each spec that can be checked.
        #[arg(long, value_name = "N", requires = "verify", value_parser = parse_at_least_one)]
        sample: Option<usize>,
        /// With --verify: where the verdicts go, one <spec>.json a spec (default results/verify
        /// under --profile quick, nowhere otherwise).
        #[arg(long, value_name = "DIR", requires = "verify")]
        verify_out: Option<PathBuf>,
        /// Runs at a time on the local pool (default: the machine's cores).
        #[arg(long, allow_negative_numbers = true, value_parser = parse_at_least_one)]
        jobs: Option<usize>,
        /// Run on this Ray cluster instead (`local`: start a local Ray instance).
        #[arg(long, value_name = "ADDRESS")]
        ray: Option<String>,
        /// Where the runs compute: `cpu` (told train's default), `cuda` (every GPU libtorch sees,
        /// each run given `--device cuda:<i>` as a GPU has room: a spec's `runs_per_gpu` runs
        /// share one, default 1), or `auto` (cuda when a GPU is present, else cpu). With --ray,
        /// each task asks Ray for 1/runs_per_gpu of a GPU (`auto`: when the cluster has GPUs).
        #[arg(long, default_value = "cpu", value_name = "cpu|cuda|auto")]
        device: String,
        /// With --device cuda or auto: use these many GPUs (cuda:0 .. cuda:N-1) instead of
        /// those libtorch sees (for --dry-run on a machine without them, or to leave some free).
        #[arg(long, value_name = "N")]
        gpus: Option<usize>,
        /// List the runs and what would happen to each (and the GPU each would start on); run nothing.
        #[arg(long)]
        dry_run: bool,
        /// Print each run as a JSON line: spec, variant, setting, variant_label, seed, label, dir
        /// and state (complete, resume, start, different: the folder holds another run,
        /// running: another live process holds its run.lock, or skipped: not run under
        /// --profile quick); run nothing. `told_harness.plots` reads it.
        #[arg(long)]
        status: bool,
        /// Stream every run live to a rerun recording, run.rrd in its folder ...
        #[arg(long)]
        rerun: bool,
        /// ... or to a running viewer at this address.
        #[arg(long, value_name = "ADDR")]
        rerun_connect: Option<String>,
    },
    /// Run the short learning checks of benchmarks/regression.toml; fail when a return threshold is missed.
    Regress {
        /// The regression file.
        #[arg(long, default_value = "benchmarks/regression.toml")]
        spec: PathBuf,
        /// Where the runs go (default: a fresh temporary folder; a given one reuses complete runs).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs at a time (default: the machine's cores).
        #[arg(long, allow_negative_numbers = true, value_parser = parse_at_least_one)]
        jobs: Option<usize>,
        /// Only the checks whose name contains one of these.
        #[arg(long)]
        only: Vec<String>,
    },
    /// Evaluate a run's checkpoint: mean, std, min, max return over N episodes.
    Eval {
        /// A run folder, or its checkpoint folder.
        #[arg(long)]
        checkpoint: PathBuf,
        /// Episodes (each on its own env instance, stepping together).
        #[arg(long, default_value_t = 10, allow_negative_numbers = true, value_parser = parse_at_least_one)]
        episodes: usize,
        /// Seed of the evaluation episodes.
        #[arg(long, default_value_t = 12345, allow_negative_numbers = true, value_parser = parse_seed)]
        seed: u64,
        /// libtorch device: cpu, cuda or cuda:N.
        #[arg(long, default_value = "cpu")]
        device: String,
        /// Config overrides on top of the run's own, for how it acts (e.g. `simulations=100`,
        /// `c1=2`, `search=gumbel`, `mppi_eval_mean=true`); keys that change the model's
        /// shapes fail when the checkpoint is loaded.
        #[arg(long = "set", value_name = "KEY=VALUE", num_args = 1..)]
        set: Vec<String>,
        /// Also write the episodes' probe record (what `told train --probe` writes per
        /// evaluation) as one JSON line to this file (told-zero and told).
        #[arg(long, value_name = "FILE.jsonl")]
        probe: Option<PathBuf>,
    },
    /// Train one of LightZero's own algorithms on told's protocol: `python -m lightzero_adapter.sez`
    /// in the LightZero environment (`$TOLD_LIGHTZERO_PYTHON`, else the active virtual environment when it is not the project's own; see
    /// `scripts/bootstrap.sh --lightzero`). What `told sweep` runs for a spec's `lightzero:<algo>`.
    Lightzero {
        /// LightZero's algorithm: muzero, efficientzero, gumbel_muzero or sampled_efficientzero.
        #[arg(long)]
        algo: String,
        /// The task, by its told id: CartPole-v0, CartPole-v1, Pendulum-v1 or BipedalWalker-v3
        /// (each runs LightZero's zoo config for it; CartPole-v1 the CartPole one on told's v1 env).
        #[arg(long)]
        env: String,
        /// Run seed.
        #[arg(long, default_value_t = 0, value_parser = parse_seed)]
        seed: u64,
        /// Environment steps to collect.
        #[arg(long)]
        steps: u64,
        /// Evaluate every this many env steps.
        #[arg(long, default_value_t = 1000)]
        eval_every: u64,
        /// Episodes per evaluation.
        #[arg(long, default_value_t = 10, value_parser = parse_at_least_one)]
        eval_episodes: usize,
        /// A change to the zoo config, PATH=VALUE (e.g. `policy.replay_ratio=1.0`), listed in run.json.
        #[arg(long = "set", value_name = "PATH=VALUE", num_args = 1..)]
        set: Vec<String>,
        /// The run folder.
        #[arg(long)]
        out: PathBuf,
        /// Go on with the run in --out from the state it saved at its last evaluation
        /// (`lightzero/resume.pt`: models, optimiser, replay buffer, collector envs, random
        /// states); a run that saved none starts over there. Without it, a folder that holds a
        /// run is refused.
        #[arg(long)]
        resume: bool,
        /// No per-evaluation lines.
        #[arg(long)]
        quiet: bool,
    },
    /// List the config presets, or print a preset's resolved config.
    Presets {
        /// Print this preset's every key and value.
        name: Option<String>,
    },
    /// Speed benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Steps per second of each native env against gymnasium's own, side by side.
    Envs {
        /// Steps to time per env and side.
        #[arg(long, default_value_t = 200_000)]
        steps: u64,
        /// Where to write the JSON report.
        #[arg(long, default_value = "results/bench/envs.json")]
        out: PathBuf,
        /// Python with gymnasium (default: $TOLD_VENV/bin/python, else $VIRTUAL_ENV/bin/python, else python3).
        #[arg(long)]
        python: Option<PathBuf>,
    },
    /// TD-MPC2: updates per second and ms per action (MPPI, policy), per preset, with the
    /// matmul work of each and its rate as a fraction of the machine's matmul rate.
    /// `--updates 0` or `--actions 0` leaves that part out.
    Tdmpc2 {
        /// Presets to time (default: model sizes 1 and 5 and the CPU preset).
        #[arg(long = "preset", default_values_t = ["1".to_string(), "5".to_string(), "cpu".to_string()])]
        presets: Vec<String>,
        /// Updates to time per preset.
        #[arg(long, default_value_t = 20)]
        updates: usize,
        /// MPPI actions to time per preset (policy actions: 10x as many).
        #[arg(long, default_value_t = 20)]
        actions: usize,
        /// libtorch intra-op threads.
        #[arg(long, default_value_t = 1)]
        threads: i32,
        /// A config override applied to every preset timed (repeatable), e.g. `--set
        /// batch_size=256` or `--set num_samples=2048`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Also time the official code on each preset's config, in the same invocation between
        /// two timings of ours: DIR is a checkout of nicklashansen/tdmpc2 (git clone it), copied
        /// and patched for the CPU in a temporary folder (needs tensordict: scripts/bootstrap.sh).
        #[arg(long, value_name = "DIR")]
        official_src: Option<PathBuf>,
        /// Where to write the JSON report.
        #[arg(long, default_value = "results/bench/tdmpc2.json")]
        out: PathBuf,
    },
    /// TOLD-ZERO: tree-search simulations per second, tree alone and with an MLP model; and the
    /// TOLD-ZERO agent's update, search step and evaluation step at the zero preset, with their
    /// matmul work and its rate as a fraction of the machine's matmul rate.
    ToldZero {
        /// Roots searched together.
        #[arg(long, default_value_t = 8)]
        roots: usize,
        /// Simulations per search.
        #[arg(long, default_value_t = 50)]
        simulations: usize,
        /// Actions.
        #[arg(long, default_value_t = 2)]
        actions: usize,
        /// Searches to time.
        #[arg(long, default_value_t = 200)]
        searches: usize,
        /// Leave out the TOLD-ZERO agent at the zero preset (its update, search step and
        /// evaluation step), timing the searches alone.
        #[arg(long)]
        no_agent: bool,
        /// Also time mctx's `muzero_policy` and `gumbel_muzero_policy`, jit-compiled by JAX on one
        /// CPU thread, over a JAX copy of the same search model (weights exported from ours),
        /// beside our frozen-model search, alternating (needs jax and mctx: scripts/bootstrap.sh).
        #[arg(long)]
        mctx: bool,
        /// Also time LightZero's compiled MuZero search (MuZeroMCTSCtree) with its own CartPole
        /// MLP model and with a constant model, in the LightZero environment, beside ours
        /// (run under eval "$(scripts/bootstrap.sh --env --lightzero)", or give --lightzero-python).
        #[arg(long)]
        lightzero: bool,
        /// The LightZero environment's Python for --lightzero.
        #[arg(long, value_name = "PYTHON")]
        lightzero_python: Option<PathBuf>,
        /// Where to write the JSON report.
        #[arg(long, default_value = "results/bench/told_zero.json")]
        out: PathBuf,
    },
}

#[derive(clap::Args, Clone, Debug, Default)]
struct EnvArgs {
    /// dm_control only: simulator steps per agent step (default 2).
    #[arg(long)]
    action_repeat: Option<usize>,
    /// gymnasium only: extra keyword arguments for gymnasium.make, as a JSON object.
    #[arg(long, value_name = "JSON")]
    gym_kwargs: Option<String>,
}

impl EnvArgs {
    fn options(&self) -> anyhow::Result<EnvOptions> {
        let gym_kwargs = match &self.gym_kwargs {
            None => None,
            Some(s) => match serde_json::from_str::<serde_json::Value>(s) {
                Ok(serde_json::Value::Object(m)) => Some(m),
                _ => bail!("--gym-kwargs must be a JSON object, e.g. '{{\"hardcore\": true}}', got '{s}'"),
            },
        };
        Ok(EnvOptions { action_repeat: self.action_repeat, gym_kwargs })
    }
}

/// `--seed`: a non-negative integer (clap puts the option and the value before the message).
fn parse_seed(s: &str) -> Result<u64, String> {
    s.trim().parse().map_err(|_| "seeds are non-negative integers (0, 1, 2, ...)".to_string())
}

/// A count that must be at least 1 (`--episodes`, `--jobs`).
fn parse_at_least_one(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("it must be at least 1; pass 1 or more".to_string()),
        Err(_) => Err("expected a whole number of at least 1".to_string()),
    }
}

#[derive(Copy, Clone, Debug, ValueEnum)]
enum Policy {
    /// Uniform random actions.
    Random,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum Algo {
    /// The random-policy baseline.
    Random,
    /// TD-MPC2: TOLD world model, MPPI planning (`--set mpc=false`: the policy prior alone).
    Tdmpc2,
    /// TOLD with discrete actions, acting with its categorical policy ("bare TOLD").
    Told,
    /// TOLD-ZERO: TOLD with discrete actions, acting by tree search (`--set search=puct|gumbel`).
    ToldZero,
}

impl Algo {
    /// The algorithm in told-core's terms.
    fn core(self) -> agent::Algo {
        match self {
            Algo::Random => agent::Algo::Random,
            Algo::Tdmpc2 => agent::Algo::Tdmpc2,
            Algo::Told => agent::Algo::Told,
            Algo::ToldZero => agent::Algo::ToldZero,
        }
    }

    fn name(self) -> &'static str {
        self.core().name()
    }
}

/// The preset `told train` uses when none is given: the CPU-sized TOLD-ZERO model for the
/// discrete-action TOLD algorithms, TD-MPC2's official default otherwise.
pub fn default_preset(algo: &str) -> &'static str {
    match algo {
        "told-zero" | "told" => "zero",
        _ => "tdmpc2",
    }
}

/// The config a run of `steps` env steps trains with: the preset, the eval cadence of
/// `--eval-every` / `--eval-episodes`, the `--set` overrides, and what the length resolves
/// (the one place `told train`, `told sweep` and `told regress` make it).
pub fn run_config(preset: &str, eval_every: Option<u64>, eval_episodes: Option<usize>, set: &[String], steps: u64) -> anyhow::Result<Config> {
    let mut overrides: Vec<String> = eval_every.map(|n| format!("eval_every={n}")).into_iter().collect();
    overrides.extend(eval_episodes.map(|n| format!("eval_episodes={n}")));
    overrides.extend(set.iter().cloned());
    Ok(Config::for_run(preset, &overrides, Some(steps))?)
}

/// Keeps freed tensor memory in the process: glibc otherwise serves large blocks with mmap and
/// returns them at once, so every update faults its buffers in again (~4% of an update in
/// `perf`). Measured with `told bench tdmpc2 --preset 1`: updates ~12% faster.
#[allow(unsafe_code)]
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; called once, before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}

/// The `told` command line on `args` (the program name first): the binary's `main`, and the
/// `told` console script of the Python package (`lightzero_adapter.cli`, through the extension
/// module). Returns the exit status: 0, 1 for a failure (its message printed), 2 for a usage
/// error (clap's message), 0 for --help and --version.
pub fn main_with_args(args: Vec<std::ffi::OsString>) -> u8 {
    keep_freed_memory();
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    match run(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e:#}");
            1
        }
    }
}

/// The program a sweep (and `--verify`) starts its `told train` runs with: `$TOLD_EXE` where
/// set (the Python package's `told` console script sets it to itself, since the process there
/// is Python's), else this executable.
pub fn told_exe() -> anyhow::Result<PathBuf> {
    match std::env::var_os("TOLD_EXE").filter(|v| !v.is_empty()) {
        Some(p) => Ok(PathBuf::from(p)),
        None => std::env::current_exe().context("the told binary's path"),
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Envs { native } => list_envs(native),
        Command::Rollout { env, seed, steps, policy, jsonl, env_opts } => rollout(&env, seed, steps, policy, jsonl, &env_opts.options()?),
        Command::Train { algo, env, seed, steps, preset, set, until, eval_every, eval_episodes, device, threads, out, resume, extend, previous_checkpoint, checkpoint_minutes, quiet, rerun, rerun_connect, probe, env_opts } => {
            let rerun = stream::Target::from_args(rerun, rerun_connect)?;
            let preset = preset.unwrap_or_else(|| default_preset(algo.name()).to_string());
            let cfg = run_config(&preset, eval_every, eval_episodes, &set, steps)?;
            if let Some(u) = until {
                if u > steps || (u != steps && !u.is_multiple_of(cfg.eval_every)) {
                    bail!(
                        "--until {u} is not an evaluation step of this run: use 0, a multiple of eval_every ({}) or --steps ({steps})",
                        cfg.eval_every
                    );
                }
                if resume {
                    bail!("--until cannot be combined with --resume: it reruns a run's first evaluations into a new folder");
                }
            }
            if threads < 1 {
                bail!("--threads must be at least 1");
            }
            tch::set_num_threads(threads);
            let device = told_core::device(&device)?;
            let algo_name = algo.name();
            let out = out.unwrap_or_else(|| PathBuf::from(format!("results/runs/{algo_name}/{}/seed_{seed}", env.replace(':', "_"))));
            if !(checkpoint_minutes >= 0.0 && checkpoint_minutes.is_finite()) {
                bail!("--checkpoint-minutes must be a number of minutes >= 0 (0: no wall-time checkpoints), got {checkpoint_minutes}");
            }
            let run = RunSpec { algo, env, env_opts: env_opts.options()?, seed, steps, preset, cfg, device };
            let how = Resume { resume, extend, previous_checkpoint, checkpoint_minutes, until, probe };
            train_cmd(&run, &out, &how, quiet, rerun.as_ref())
        }
        Command::Sweep { specs, profile, verify, evals, sample, verify_out, jobs, ray, device, gpus, dry_run, status, rerun, rerun_connect } => {
            let rerun = stream::Target::from_args(rerun.then(|| PathBuf::from("run.rrd")), rerun_connect)?;
            if verify {
                if status || dry_run || ray.is_some() || rerun.is_some() || device != "cpu" {
                    bail!("--verify reruns on the local pool, on the CPU, and streams nothing: drop --status, --dry-run, --ray, --device and --rerun");
                }
                let profile = profile.unwrap_or(sweep::Profile::Quick);
                let out = verify_out.or_else(|| (profile == sweep::Profile::Quick).then(|| PathBuf::from("results/verify")));
                let opts = verify::VerifyOptions { evals, jobs: jobs.unwrap_or_else(cores), sample, out: out.as_deref() };
                return verify::verify_cmd(&specs, profile, &opts);
            }
            let profile = profile.unwrap_or(sweep::Profile::Full);
            if status {
                return sweep::status_cmd(&specs, profile);
            }
            sweep::Placement::resolve(&device, Some(1), 1)?; // a bad --device value: its message
            // With --ray the cluster's GPUs count, not this machine's: the driver resolves the device.
            let placement = match &ray {
                Some(_) => sweep::Placement::Cpu,
                None => {
                    let available = if gpus.is_some() || device == "cpu" { 0 } else { tch::Cuda::device_count().max(0) as usize };
                    sweep::Placement::resolve(&device, gpus, available)?
                }
            };
            if device == "auto" && placement == sweep::Placement::Cpu && ray.is_none() {
                eprintln!("==> --device auto: no CUDA device here, the runs go on the CPU");
            }
            let opts = sweep::RunOptions { jobs: jobs.unwrap_or_else(cores), ray: ray.as_deref(), rerun: rerun.as_ref(), dry_run, placement, device: &device };
            sweep::sweep_cmd(&specs, profile, &opts)
        }
        Command::Regress { spec, out, jobs, only } => regress::regress_cmd(&spec, out, jobs.unwrap_or_else(cores), &only),
        Command::Eval { checkpoint, episodes, seed, device, set, probe } => eval_cmd(&checkpoint, episodes, seed, &device, &set, probe.as_deref()),
        Command::Presets { name } => presets_cmd(name.as_deref()),
        Command::Lightzero { algo, env, seed, steps, eval_every, eval_episodes, set, out, resume, quiet } => {
            let run = LightZeroRun { algo, env, seed, steps, eval_every, eval_episodes, set, out, resume, quiet };
            lightzero_cmd(&run)
        }
        Command::Bench { what: BenchWhat::Envs { steps, out, python } } => bench::envs(steps, &out, python),
        Command::Bench { what: BenchWhat::Tdmpc2 { presets, updates, actions, threads, set, official_src, out } } => {
            bench::tdmpc2(&presets, updates, actions, threads, &set, official_src.as_deref(), &out)
        }
        Command::Bench { what: BenchWhat::ToldZero { roots, simulations, actions, searches, no_agent, mctx, lightzero, lightzero_python, out } } => {
            let extras = bench::ToldZeroExtras { agent: !no_agent, mctx, lightzero: (lightzero || lightzero_python.is_some()).then_some(lightzero_python) };
            bench::told_zero(roots, simulations, actions, searches, extras, &out)
        }
    }
}

/// The machine's cores: the default size of the local run pool (each run uses one thread).
fn cores() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

fn make(id: &str, opts: &EnvOptions) -> anyhow::Result<Box<dyn Env>> {
    Ok(told_envs::make(id, opts)?)
}

fn list_envs(native_only: bool) -> anyhow::Result<()> {
    println!("{:<28} {:<11} {:<34} {:<24} episode", "id", "backend", "observation", "action");
    for info in told_envs::registry() {
        if native_only && info.backend != "native" {
            continue;
        }
        match told_envs::make(info.id, &EnvOptions::default()) {
            Ok(env) => println!(
                "{:<28} {:<11} {:<34} {:<24} {}",
                info.id,
                info.backend,
                short_space(&env.observation_space().to_string()),
                env.action_space().to_string(),
                env.max_episode_steps().map_or("-".into(), |n| n.to_string())
            ),
            Err(e) => println!("{:<28} {:<11} (unavailable: {e})", info.id, info.backend),
        }
    }
    println!("\nAny gymnasium id also works as gym:<ID>, any dm_control task as dmc:<domain>-<task>.");
    Ok(())
}

fn short_space(s: &str) -> String {
    if s.len() <= 34 { s.to_string() } else { format!("{}...", &s[..31]) }
}

fn rollout(id: &str, seed: u64, steps: u64, policy: Policy, jsonl: bool, opts: &EnvOptions) -> anyhow::Result<()> {
    let mut env = make(id, opts)?;
    let Policy::Random = policy;
    let mut agent = RandomAgent::new(env.action_space().clone(), seed);
    let mut obs = env.reset(Some(seed))?;
    let (mut episode, mut ep_return, mut ep_len) = (0u64, 0.0, 0u64);
    let start = std::time::Instant::now();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    use std::io::Write;
    for t in 0..steps {
        let action = agent.act(&[obs.as_slice()], &[ep_len == 0], false)?.pop().expect("one action");
        let step = env.step(&action)?;
        ep_return += step.reward;
        ep_len += 1;
        if jsonl {
            let a = match &action {
                Action::Discrete(a) => json!(a),
                Action::Continuous(v) => json!(v),
            };
            let row = json!({"t": t, "episode": episode, "obs": obs, "action": a, "reward": step.reward,
                "next_obs": step.obs, "terminated": step.terminated, "truncated": step.truncated});
            writeln!(out, "{row}")?;
        }
        if step.terminated || step.truncated {
            if !jsonl {
                let end = if step.terminated { "terminated" } else { "truncated" };
                writeln!(out, "episode {episode}: return {ep_return:.3}, length {ep_len}, {end}")?;
            }
            episode += 1;
            ep_return = 0.0;
            ep_len = 0;
            obs = env.reset(None)?;
        } else {
            obs = step.obs;
        }
    }
    if !jsonl {
        let secs = start.elapsed().as_secs_f64();
        writeln!(out, "{steps} steps, {episode} complete episodes, {:.0} steps/s", steps as f64 / secs.max(1e-9))?;
    }
    out.flush()?;
    Ok(())
}

/// Everything that defines a run.
#[derive(Clone)]
struct RunSpec {
    algo: Algo,
    env: String,
    env_opts: EnvOptions,
    seed: u64,
    steps: u64,
    preset: String,
    cfg: Config,
    device: tch::Device,
}

/// The training env (actions in [-1, 1] for continuous tasks) and its evaluation copies.
/// A training env and its evaluation copies.
type Envs = (Box<dyn Env>, Vec<Box<dyn Env>>);

fn make_envs(id: &str, opts: &EnvOptions, n_eval: usize) -> anyhow::Result<Envs> {
    let unit = |e: Box<dyn Env>| -> anyhow::Result<Box<dyn Env>> { Ok(Box::new(told_envs::UnitActions::new(e)?)) };
    let env = unit(make(id, opts)?)?;
    let evals = (0..n_eval).map(|_| unit(make(id, opts)?)).collect::<anyhow::Result<Vec<_>>>()?;
    Ok((env, evals))
}

fn build_agent(run: &RunSpec, env: &dyn Env) -> anyhow::Result<Box<dyn Agent>> {
    let algo = run.algo.core();
    let (action_dim, discrete) = match env.action_space() {
        told_envs::Space::Box { shape, .. } => (shape.iter().product(), false),
        told_envs::Space::Discrete { n } => (*n, true),
    };
    match algo.discrete() {
        None => return Ok(Box::new(RandomAgent::new(env.action_space().clone(), run.seed))),
        Some(false) if discrete => bail!("tdmpc2 needs a continuous (Box) action space; {} has {}", run.env, env.action_space()),
        Some(true) if !discrete => {
            bail!("{} needs a discrete action space; {} has {} (use --algo tdmpc2 for continuous tasks)", algo.name(), run.env, env.action_space())
        }
        Some(_) => {}
    }
    let task = Task { obs_dim: env.observation_space().flat_dim(), action_dim, discrete, episode_length: env.max_episode_steps().unwrap_or(1000) };
    Ok(agent::build(algo, Resolved::new(run.cfg.clone(), task)?, run.seed, run.device)?)
}

/// How `told train` treats an existing run folder.
struct Resume {
    resume: bool,
    extend: bool,
    previous_checkpoint: bool,
    checkpoint_minutes: f64,
    /// `--until`: stop after the evaluation at this env step.
    until: Option<u64>,
    /// `--probe`: probe.jsonl at every evaluation.
    probe: bool,
}

/// Set by SIGINT / SIGTERM: the training loop stops at the next episode end, checkpointed.
static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// The first SIGINT or SIGTERM asks the loop to stop at the next episode end; a second one
/// ends the process at once (the run then resumes from its last checkpoint).
#[allow(unsafe_code)]
fn install_stop_handler() {
    extern "C" fn on_signal(_: libc::c_int) {
        if STOP.swap(true, std::sync::atomic::Ordering::SeqCst) {
            // SAFETY: _exit is async-signal-safe.
            unsafe { libc::_exit(130) };
        }
    }
    let handler = on_signal as extern "C" fn(libc::c_int);
    // SAFETY: the handler only touches an atomic and calls _exit, both async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, handler as libc::sighandler_t);
        libc::signal(libc::SIGTERM, handler as libc::sighandler_t);
    }
}

/// Config keys that do not change what a run computes (a resume may change them).
const NOT_IDENTITY: [&str; 2] = ["agent.checkpoint_every", "agent.log_every"];

/// What a run folder holds: everything that decides what the run computes, save its length.
fn identity(run: &RunSpec) -> serde_json::Value {
    json!({
        "algo": run.algo.name(), "env": run.env, "seed": run.seed, "agent": run.cfg,
        "action_repeat": run.env_opts.action_repeat, "gym_kwargs": run.env_opts.gym_kwargs,
        "device": format!("{:?}", run.device), "build": told_core::results::git_revision(),
    })
}

fn train_cmd(run: &RunSpec, out: &std::path::Path, how: &Resume, quiet: bool, rerun: Option<&stream::Target>) -> anyhow::Result<()> {
    let _lock = told_core::lock::RunLock::acquire(out)?;
    let mut run_cfg = run.cfg.clone();
    let mut history = Vec::new();
    let mut resume = how.resume && out.join("run.json").exists();
    if resume {
        let old: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json"))?).with_context(|| format!("reading {}", out.join("run.json").display()))?;
        let old_steps = old["config"]["steps"].as_u64().unwrap_or(0);
        let Some(old_id) = old.get("identity").filter(|v| !v.is_null()) else {
            bail!(
                "{} was written before run folders recorded their identity (build {}): resume it with that build, or delete the folder to rerun it",
                out.display(),
                old["git_revision"].as_str().unwrap_or("unknown")
            );
        };
        if run.steps != old_steps && !how.extend {
            bail!("{} is a run of {old_steps} env steps, this command asks for {}: pass --extend to change its length", out.display(), run.steps);
        }
        if how.extend {
            // The schedule keys derived from the length stay those of the run as it began.
            if let Some(v) = old_id["agent"]["visit_temperature_steps"].as_u64() {
                run_cfg.visit_temperature_steps = v;
            }
        }
        let run_now = RunSpec { cfg: run_cfg.clone(), ..run.clone() };
        let diff = told_core::checkpoint::differences(&identity(&run_now), old_id, &NOT_IDENTITY);
        if !diff.is_empty() {
            bail!("{} holds another run; this command differs in {} (use another --out, or the command that made it)", out.display(), diff.join("; "));
        }
        let done = told_core::checkpoint::find(out, told_core::checkpoint::Which::Latest)
            .and_then(|d| std::fs::read_to_string(d.join("loop.json")).ok())
            .and_then(|t| serde_json::from_str::<LoopState>(&t).ok())
            .map_or(0, |s| s.step);
        let finished = old["status"] == "complete";
        let done = if finished { old_steps.max(done) } else { done };
        if run.steps < done {
            bail!("{} has done {done} env steps; it cannot be resumed to fewer (--steps {})", out.display(), run.steps);
        }
        if finished && run.steps == old_steps {
            println!("{}: already complete ({old_steps} env steps); nothing to do", out.display());
            return Ok(());
        }
        if run.steps != old_steps {
            history = old["history"].as_array().cloned().unwrap_or_default();
            history.push(json!({"time": told_core::results::now_rfc3339(), "steps_from": old_steps, "steps_to": run.steps, "build": told_core::results::git_revision()}));
        }
        let legacy = out.join("checkpoint").join("loop.json").exists() && told_core::checkpoint::find(out, told_core::checkpoint::Which::Latest).is_none();
        if legacy {
            bail!("{}'s checkpoint has no checksums (an older format): resume it with the build that made it, or delete the folder to rerun it", out.display());
        }
        if told_core::checkpoint::find(out, told_core::checkpoint::Which::Latest).is_none() {
            if !quiet {
                eprintln!("{} has no checkpoint yet (the run stopped before its first): starting it over", out.display());
            }
            for f in ["run.json", "eval.csv", "train.jsonl"] {
                let _ = std::fs::remove_file(out.join(f));
            }
            resume = false;
        }
    }
    let run = &RunSpec { cfg: run_cfg, ..run.clone() };
    let (mut env, mut eval_envs) = make_envs(&run.env, &run.env_opts, run.cfg.eval_episodes)?;
    let mut agent = build_agent(run, env.as_ref())?;
    let described = agent.describe();
    let config = json!({
        "algo": agent.name(), "env": run.env, "seed": run.seed, "steps": run.steps, "preset": run.preset,
        "agent": run.cfg, "action_repeat": run.env_opts.action_repeat, "gym_kwargs": run.env_opts.gym_kwargs,
        "device": format!("{:?}", run.device), "threads": tch::get_num_threads(),
    });
    let id = identity(run);
    // The first line of every run, --quiet or not (a sweep's log starts with it).
    eprintln!("{} on {} (seed {}), preset {}, {} env steps -> {}", agent.name(), run.env, run.seed, run.preset, run.steps, out.display());
    if !quiet {
        if !described.is_null() {
            eprintln!("derived: {}  params: {}", described["derived"], described["num_params"]);
        }
    }
    let state = if resume {
        let which = if how.previous_checkpoint { told_core::checkpoint::Which::Previous } else { told_core::checkpoint::Which::Latest };
        let state = told_core::train::prepare_resume(agent.as_mut(), out, which, &id, &NOT_IDENTITY)
            .with_context(|| format!("resuming {}", out.display()))?;
        if !quiet {
            eprintln!("resuming at env step {} (episode {}, {} evaluations done)", state.step, state.episode, state.evals);
        }
        state
    } else {
        LoopState::default()
    };
    let mut header = json!({
        "config": config, "identity": id, "derived": described.get("derived"), "num_params": described.get("num_params"),
        "seed": run.seed, "algo": agent.name(), "env": run.env, "backend": env.backend(),
        "observation_space": env.observation_space(), "action_space": env.action_space(),
        "max_episode_steps": env.max_episode_steps(),
    });
    if !history.is_empty() {
        header["history"] = json!(history);
    } else if resume {
        if let Ok(old) = std::fs::read_to_string(out.join("run.json")).map(|t| serde_json::from_str::<serde_json::Value>(&t).unwrap_or_default()) {
            if let Some(h) = old.get("history").filter(|h| !h.is_null()) {
                header["history"] = h.clone();
            }
        }
    }
    // The rerun sink starts before the run folder is touched: a sink that cannot start fails here.
    let sink = match rerun {
        Some(t) => Some(stream::start(t, &stream::run_name(agent.name(), &run.env, out, run.seed))?),
        None => None,
    };
    let mut writer = RunWriter::create(out, header, resume).with_context(|| format!("opening the run folder {}", out.display()))?;
    let sink = sink.map(|(sink, pipe)| {
        writer.stream_to(Box::new(pipe));
        sink
    });
    install_stop_handler();
    let opts = TrainOptions {
        checkpoint_minutes: how.checkpoint_minutes,
        identity: id,
        stop: Some(&STOP),
        until: how.until,
        probe: how.probe,
        ..TrainOptions::new(run.steps, run.cfg.eval_every, run.cfg.eval_episodes, run.seed, run.cfg.checkpoint_every)
    };
    let mut progress = Progress::new(format!("{} {} seed {}", agent.name(), run.env, run.seed), run.steps, quiet);
    let result = train(agent.as_mut(), env.as_mut(), &mut eval_envs, &opts, state.clone(), &mut writer, &mut progress);
    writer.set("peak_rss_mib", json!(told_core::results::peak_rss_mib()))?;
    let status = match &result {
        Ok(_) if how.until.is_some_and(|u| u < run.steps) => format!("stopped at {} (--until)", how.until.unwrap_or(0)),
        Ok(_) => "complete".to_string(),
        Err(told_core::Error::Interrupted { .. }) => "interrupted".to_string(),
        Err(e) => format!("failed: {e}"),
    };
    writer.finish(&status)?;
    writer.close_stream();
    if let Some(sink) = sink {
        sink.finish()?;
    }
    match result {
        Ok(rows) => {
            let last = rows.last().map_or(f64::NAN, |r| r.reward);
            println!("{}: {} evaluations, last eval return {last:.2}", out.display(), rows.len());
            Ok(())
        }
        Err(e @ told_core::Error::Interrupted { .. }) => {
            eprintln!("{}: {e}", out.display());
            drop(_lock);
            std::process::exit(130);
        }
        Err(e) => Err(e.into()),
    }
}

fn eval_cmd(checkpoint: &std::path::Path, episodes: usize, seed: u64, device: &str, set: &[String], probe: Option<&std::path::Path>) -> anyhow::Result<()> {
    let run_dir = if checkpoint.join("run.json").exists() { checkpoint.to_path_buf() } else { checkpoint.parent().map(PathBuf::from).unwrap_or_default() };
    let head: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("run.json")).with_context(|| format!("{} is not a run folder or its checkpoint (no run.json)", checkpoint.display()))?,
    )?;
    // Before anything is built: a run that has not checkpointed yet has nothing to evaluate
    // (checkpoint/, its previous or older copies, or the final state of a finished run).
    if !["checkpoint", "checkpoint.prev", "checkpoint.old", "final"].iter().any(|d| run_dir.join(d).is_dir()) {
        bail!(
            "{} has no checkpoint to evaluate yet (a run checkpoints at episode ends as it trains, and at its end); evaluate it once it has written one",
            run_dir.display()
        );
    }
    let c = &head["config"];
    let algo = match c["algo"].as_str().map(agent::Algo::parse) {
        Some(Ok(a)) => Algo::value_variants().iter().copied().find(|v| v.core() == a).expect("every algorithm has a flag"),
        other => bail!("run.json names an unknown algo {:?}", c["algo"].as_str().filter(|_| other.is_some())),
    };
    let mut cfg: Config = serde_json::from_value(c["agent"].clone()).context("run.json's config.agent")?;
    cfg.apply(set).context("--set")?;
    let env_opts = EnvOptions {
        action_repeat: c["action_repeat"].as_u64().map(|n| n as usize),
        gym_kwargs: c["gym_kwargs"].as_object().cloned(),
    };
    let run = RunSpec {
        algo,
        env: c["env"].as_str().unwrap_or_default().to_string(),
        env_opts,
        seed: c["seed"].as_u64().unwrap_or(0),
        steps: 0,
        preset: c["preset"].as_str().unwrap_or_default().to_string(),
        cfg,
        device: told_core::device(device)?,
    };
    tch::set_num_threads(1);
    let (env, mut eval_envs) = make_envs(&run.env, &run.env_opts, episodes)?;
    let mut agent = build_agent(&run, env.as_ref())?;
    told_core::checkpoint::load_last(agent.as_mut(), &run_dir)?;
    let seeds: Vec<u64> = (0..episodes).map(|k| told_core::eval::eval_seed(seed, u64::MAX, k)).collect();
    let returns = match probe {
        Some(path) => {
            let (returns, logs) = told_core::eval::evaluate_probed(agent.as_mut(), &mut eval_envs, &seeds)?;
            let learner = agent.learner().expect("a probed agent has a learner");
            let record = told_core::probe::evaluation_record(learner.env_steps(), &logs, learner.derived().discount, told_core::train::PROBE_TAIL);
            told_core::results::append_line(path, &record)?;
            returns
        }
        None => told_core::eval::evaluate(agent.as_mut(), &mut eval_envs, &seeds)?,
    };
    let row = told_core::results::EvalRow::from_returns(0, seed, &returns, 0.0);
    println!(
        "{} on {}: mean {:.2}, std {:.2}, min {:.2}, max {:.2} over {} episodes",
        agent.name(), run.env, row.reward, row.reward_std, row.reward_min, row.reward_max, row.episodes
    );
    Ok(())
}

/// `told lightzero`'s arguments.
struct LightZeroRun {
    algo: String,
    env: String,
    seed: u64,
    steps: u64,
    eval_every: u64,
    eval_episodes: usize,
    set: Vec<String>,
    out: PathBuf,
    resume: bool,
    quiet: bool,
}

/// The `lightzero_adapter.sez` task of a told env id.
pub fn sez_task(env: &str) -> anyhow::Result<&'static str> {
    const TASKS: [(&str, &str); 4] = [("CartPole-v0", "cartpole"), ("CartPole-v1", "cartpole-v1"), ("Pendulum-v1", "pendulum"), ("BipedalWalker-v3", "bipedalwalker")];
    TASKS.iter().find(|(id, _)| *id == env).map(|(_, t)| *t).ok_or_else(|| {
        anyhow::anyhow!("LightZero runs here on {}: no zoo config is wired for '{env}'", TASKS.iter().map(|(id, _)| *id).collect::<Vec<_>>().join(", "))
    })
}

/// The `python -m lightzero_adapter.sez` arguments of a run.
fn sez_args(run: &LightZeroRun) -> anyhow::Result<Vec<String>> {
    let mut a: Vec<String> = vec!["-m".into(), "lightzero_adapter.sez".into(), "--env".into(), sez_task(&run.env)?.into(), "--algo".into(), run.algo.clone()];
    a.extend(["--seed".into(), run.seed.to_string(), "--max-env-step".into(), run.steps.to_string()]);
    a.extend(["--eval-every".into(), run.eval_every.to_string(), "--eval-episodes".into(), run.eval_episodes.to_string()]);
    for s in &run.set {
        a.extend(["--set".into(), s.clone()]);
    }
    a.extend(["--out".into(), run.out.display().to_string()]);
    if run.quiet {
        a.push("--quiet".into());
    }
    if run.resume {
        // Resumed from the state saved at the last evaluation; started over without one.
        a.push(if run.out.join(LIGHTZERO_STATE).exists() { "--resume" } else { "--overwrite" }.into());
    }
    Ok(a)
}

/// Where a LightZero run keeps the state it resumes from (`lightzero_adapter.sez`'s
/// `RESUME_STATE` in its `lightzero` folder).
pub const LIGHTZERO_STATE: &str = "lightzero/resume.pt";

fn lightzero_cmd(run: &LightZeroRun) -> anyhow::Result<()> {
    let py = bench::lightzero_python(None)?;
    let args = sez_args(run)?;
    if run.resume && run.out.join("run.json").exists() && !run.out.join(LIGHTZERO_STATE).exists() {
        eprintln!("told lightzero: {} saved no state to resume from ({LIGHTZERO_STATE}); it starts over", run.out.display());
    }
    let status = std::process::Command::new(&py).args(&args).status().with_context(|| {
        format!("cannot start {} (set TOLD_LIGHTZERO_PYTHON, or run inside eval \"$(scripts/bootstrap.sh --env --lightzero)\")", py.display())
    })?;
    if !status.success() {
        bail!(
            "{} {} failed ({status}); a LightZero run needs the LightZero environment: scripts/bootstrap.sh --lightzero, then TOLD_LIGHTZERO_PYTHON=<its python> or eval \"$(scripts/bootstrap.sh --env --lightzero)\"",
            py.display(),
            args.join(" ")
        );
    }
    Ok(())
}

fn presets_cmd(name: Option<&str>) -> anyhow::Result<()> {
    match name {
        None => {
            for (n, what) in told_core::config::PRESETS {
                println!("{n:<8} {what}");
            }
        }
        Some(n) => println!("{}", serde_json::to_string_pretty(&Config::preset(n)?)?),
    }
    Ok(())
}

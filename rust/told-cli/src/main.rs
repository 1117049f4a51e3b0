//! `told`: the command-line tool of the told benchmark harness.

mod bench;
mod regress;
mod stream;
mod sweep;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;
use told_core::agent::{Agent, AgentKind, RandomAgent, TdMpc2};
use told_core::config::Config;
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
        #[arg(long, default_value_t = 0)]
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
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Environment steps to train for.
        #[arg(long)]
        steps: u64,
        /// Config preset (`told presets` lists them); `--set` overrides apply on top.
        #[arg(long, default_value = "tdmpc2")]
        preset: String,
        /// Override config keys, e.g. `--set mpc=false horizon=5` or `--set mpc=false --set horizon=5`.
        #[arg(long = "set", value_name = "KEY=VALUE", num_args = 1..)]
        set: Vec<String>,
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
        /// Continue the run in --out instead of refusing an existing one.
        #[arg(long)]
        resume: bool,
        /// No progress line.
        #[arg(long)]
        quiet: bool,
        /// Also stream eval returns and losses live to this rerun recording (`rerun FILE.rrd` opens it).
        #[arg(long, value_name = "FILE.rrd")]
        rerun: Option<PathBuf>,
        /// Also stream them live to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
        #[arg(long, value_name = "ADDR")]
        rerun_connect: Option<String>,
        #[command(flatten)]
        env_opts: EnvArgs,
    },
    /// Run every (algorithm, task, setting, seed) of experiment specs (benchmarks/*.toml), one process a run.
    ///
    /// Runs already complete are skipped, interrupted ones resume from their checkpoints.
    Sweep {
        /// Experiment spec files.
        #[arg(required = true)]
        specs: Vec<PathBuf>,
        /// `full`: the spec's [run] table (the paper's settings); `quick`: with its [quick] table on top.
        #[arg(long, value_enum, default_value_t = sweep::Profile::Full)]
        profile: sweep::Profile,
        /// Runs at a time on the local pool (default: the machine's cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run on this Ray cluster instead (`local`: start a local Ray instance).
        #[arg(long, value_name = "ADDRESS")]
        ray: Option<String>,
        /// List the runs and what would happen to each; run nothing.
        #[arg(long)]
        dry_run: bool,
        /// Print each run's folder and state as JSON lines (complete, resume, start, or different:
        /// the folder holds another run); run nothing. `lightzero_adapter.plots` reads it.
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
        #[arg(long)]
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
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Seed of the evaluation episodes.
        #[arg(long, default_value_t = 12345)]
        seed: u64,
        /// libtorch device: cpu, cuda or cuda:N.
        #[arg(long, default_value = "cpu")]
        device: String,
        /// Config overrides on top of the run's own, for how it acts (e.g. `simulations=100`,
        /// `c1=2`, `search=gumbel`, `mppi_eval_mean=true`); keys that change the model's
        /// shapes fail when the checkpoint is loaded.
        #[arg(long = "set", value_name = "KEY=VALUE", num_args = 1..)]
        set: Vec<String>,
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
    /// TD-MPC2: updates per second and ms per action (MPPI, policy), per preset.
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
        /// Where to write the JSON report.
        #[arg(long, default_value = "results/bench/tdmpc2.json")]
        out: PathBuf,
    },
    /// TOLD-ZERO: tree-search simulations per second, tree alone and with an MLP model.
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
    fn name(self) -> &'static str {
        match self {
            Algo::Random => "random",
            Algo::Tdmpc2 => "tdmpc2",
            Algo::Told => "told",
            Algo::ToldZero => "told-zero",
        }
    }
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

fn main() -> ExitCode {
    keep_freed_memory();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Envs { native } => list_envs(native),
        Command::Rollout { env, seed, steps, policy, jsonl, env_opts } => rollout(&env, seed, steps, policy, jsonl, &env_opts.options()?),
        Command::Train { algo, env, seed, steps, preset, set, eval_every, eval_episodes, device, threads, out, resume, quiet, rerun, rerun_connect, env_opts } => {
            let rerun = stream::Target::from_args(rerun, rerun_connect)?;
            let cfg = sweep::run_config(&preset, eval_every, eval_episodes, &set, steps)?;
            if threads < 1 {
                bail!("--threads must be at least 1");
            }
            tch::set_num_threads(threads);
            let device = told_core::device(&device)?;
            let algo_name = algo.name();
            let out = out.unwrap_or_else(|| PathBuf::from(format!("results/runs/{algo_name}/{}/seed_{seed}", env.replace(':', "_"))));
            let run = RunSpec { algo, env, env_opts: env_opts.options()?, seed, steps, preset, cfg, device };
            train_cmd(&run, &out, resume, quiet, rerun.as_ref())
        }
        Command::Sweep { specs, profile, jobs, ray, dry_run, status, rerun, rerun_connect } => {
            let rerun = stream::Target::from_args(rerun.then(|| PathBuf::from("run.rrd")), rerun_connect)?;
            if status {
                return sweep::status_cmd(&specs, profile);
            }
            let opts = sweep::RunOptions { jobs: jobs.unwrap_or_else(cores), ray: ray.as_deref(), rerun: rerun.as_ref(), dry_run };
            sweep::sweep_cmd(&specs, profile, &opts)
        }
        Command::Regress { spec, out, jobs, only } => regress::regress_cmd(&spec, out, jobs.unwrap_or_else(cores), &only),
        Command::Eval { checkpoint, episodes, seed, device, set } => eval_cmd(&checkpoint, episodes, seed, &device, &set),
        Command::Presets { name } => presets_cmd(name.as_deref()),
        Command::Bench { what: BenchWhat::Envs { steps, out, python } } => bench::envs(steps, &out, python),
        Command::Bench { what: BenchWhat::Tdmpc2 { presets, updates, actions, threads, out } } => bench::tdmpc2(&presets, updates, actions, threads, &out),
        Command::Bench { what: BenchWhat::ToldZero { roots, simulations, actions, searches, out } } => bench::told_zero(roots, simulations, actions, searches, &out),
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
    let obs_dim = env.observation_space().flat_dim();
    let episode_length = env.max_episode_steps().unwrap_or(1000);
    Ok(match run.algo {
        Algo::Random => Box::new(RandomAgent::new(env.action_space().clone(), run.seed)),
        Algo::Tdmpc2 => {
            let told_envs::Space::Box { shape, .. } = env.action_space() else {
                bail!("tdmpc2 needs a continuous (Box) action space; {} has {}", run.env, env.action_space());
            };
            let action_dim = shape.iter().product();
            Box::new(TdMpc2::new(run.cfg.clone(), obs_dim, action_dim, episode_length, run.seed, run.device)?)
        }
        Algo::Told | Algo::ToldZero => {
            let told_envs::Space::Discrete { n } = env.action_space() else {
                bail!("{} needs a discrete action space; {} has {} (use --algo tdmpc2 for continuous tasks)", run.algo.name(), run.env, env.action_space());
            };
            let kind = if run.algo == Algo::Told { AgentKind::Told } else { AgentKind::ToldZero };
            Box::new(TdMpc2::new_discrete(kind, run.cfg.clone(), obs_dim, *n, episode_length, run.seed, run.device)?)
        }
    })
}

fn train_cmd(run: &RunSpec, out: &std::path::Path, resume: bool, quiet: bool, rerun: Option<&stream::Target>) -> anyhow::Result<()> {
    let (mut env, mut eval_envs) = make_envs(&run.env, &run.env_opts, run.cfg.eval_episodes)?;
    let mut agent = build_agent(run, env.as_ref())?;
    let described = agent.describe();
    let config = json!({
        "algo": agent.name(), "env": run.env, "seed": run.seed, "steps": run.steps, "preset": run.preset,
        "agent": run.cfg, "action_repeat": run.env_opts.action_repeat, "gym_kwargs": run.env_opts.gym_kwargs,
        "device": format!("{:?}", run.device), "threads": tch::get_num_threads(),
    });
    if !quiet {
        eprintln!("{} on {} (seed {}), {} env steps -> {}", agent.name(), run.env, run.seed, run.steps, out.display());
        if !described.is_null() {
            eprintln!("derived: {}  params: {}", described["derived"], described["num_params"]);
        }
    }
    let state = if resume && out.join("run.json").exists() {
        let state = told_core::train::prepare_resume(agent.as_mut(), out)
            .with_context(|| format!("resuming {}", out.display()))?;
        if !quiet {
            eprintln!("resuming at env step {} (episode {}, {} evaluations done)", state.step, state.episode, state.evals);
        }
        state
    } else {
        LoopState::default()
    };
    let header = json!({
        "config": config, "derived": described.get("derived"), "num_params": described.get("num_params"),
        "seed": run.seed, "algo": agent.name(), "env": run.env, "backend": env.backend(),
        "observation_space": env.observation_space(), "action_space": env.action_space(),
        "max_episode_steps": env.max_episode_steps(),
    });
    // The rerun sink starts before the run folder is touched: a sink that cannot start fails here.
    let sink = match rerun {
        Some(t) => Some(stream::start(t, &format!("{}/{}/seed_{}", agent.name(), run.env.replace(':', "_"), run.seed))?),
        None => None,
    };
    let mut writer = RunWriter::create(out, header, resume).with_context(|| format!("opening the run folder {}", out.display()))?;
    let sink = sink.map(|(sink, pipe)| {
        writer.stream_to(Box::new(pipe));
        sink
    });
    let opts = TrainOptions { steps: run.steps, eval_every: run.cfg.eval_every, eval_episodes: run.cfg.eval_episodes, seed: run.seed, checkpoint_every: run.cfg.checkpoint_every };
    let mut progress = Progress::new(format!("{} {} seed {}", agent.name(), run.env, run.seed), run.steps, quiet);
    let result = train(agent.as_mut(), env.as_mut(), &mut eval_envs, &opts, state.clone(), &mut writer, &mut progress);
    writer.set("peak_rss_mib", json!(told_core::results::peak_rss_mib()))?;
    let result = result.map_err(anyhow::Error::from).and_then(|rows| {
        let final_state = LoopState { step: run.steps, episode: 0, evals: state.evals + rows.len() as u64 };
        told_core::train::save_checkpoint(agent.as_ref(), out, &final_state)?;
        Ok(rows)
    });
    let status = match &result {
        Ok(_) => "complete".to_string(),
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
        Err(e) => Err(e),
    }
}

fn eval_cmd(checkpoint: &std::path::Path, episodes: usize, seed: u64, device: &str, set: &[String]) -> anyhow::Result<()> {
    let run_dir = if checkpoint.join("run.json").exists() { checkpoint.to_path_buf() } else { checkpoint.parent().map(PathBuf::from).unwrap_or_default() };
    let head: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("run.json")).with_context(|| format!("{} is not a run folder or its checkpoint (no run.json)", checkpoint.display()))?,
    )?;
    let c = &head["config"];
    let algo = match c["algo"].as_str() {
        Some("random") => Algo::Random,
        Some("tdmpc2") => Algo::Tdmpc2,
        Some("told") => Algo::Told,
        Some("told-zero") => Algo::ToldZero,
        other => bail!("run.json names an unknown algo {other:?}"),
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
    told_core::train::load_checkpoint(agent.as_mut(), &run_dir)?;
    let seeds: Vec<u64> = (0..episodes).map(|k| told_core::eval::eval_seed(seed, u64::MAX, k)).collect();
    let returns = told_core::eval::evaluate(agent.as_mut(), &mut eval_envs, &seeds)?;
    let row = told_core::results::EvalRow::from_returns(0, seed, &returns, 0.0);
    println!(
        "{} on {}: mean {:.2}, std {:.2}, min {:.2}, max {:.2} over {} episodes",
        agent.name(), run.env, row.reward, row.reward_std, row.reward_min, row.reward_max, row.episodes
    );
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

//! `told`: the command-line tool of the told benchmark harness.

mod bench;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;
use told_core::agent::{Agent, RandomAgent};
use told_core::progress::Progress;
use told_core::results::RunWriter;
use told_core::train::{TrainOptions, train};
use told_envs::{Action, Env, EnvOptions};

/// Model-based RL with planning: TD-MPC2, TOLD and TOLD-ZERO on gymnasium-exact tasks.
#[derive(Parser)]
#[command(name = "told", version, about, long_about = None)]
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
        /// The algorithm. (`random`: the random-policy baseline.)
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
        /// Evaluate every this many env steps (and at step 0 and at the end).
        #[arg(long, default_value_t = 1000)]
        eval_every: u64,
        /// Episodes per evaluation (each on its own env instance).
        #[arg(long, default_value_t = 10)]
        eval_episodes: usize,
        /// The run folder. Default: results/runs/<algo>/<env>/seed_<seed>.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the run in --out instead of refusing an existing one.
        #[arg(long)]
        resume: bool,
        /// No progress line.
        #[arg(long)]
        quiet: bool,
        #[command(flatten)]
        env_opts: EnvArgs,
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
        /// Python with gymnasium (default: $VIRTUAL_ENV/bin/python, else python3).
        #[arg(long)]
        python: Option<PathBuf>,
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

#[derive(Copy, Clone, Debug, ValueEnum)]
enum Algo {
    /// The random-policy baseline.
    Random,
}

fn main() -> ExitCode {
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
        Command::Train { algo, env, seed, steps, eval_every, eval_episodes, out, resume, quiet, env_opts } => {
            if eval_every == 0 || eval_episodes == 0 {
                bail!("--eval-every and --eval-episodes must be at least 1");
            }
            let opts = TrainOptions { steps, eval_every, eval_episodes, seed };
            let algo_name = format!("{algo:?}").to_lowercase();
            let out = out.unwrap_or_else(|| PathBuf::from(format!("results/runs/{algo_name}/{}/seed_{seed}", env.replace(':', "_"))));
            train_cmd(algo, &env, &env_opts.options()?, &opts, &out, resume, quiet)
        }
        Command::Bench { what: BenchWhat::Envs { steps, out, python } } => bench::envs(steps, &out, python),
    }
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
        let action = agent.act(&[obs.as_slice()], false)?.pop().expect("one action");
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

fn train_cmd(algo: Algo, id: &str, env_opts: &EnvOptions, opts: &TrainOptions, out: &std::path::Path, resume: bool, quiet: bool) -> anyhow::Result<()> {
    let mut env = make(id, env_opts)?;
    let mut eval_envs = (0..opts.eval_episodes).map(|_| make(id, env_opts)).collect::<anyhow::Result<Vec<_>>>()?;
    let mut agent: Box<dyn Agent> = match algo {
        Algo::Random => Box::new(RandomAgent::new(env.action_space().clone(), opts.seed)),
    };
    let config = json!({
        "algo": agent.name(), "env": id, "steps": opts.steps, "eval_every": opts.eval_every,
        "eval_episodes": opts.eval_episodes, "action_repeat": env_opts.action_repeat,
        "gym_kwargs": env_opts.gym_kwargs,
    });
    let header = json!({
        "config": config, "seed": opts.seed, "algo": agent.name(), "env": id, "backend": env.backend(),
        "observation_space": env.observation_space(), "action_space": env.action_space(),
        "max_episode_steps": env.max_episode_steps(),
    });
    let mut writer = RunWriter::create(out, header, resume).with_context(|| format!("opening the run folder {}", out.display()))?;
    let mut progress = Progress::new(format!("{} {id} seed {}", agent.name(), opts.seed), opts.steps, quiet);
    let result = train(agent.as_mut(), env.as_mut(), &mut eval_envs, opts, &mut writer, &mut progress);
    writer.set("peak_rss_mib", json!(told_core::results::peak_rss_mib()))?;
    match result {
        Ok(rows) => {
            writer.finish("complete")?;
            let last = rows.last().map_or(f64::NAN, |r| r.reward);
            println!("{}: {} evaluations, last eval return {last:.2}", out.display(), rows.len());
            Ok(())
        }
        Err(e) => {
            writer.finish(&format!("failed: {e}"))?;
            Err(e.into())
        }
    }
}

//! The training loop: act, step, observe, update; evaluate every `eval_every` env steps;
//! checkpoint at episode ends; resume from the last checkpoint.
//!
//! Every source of randomness is a pure function of the run seed and a counter that the
//! checkpoint holds (training episode k resets with seed `train_seed(seed, k)`, evaluation
//! j's episodes with `eval_seed(seed, j, i)`, the agent reseeds from its own counters), so a
//! run stopped and resumed writes the same rows as one that ran through (CPU, one thread).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::json;
use told_envs::Env;

use crate::agent::{Agent, Transition};
use crate::eval::{derive_seed, eval_seed, evaluate};
use crate::progress::Progress;
use crate::results::{EvalRow, RunWriter, read_eval_csv, write_atomic};

/// How long to train and how to evaluate and checkpoint (SPEC §4).
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Environment steps to train for.
    pub steps: u64,
    /// Evaluate every this many env steps (and at step 0 and at the end).
    pub eval_every: u64,
    /// Episodes per evaluation, each on its own env instance.
    pub eval_episodes: usize,
    /// The run seed: training env, agent and evaluation seeds derive from it.
    pub seed: u64,
    /// Checkpoint at the first episode end after every this many env steps (0: only at the end).
    pub checkpoint_every: u64,
}

/// The seed of training episode `episode`.
pub fn train_seed(run_seed: u64, episode: u64) -> u64 {
    if episode == 0 { run_seed } else { derive_seed(&[0x7a1_4ee, run_seed, episode]) }
}

/// Where the loop stands; saved with every checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    /// Env steps done.
    pub step: u64,
    /// Training episodes finished.
    pub episode: u64,
    /// Evaluations done.
    pub evals: u64,
}

/// Where a run's wall time goes, in seconds, by phase (written into `run.json` as `time_s`
/// at every evaluation: since the process started the run, or resumed it).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PhaseTimes {
    /// Choosing the training env's actions (planning or searching included).
    pub act: f64,
    /// Stepping and resetting the training env.
    pub env: f64,
    /// Storing transitions and the updates.
    pub update: f64,
    /// The evaluations (their episodes, actions and env steps).
    pub eval: f64,
    /// Writing checkpoints.
    pub checkpoint: f64,
    /// Everything from the loop's start.
    pub total: f64,
}

/// Runs `f`, adding its wall time to `acc`.
fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t0 = std::time::Instant::now();
    let out = f();
    *acc += t0.elapsed().as_secs_f64();
    out
}

/// The checkpoint folder of a run.
pub fn checkpoint_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoint")
}

/// Writes a checkpoint atomically: into `checkpoint.tmp`, then swapped in for `checkpoint`.
pub fn save_checkpoint(agent: &dyn Agent, run_dir: &Path, state: &LoopState) -> crate::Result<()> {
    let dir = checkpoint_dir(run_dir);
    let tmp = run_dir.join("checkpoint.tmp");
    let old = run_dir.join("checkpoint.old");
    let io = |e: std::io::Error| crate::Error::Config(format!("writing the checkpoint in {}: {e}", run_dir.display()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(io)?;
    agent.save(&tmp)?;
    write_atomic(&tmp.join("loop.json"), serde_json::to_string(state).expect("serialisable").as_bytes())?;
    let _ = std::fs::remove_dir_all(&old);
    if dir.exists() {
        std::fs::rename(&dir, &old).map_err(io)?;
    }
    std::fs::rename(&tmp, &dir).map_err(io)?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Loads the run's last checkpoint into `agent`; returns where the loop stood.
pub fn load_checkpoint(agent: &mut dyn Agent, run_dir: &Path) -> crate::Result<LoopState> {
    let dir = checkpoint_dir(run_dir);
    // A crash between the two renames leaves the previous checkpoint as checkpoint.old.
    let dir = if dir.exists() { dir } else { run_dir.join("checkpoint.old") };
    let text = std::fs::read_to_string(dir.join("loop.json"))
        .map_err(|e| crate::Error::Config(format!("no checkpoint to resume in {} ({e}); start the run without --resume", run_dir.display())))?;
    let state: LoopState = serde_json::from_str(&text).map_err(|e| crate::Error::Config(format!("{}: {e}", dir.display())))?;
    agent.load(&dir)?;
    Ok(state)
}

/// Drops rows written after the checkpoint (they are recomputed identically on resume).
fn truncate_after(run_dir: &Path, step: u64) -> crate::Result<()> {
    let eval_path = run_dir.join("eval.csv");
    if eval_path.exists() {
        let rows = read_eval_csv(&eval_path)?;
        let text = std::fs::read_to_string(&eval_path).unwrap_or_default();
        let mut lines = text.lines();
        let mut out = String::from(lines.next().unwrap_or_default());
        out.push('\n');
        for (row, line) in rows.iter().zip(lines.filter(|l| !l.trim().is_empty())) {
            if row.step <= step {
                out.push_str(line);
                out.push('\n');
            }
        }
        write_atomic(&eval_path, out.as_bytes())?;
    }
    let train_path = run_dir.join("train.jsonl");
    if let Ok(text) = std::fs::read_to_string(&train_path) {
        let kept: String = text
            .lines()
            .filter(|l| serde_json::from_str::<serde_json::Value>(l).ok().and_then(|v| v["step"].as_u64()).is_none_or(|s| s <= step))
            .map(|l| format!("{l}\n"))
            .collect();
        write_atomic(&train_path, kept.as_bytes())?;
    }
    Ok(())
}

/// Prepares a resume: loads the checkpoint and trims the rows written after it. Call before
/// reopening the run folder with [`RunWriter::create`] (resume = true).
pub fn prepare_resume(agent: &mut dyn Agent, run_dir: &Path) -> crate::Result<LoopState> {
    let state = load_checkpoint(agent, run_dir)?;
    truncate_after(run_dir, state.step)?;
    Ok(state)
}

/// Trains `agent` on `env` from `state` (default for a fresh run) to `opts.steps` env steps,
/// evaluating on `eval_envs` (one per evaluation episode), writing rows to `writer` and
/// checkpoints into the run folder. Returns the eval rows written by this call.
pub fn train(
    agent: &mut dyn Agent,
    env: &mut dyn Env,
    eval_envs: &mut [Box<dyn Env>],
    opts: &TrainOptions,
    mut state: LoopState,
    writer: &mut RunWriter,
    progress: &mut Progress,
) -> crate::Result<Vec<EvalRow>> {
    assert_eq!(eval_envs.len(), opts.eval_episodes, "one eval env per eval episode");
    let start = std::time::Instant::now();
    let run_dir = writer.dir().to_path_buf();
    // A resumed run's wall clock (eval.csv's wall_s) goes on from its last evaluation kept, and
    // its progress line shows that evaluation's return until the next one.
    let last_kept = if state.step > 0 { read_eval_csv(&run_dir.join("eval.csv")).ok().and_then(|rows| rows.last().cloned()) } else { None };
    let wall_before = last_kept.as_ref().map_or(0.0, |r| r.wall_s);
    if let Some(r) = &last_kept {
        progress.last_eval = Some(r.reward);
    }
    let mut rows = Vec::new();
    let mut times = PhaseTimes::default();
    let mut eval_at = |agent: &mut dyn Agent, step: u64, state: &mut LoopState, writer: &mut RunWriter, progress: &mut Progress, times: &mut PhaseTimes| -> crate::Result<()> {
        let seeds: Vec<u64> = (0..opts.eval_episodes).map(|k| eval_seed(opts.seed, state.evals, k)).collect();
        let returns = timed(&mut times.eval, || evaluate(agent, eval_envs, &seeds))?;
        let row = EvalRow::from_returns(step, opts.seed, &returns, wall_before + start.elapsed().as_secs_f64());
        times.total = start.elapsed().as_secs_f64();
        writer.set("time_s", serde_json::to_value(&*times).expect("serialisable"))?;
        writer.eval(&row)?;
        progress.last_eval = Some(row.reward);
        rows.push(row);
        state.evals += 1;
        Ok(())
    };

    if state.step == 0 && state.evals == 0 {
        eval_at(agent, 0, &mut state, writer, progress, &mut times)?;
    }
    let mut obs = timed(&mut times.env, || env.reset(Some(train_seed(opts.seed, state.episode))))?;
    let mut t0 = true;
    let (mut ep_return, mut ep_len) = (0.0f64, 0u64);
    let mut next_ckpt = state.step.checked_div(opts.checkpoint_every).map_or(u64::MAX, |k| (k + 1) * opts.checkpoint_every);
    progress.begin(state.step);
    while state.step < opts.steps {
        let step = state.step + 1;
        let action = timed(&mut times.act, || agent.act(&[obs.as_slice()], &[t0], false))?.pop().expect("one action per observation");
        let out = timed(&mut times.env, || env.step(&action))?;
        t0 = false;
        ep_return += out.reward;
        ep_len += 1;
        let update = timed(&mut times.update, || {
            agent
                .observe(&Transition { obs: &obs, action: &action, reward: out.reward, next_obs: &out.obs, terminated: out.terminated, truncated: out.truncated })
                .map_err(|e| e.in_env(env.id()))?;
            agent.update(step)
        });
        if let Some(mut metrics) = update? {
            if let Some(o) = metrics.as_object_mut() {
                o.insert("step".into(), json!(step));
            }
            writer.train(&metrics)?;
        }
        state.step = step;
        let episode_end = out.terminated || out.truncated;
        if episode_end {
            writer.train(&json!({"step": step, "episode": state.episode, "episode_return": ep_return, "episode_length": ep_len, "terminated": out.terminated}))?;
            state.episode += 1;
            ep_return = 0.0;
            ep_len = 0;
        } else {
            obs = out.obs;
        }
        if step.is_multiple_of(opts.eval_every) || step == opts.steps {
            eval_at(agent, step, &mut state, writer, progress, &mut times)?;
        }
        if episode_end {
            if step >= next_ckpt {
                timed(&mut times.checkpoint, || save_checkpoint(agent, &run_dir, &state))?;
                next_ckpt = (step / opts.checkpoint_every + 1) * opts.checkpoint_every;
            }
            obs = timed(&mut times.env, || env.reset(Some(train_seed(opts.seed, state.episode))))?;
            t0 = true;
        }
        progress.update(step, false);
    }
    progress.finish(opts.steps);
    Ok(rows)
}

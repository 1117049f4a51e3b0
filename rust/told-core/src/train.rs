//! The training loop: act, step, observe, update; evaluate every `eval_every` env steps;
//! checkpoint at episode ends; resume from the last checkpoint.
//!
//! Checkpoints ([`crate::checkpoint`]) are written at the step-0 evaluation and then at the
//! first episode end after each evaluation, after every `checkpoint_every` env steps, and
//! after `checkpoint_minutes` of wall time since the last one, whichever comes first; and at
//! the end of the run when it ends an episode. A killed run so loses at most the work since
//! the last of those: bounded by an evaluation interval or `checkpoint_minutes`, plus the
//! episode in progress. A stop request ([`TrainOptions::stop`], set by `told train`'s SIGINT
//! and SIGTERM handler) finishes the episode in progress, checkpoints and returns
//! [`crate::Error::Interrupted`].
//!
//! Every source of randomness is a pure function of the run seed and a counter that the
//! checkpoint holds (training episode k resets with seed `train_seed(seed, k)`, evaluation
//! j's episodes with `eval_seed(seed, j, i)`, the agent reseeds from its own counters), so a
//! run stopped and resumed writes the same rows as one that ran through (CPU, one thread).

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use told_envs::Env;

use crate::agent::{Agent, Transition};
use crate::checkpoint::{self, Which};
use crate::eval::{derive_seed, eval_seed, evaluate, evaluate_probed};
use crate::progress::Progress;
use crate::results::{EvalRow, RunWriter, read_eval_csv};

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
    /// Checkpoint at the first episode end after this many minutes of wall time since the
    /// last checkpoint (the bound on what a crash loses; 0: no wall-time checkpoints).
    pub checkpoint_minutes: f64,
    /// The run's identity, written into every checkpoint ([`crate::checkpoint`]).
    pub identity: Value,
    /// Set to ask the loop to stop at the next episode end (checkpointed).
    pub stop: Option<&'static AtomicBool>,
    /// Stop right after the evaluation at this env step (`told train --until`): the run's first
    /// evaluations exactly as the whole run makes them (the length, and all it schedules, is
    /// still `steps`). `None`: run to `steps`.
    pub until: Option<u64>,
    /// Probe every evaluation (`told train --probe`): what the search and the model saw at
    /// each step, set against the true discounted returns, one line per evaluation in the run
    /// folder's `probe.jsonl` ([`crate::probe`]). It changes none of the run's numbers.
    pub probe: bool,
}

impl TrainOptions {
    /// Options with no wall-time checkpoints, no identity and no stop flag.
    pub fn new(steps: u64, eval_every: u64, eval_episodes: usize, seed: u64, checkpoint_every: u64) -> Self {
        TrainOptions { steps, eval_every, eval_episodes, seed, checkpoint_every, checkpoint_minutes: 0.0, identity: Value::Null, stop: None, until: None, probe: false }
    }
}

/// The default of [`TrainOptions::checkpoint_minutes`] for `told train`.
pub const CHECKPOINT_MINUTES: f64 = 10.0;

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

use crate::results::PROBE_FILE;
/// The probe's tail: the last steps of each episode, averaged apart.
pub const PROBE_TAIL: usize = 20;

/// Runs `f`, adding its wall time to `acc`.
fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t0 = std::time::Instant::now();
    let out = f();
    *acc += t0.elapsed().as_secs_f64();
    out
}

/// Prepares a resume: loads the checkpoint `which` (checked, and checked to belong to the run
/// `identity` but for the keys in `skip`), trims the rows written after it and drops a stale
/// final state. Call before reopening the run folder with [`RunWriter::create`] (resume =
/// true).
pub fn prepare_resume(agent: &mut dyn Agent, run_dir: &Path, which: Which, identity: &Value, skip: &[&str]) -> crate::Result<LoopState> {
    let state = checkpoint::load(agent, run_dir, which, identity, skip)?;
    // The rows written after the checkpoint are computed again, identically.
    crate::results::truncate_run_after(run_dir, state.step)?;
    let _ = std::fs::remove_dir_all(checkpoint::final_dir(run_dir));
    Ok(state)
}

/// One training-env step (env step `step`): the agent's action, the env's step, the
/// transition observed and the updates owed (their logged metrics written).
fn learn_step(agent: &mut dyn Agent, env: &mut dyn Env, obs: &[f32], t0: bool, step: u64, writer: &mut RunWriter, times: &mut PhaseTimes) -> crate::Result<told_envs::Step> {
    let action = timed(&mut times.act, || agent.act(&[obs], &[t0], false))?.pop().expect("one action per observation");
    let out = timed(&mut times.env, || env.step(&action))?;
    let update = timed(&mut times.update, || {
        agent
            .observe(&Transition { obs, action: &action, reward: out.reward, next_obs: &out.obs, terminated: out.terminated, truncated: out.truncated })
            .map_err(|e| e.in_env(env.id()))?;
        agent.update(step)
    });
    if let Some(mut metrics) = update? {
        if let Some(o) = metrics.as_object_mut() {
            o.insert("step".into(), json!(step));
        }
        writer.train(&metrics)?;
    }
    Ok(out)
}

/// When an episode end is checkpointed: after every `checkpoint_every` env steps, after a new
/// evaluation, after `checkpoint_minutes` of wall time, at the run's end, and on a stop request.
struct CheckpointSchedule {
    next_step: u64,
    evals_at_last: u64,
    last: std::time::Instant,
}

impl CheckpointSchedule {
    fn new(opts: &TrainOptions, state: &LoopState) -> Self {
        let next_step = state.step.checked_div(opts.checkpoint_every).map_or(u64::MAX, |k| (k + 1) * opts.checkpoint_every);
        CheckpointSchedule { next_step, evals_at_last: state.evals, last: std::time::Instant::now() }
    }

    fn due(&self, state: &LoopState, opts: &TrainOptions, stopping: bool) -> bool {
        state.step >= self.next_step
            || state.evals > self.evals_at_last
            || (opts.checkpoint_minutes > 0.0 && self.last.elapsed().as_secs_f64() >= 60.0 * opts.checkpoint_minutes)
            || state.step == opts.steps
            || stopping
    }

    fn saved(&mut self, state: &LoopState, opts: &TrainOptions) {
        self.last = std::time::Instant::now();
        self.evals_at_last = state.evals;
        if opts.checkpoint_every > 0 {
            self.next_step = (state.step / opts.checkpoint_every + 1) * opts.checkpoint_every;
        }
    }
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
    let run_dir = writer.dir().to_path_buf();
    let mut evals = Evaluations::new(&run_dir, &state, progress);
    let mut times = PhaseTimes::default();
    let mut eval_at = |agent: &mut dyn Agent, step: u64, state: &mut LoopState, writer: &mut RunWriter, progress: &mut Progress, times: &mut PhaseTimes| {
        evals.run(agent, eval_envs, opts, step, state, writer, progress, times)
    };

    let stop_requested = || opts.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed));
    let mut schedule = CheckpointSchedule::new(opts, &state);
    let save = |agent: &dyn Agent, state: &LoopState, times: &mut PhaseTimes, schedule: &mut CheckpointSchedule| -> crate::Result<()> {
        timed(&mut times.checkpoint, || checkpoint::save(agent, &run_dir, state, &opts.identity))?;
        schedule.saved(state, opts);
        Ok(())
    };
    if state.step == 0 && state.evals == 0 {
        eval_at(agent, 0, &mut state, writer, progress, &mut times)?;
        save(agent, &state, &mut times, &mut schedule)?;
    }
    if opts.until == Some(state.step) {
        progress.finish(state.step);
        return Ok(evals.rows);
    }
    if stop_requested() {
        return Err(crate::Error::Interrupted { step: state.step });
    }
    let mut obs = timed(&mut times.env, || env.reset(Some(train_seed(opts.seed, state.episode))))?;
    let mut t0 = true;
    let (mut ep_return, mut ep_len) = (0.0f64, 0u64);
    let mut told_stop = false;
    progress.begin(state.step);
    while state.step < opts.steps {
        let step = state.step + 1;
        let out = learn_step(agent, env, &obs, t0, step, writer, &mut times)?;
        t0 = false;
        ep_return += out.reward;
        ep_len += 1;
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
            if opts.until == Some(step) {
                progress.finish(step);
                return Ok(evals.rows);
            }
        }
        let stopping = stop_requested();
        if stopping && !episode_end && !told_stop {
            told_stop = true;
            eprintln!("\nstopping: finishing this episode to checkpoint it (interrupt again to stop at once; the run then resumes from its last checkpoint)");
        }
        if episode_end {
            if schedule.due(&state, opts, stopping) {
                save(agent, &state, &mut times, &mut schedule)?;
            }
            if stopping && step < opts.steps {
                progress.finish(step);
                return Err(crate::Error::Interrupted { step });
            }
            if step < opts.steps {
                obs = timed(&mut times.env, || env.reset(Some(train_seed(opts.seed, state.episode))))?;
                t0 = true;
            }
        } else if step == opts.steps {
            // The run ends inside an episode: its final state is kept for evaluation, and the
            // checkpoint stays at the last episode end, where a longer run would go on.
            timed(&mut times.checkpoint, || checkpoint::save_final(agent, &run_dir, &state, &opts.identity))?;
        }
        progress.update(step, false);
    }
    progress.finish(opts.steps);
    Ok(evals.rows)
}

/// The evaluations of one `train` call, and the wall clock eval.csv records (a resumed run's
/// goes on from its last evaluation kept).
struct Evaluations {
    start: std::time::Instant,
    wall_before: f64,
    rows: Vec<EvalRow>,
}

impl Evaluations {
    fn new(run_dir: &Path, state: &LoopState, progress: &mut Progress) -> Self {
        // A resumed run's progress line shows its last evaluation's return until the next one.
        let last_kept = if state.step > 0 { read_eval_csv(&run_dir.join("eval.csv")).ok().and_then(|rows| rows.last().cloned()) } else { None };
        if let Some(r) = &last_kept {
            progress.last_eval = Some(r.reward);
        }
        Evaluations { start: std::time::Instant::now(), wall_before: last_kept.as_ref().map_or(0.0, |r| r.wall_s), rows: Vec::new() }
    }

    /// Evaluation number `state.evals` at env step `step`: its episodes, its row written.
    fn run(
        &mut self,
        agent: &mut dyn Agent,
        eval_envs: &mut [Box<dyn Env>],
        opts: &TrainOptions,
        step: u64,
        state: &mut LoopState,
        writer: &mut RunWriter,
        progress: &mut Progress,
        times: &mut PhaseTimes,
    ) -> crate::Result<()> {
        let seeds: Vec<u64> = (0..opts.eval_episodes).map(|k| eval_seed(opts.seed, state.evals, k)).collect();
        let returns = if opts.probe {
            let (returns, logs) = timed(&mut times.eval, || evaluate_probed(agent, eval_envs, &seeds))?;
            let gamma = agent.learner().map_or(1.0, |l| l.derived().discount);
            let record = crate::probe::evaluation_record(step, &logs, gamma, PROBE_TAIL);
            crate::results::append_line(&writer.dir().join(PROBE_FILE), &record)?;
            returns
        } else {
            timed(&mut times.eval, || evaluate(agent, eval_envs, &seeds))?
        };
        let row = EvalRow::from_returns(step, opts.seed, &returns, self.wall_before + self.start.elapsed().as_secs_f64())
            .with_updates(agent.learner().map(|l| l.updates()));
        times.total = self.start.elapsed().as_secs_f64();
        writer.set("time_s", serde_json::to_value(&*times).expect("serialisable"))?;
        writer.eval(&row)?;
        progress.last_eval = Some(row.reward);
        self.rows.push(row);
        state.evals += 1;
        Ok(())
    }
}

//! The training loop: act, step, observe, update; evaluate every `eval_every` env steps.

use serde_json::json;
use told_envs::Env;

use crate::agent::{Agent, Transition};
use crate::eval::{eval_seed, evaluate};
use crate::progress::Progress;
use crate::results::{EvalRow, RunWriter};

/// How long to train and how to evaluate (SPEC §4).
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
}

/// Trains `agent` on `env` for `opts.steps` env steps, evaluating on `eval_envs`
/// (one per evaluation episode), writing rows to `writer`. Returns the eval rows.
pub fn train(
    agent: &mut dyn Agent,
    env: &mut dyn Env,
    eval_envs: &mut [Box<dyn Env>],
    opts: &TrainOptions,
    writer: &mut RunWriter,
    progress: &mut Progress,
) -> crate::Result<Vec<EvalRow>> {
    assert_eq!(eval_envs.len(), opts.eval_episodes, "one eval env per eval episode");
    let start = std::time::Instant::now();
    let mut rows = Vec::new();
    let mut obs = env.reset(Some(opts.seed))?;
    let (mut episode, mut ep_return, mut ep_len) = (0u64, 0.0f64, 0u64);
    let mut eval_index = 0;
    evaluate_at(agent, eval_envs, opts, 0, eval_index, start, writer, progress, &mut rows)?;
    for step in 1..=opts.steps {
        let action = agent.act(&[obs.as_slice()], false)?.pop().expect("one action per observation");
        let out = env.step(&action)?;
        ep_return += out.reward;
        ep_len += 1;
        agent.observe(&Transition {
            obs: &obs,
            action: &action,
            reward: out.reward,
            next_obs: &out.obs,
            terminated: out.terminated,
            truncated: out.truncated,
        });
        if let Some(metrics) = agent.update(step)? {
            let mut m = metrics;
            m.as_object_mut().map(|o| o.insert("step".into(), json!(step)));
            writer.train(&m)?;
        }
        if out.terminated || out.truncated {
            writer.train(&json!({"step": step, "episode": episode, "episode_return": ep_return, "episode_length": ep_len, "terminated": out.terminated}))?;
            episode += 1;
            ep_return = 0.0;
            ep_len = 0;
            obs = env.reset(None)?;
        } else {
            obs = out.obs;
        }
        if step % opts.eval_every == 0 || step == opts.steps {
            eval_index += 1;
            evaluate_at(agent, eval_envs, opts, step, eval_index, start, writer, progress, &mut rows)?;
        }
        progress.update(step, false);
    }
    progress.finish(opts.steps);
    Ok(rows)
}

/// Runs evaluation number `index` at env step `step` and records its row.
fn evaluate_at(
    agent: &mut dyn Agent,
    eval_envs: &mut [Box<dyn Env>],
    opts: &TrainOptions,
    step: u64,
    index: u64,
    start: std::time::Instant,
    writer: &mut RunWriter,
    progress: &mut Progress,
    rows: &mut Vec<EvalRow>,
) -> crate::Result<()> {
    let seeds: Vec<u64> = (0..opts.eval_episodes).map(|k| eval_seed(opts.seed, index, k)).collect();
    let returns = evaluate(agent, eval_envs, &seeds)?;
    let row = EvalRow::from_returns(step, opts.seed, &returns, start.elapsed().as_secs_f64());
    writer.eval(&row)?;
    progress.last_eval = Some(row.reward);
    rows.push(row);
    Ok(())
}

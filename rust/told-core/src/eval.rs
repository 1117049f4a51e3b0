//! Evaluation (SPEC §4): deterministic actions on separate env instances, all episodes
//! stepping together so the agent acts for all of them in one batched call per step.

use told_envs::{Action, Env};

use crate::agent::Agent;
use crate::probe::EpisodeLog;

/// The seed of episode `episode` in evaluation number `eval_index` of the run seeded `run_seed`.
///
/// Distinct per (run, evaluation, episode), never equal to a training seed, and a pure
/// function of its inputs, so a resumed run evaluates on the very episodes it would have.
pub fn eval_seed(run_seed: u64, eval_index: u64, episode: usize) -> u64 {
    derive_seed(&[0x5eed_e7a1, run_seed, eval_index, episode as u64])
}

/// A seed below 2^31 (every backend takes it: dm_control's RandomState needs < 2^32) derived from a sequence of words by chained
/// splitmix64 mixing: distinct sequences give distinct seeds with overwhelming probability.
pub fn derive_seed(words: &[u64]) -> u64 {
    let mut h: u64 = 0x9e37_79b9_7f4a_7c15;
    for &w in words {
        let mut z = h ^ w;
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        h = z ^ (z >> 31);
    }
    h >> 33
}

/// Runs one episode on each env (reset with the matching seed) to its end and returns
/// the undiscounted returns, in env order.
pub fn evaluate(agent: &mut dyn Agent, envs: &mut [Box<dyn Env>], seeds: &[u64]) -> crate::Result<Vec<f64>> {
    evaluate_with(agent, envs, seeds, None)
}

/// [`evaluate`], and each episode's [`EpisodeLog`] from the agent's probe (an agent without
/// one gives an error naming it). The returns are the ones [`evaluate`] gives: probing draws
/// nothing the agent's acting reads.
pub fn evaluate_probed(agent: &mut dyn Agent, envs: &mut [Box<dyn Env>], seeds: &[u64]) -> crate::Result<(Vec<f64>, Vec<EpisodeLog>)> {
    if !agent.enable_probe() {
        return Err(crate::Error::Config(format!("{} cannot be probed: --probe records a search's and a model's view, for told-zero and told", agent.name())));
    }
    let mut logs = vec![EpisodeLog::default(); envs.len()];
    let returns = evaluate_with(agent, envs, seeds, Some(&mut logs))?;
    Ok((returns, logs))
}

fn evaluate_with(agent: &mut dyn Agent, envs: &mut [Box<dyn Env>], seeds: &[u64], mut logs: Option<&mut [EpisodeLog]>) -> crate::Result<Vec<f64>> {
    assert_eq!(envs.len(), seeds.len(), "one seed per evaluation env");
    let mut obs: Vec<Vec<f32>> = Vec::with_capacity(envs.len());
    for (env, &seed) in envs.iter_mut().zip(seeds) {
        obs.push(env.reset(Some(seed))?);
    }
    let n = envs.len();
    let mut returns = vec![0.0; n];
    let mut done = vec![false; n];
    let mut t0 = vec![true; n];
    while done.iter().any(|d| !d) {
        // Every env's obs goes in (finished ones too), so a batched planner keeps one
        // warm-start slot per env; the actions of finished envs are dropped.
        let batch: Vec<&[f32]> = obs.iter().map(Vec::as_slice).collect();
        let actions = agent.act(&batch, &t0, true)?;
        let live: Vec<usize> = (0..n).filter(|&i| !done[i]).collect();
        let before: Vec<Vec<f32>> = if logs.is_some() { live.iter().map(|&i| obs[i].clone()).collect() } else { Vec::new() };
        for &i in &live {
            let step = envs[i].step(&actions[i])?;
            returns[i] += step.reward;
            if let Some(logs) = logs.as_deref_mut() {
                logs[i].rewards.push(step.reward);
                logs[i].terminated = step.terminated;
                logs[i].final_obs = step.obs.clone();
            }
            obs[i] = step.obs;
            done[i] = step.terminated || step.truncated;
        }
        if let Some(logs) = logs.as_deref_mut() {
            let prev: Vec<&[f32]> = before.iter().map(Vec::as_slice).collect();
            let next: Vec<&[f32]> = live.iter().map(|&i| obs[i].as_slice()).collect();
            let acts: Vec<Action> = live.iter().map(|&i| actions[i].clone()).collect();
            for (k, p) in agent.probe(&live, &prev, &acts, &next)?.into_iter().enumerate() {
                logs[live[k]].steps.push(p);
            }
        }
        t0.fill(false);
    }
    Ok(returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_seeds_are_distinct_and_stable() {
        let mut seen = std::collections::HashSet::new();
        for run in 0..5 {
            for e in 0..20 {
                for k in 0..10 {
                    assert!(seen.insert(eval_seed(run, e, k)), "collision at {run} {e} {k}");
                }
            }
        }
        assert_eq!(eval_seed(3, 4, 5), eval_seed(3, 4, 5));
        assert!(seen.iter().all(|s| *s < (1 << 31)));
    }
}

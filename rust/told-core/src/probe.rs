//! What an evaluation saw, step by step, for finding out why a run's returns dip
//! (`told train --probe`, `told eval --probe`).
//!
//! At every evaluation step an agent that can be probed reports, for each live episode, what
//! its search and model said ([`StepProbe`]): the root's search value and the network's value
//! `V(z) = sum_a pi(a|z) Q(z, a)`, the prior, the search's policy and visits, the root's Q
//! values, and the model's one-step prediction of the reward and the next latent against what
//! the env gave. When an episode ends, [`EpisodeLog::summary`] sets the values against the
//! episode's true discounted return `G_t = r_t + gamma G_{t+1}` (0 after a termination; a
//! truncated episode bootstraps from its last step's search value, so its last step's error
//! is 0 by construction) and averages everything over the whole episode and over its last
//! `tail` steps, where a failing episode's failure shows.

use serde_json::{Value, json};

/// What the agent said at one evaluation step of one episode.
#[derive(Clone, Debug, Default)]
pub struct StepProbe {
    /// The search's root value (the network's value for an agent without search).
    pub root_value: f64,
    /// The network's value of the root latent, `sum_a pi(a|z) Q_avg(z, a)`.
    pub net_value: f64,
    /// The policy prior at the root.
    pub prior: Vec<f64>,
    /// The search's policy target at the root (pUCT: visits; Gumbel: the improved policy).
    pub policy: Vec<f64>,
    /// The root's visit counts.
    pub visits: Vec<u32>,
    /// The root's Q values (0 for unvisited actions).
    pub q: Vec<f64>,
    /// The action taken.
    pub action: usize,
    /// The model's reward for the action taken.
    pub reward_pred: f64,
    /// The mean squared difference, per latent dimension, between the model's next latent
    /// and the encoding of the observation the env returned.
    pub latent_err: f64,
}

/// One evaluation episode's steps, filled as it runs.
#[derive(Clone, Debug, Default)]
pub struct EpisodeLog {
    pub steps: Vec<StepProbe>,
    pub rewards: Vec<f64>,
    pub terminated: bool,
    pub final_obs: Vec<f32>,
}

fn entropy(p: &[f64]) -> f64 {
    p.iter().filter(|&&x| x > 0.0).map(|&x| -x * x.ln()).sum()
}

fn argmax(x: &[f64]) -> usize {
    crate::planner::mcts::select::argmax(x)
}

fn mean(x: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = x.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

impl EpisodeLog {
    /// The true discounted return from every step (see the module's note on truncation).
    pub fn returns(&self, gamma: f64) -> Vec<f64> {
        let t = self.rewards.len();
        let mut g = vec![0.0; t];
        let mut next = 0.0;
        for i in (0..t).rev() {
            g[i] = if i + 1 == t && !self.terminated {
                self.steps.get(i).map_or(0.0, |s| s.root_value)
            } else {
                self.rewards[i] + gamma * next
            };
            next = g[i];
        }
        g
    }

    /// The per-step measures averaged over `steps` (indices into the episode).
    fn measures(&self, g: &[f64], idx: &[usize]) -> Value {
        let s = |i: usize| &self.steps[i];
        let f = |k: &dyn Fn(usize) -> f64| {
            let v = mean(idx.iter().map(|&i| k(i)));
            if v.is_finite() { json!(v) } else { Value::Null }
        };
        json!({
            "root_value": f(&|i| s(i).root_value),
            "true_return": f(&|i| g[i]),
            "root_value_err": f(&|i| s(i).root_value - g[i]),
            "root_value_abs_err": f(&|i| (s(i).root_value - g[i]).abs()),
            "net_value_err": f(&|i| s(i).net_value - g[i]),
            "prior_entropy": f(&|i| entropy(&s(i).prior)),
            "policy_entropy": f(&|i| entropy(&s(i).policy)),
            "visit_max_share": f(&|i| {
                let v = &s(i).visits;
                let tot: u32 = v.iter().sum();
                if tot == 0 { f64::NAN } else { *v.iter().max().unwrap_or(&0) as f64 / tot as f64 }
            }),
            "prior_agrees": f(&|i| (argmax(&s(i).prior) == s(i).action) as u8 as f64),
            "q_gap": f(&|i| {
                let mut q = s(i).q.clone();
                q.sort_by(|a, b| b.total_cmp(a));
                if q.len() > 1 { q[0] - q[1] } else { f64::NAN }
            }),
            "reward_abs_err": f(&|i| (s(i).reward_pred - self.rewards[i]).abs()),
            "latent_err": f(&|i| s(i).latent_err),
        })
    }

    /// The episode's record: its return, length, end and final observation, and the measures
    /// over all its steps and over its last `tail`.
    pub fn summary(&self, gamma: f64, tail: usize) -> Value {
        let g = self.returns(gamma);
        let n = self.steps.len().min(self.rewards.len());
        let all: Vec<usize> = (0..n).collect();
        let last: Vec<usize> = (n.saturating_sub(tail)..n).collect();
        json!({
            "return": self.rewards.iter().sum::<f64>(),
            "length": self.rewards.len(),
            "terminated": self.terminated,
            "final_obs": self.final_obs,
            "all": self.measures(&g, &all),
            "tail": self.measures(&g, &last),
        })
    }
}

/// One evaluation's probe record: every episode's summary and their means.
pub fn evaluation_record(step: u64, episodes: &[EpisodeLog], gamma: f64, tail: usize) -> Value {
    let eps: Vec<Value> = episodes.iter().map(|e| e.summary(gamma, tail)).collect();
    let mut means = serde_json::Map::new();
    if let Some(first) = eps.first().and_then(|e| e["all"].as_object()) {
        for key in first.keys() {
            let v = mean(eps.iter().filter_map(|e| e["all"][key].as_f64()));
            means.insert(
                key.clone(),
                if v.is_finite() { json!(v) } else { Value::Null },
            );
        }
    }
    json!({
        "step": step,
        "discount": gamma,
        "tail": tail,
        "terminated": episodes.iter().filter(|e| e.terminated).count(),
        "mean": means,
        "episodes": eps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(v: f64) -> StepProbe {
        StepProbe {
            root_value: v,
            net_value: v,
            prior: vec![0.5, 0.5],
            policy: vec![1.0, 0.0],
            visits: vec![3, 1],
            q: vec![1.0, 0.25],
            action: 0,
            reward_pred: 1.0,
            latent_err: 0.0,
        }
    }

    #[test]
    fn a_terminated_episode_is_valued_by_its_discounted_rewards() {
        let ep = EpisodeLog {
            steps: (0..3).map(|_| step(0.0)).collect(),
            rewards: vec![1.0, 1.0, 1.0],
            terminated: true,
            final_obs: vec![],
        };
        let g = ep.returns(0.5);
        assert_eq!(g, vec![1.75, 1.5, 1.0]);
    }

    #[test]
    fn a_truncated_episode_bootstraps_from_its_last_search_value() {
        let ep = EpisodeLog {
            steps: vec![step(9.0), step(9.0), step(4.0)],
            rewards: vec![1.0, 1.0, 1.0],
            terminated: false,
            final_obs: vec![],
        };
        assert_eq!(
            ep.returns(0.5),
            vec![1.0 + 0.5 * (1.0 + 0.5 * 4.0), 1.0 + 0.5 * 4.0, 4.0]
        );
    }

    #[test]
    fn the_summary_sets_values_against_returns_over_the_tail() {
        let ep = EpisodeLog {
            steps: vec![step(2.0), step(2.0), step(2.0)],
            rewards: vec![1.0, 1.0, 1.0],
            terminated: true,
            final_obs: vec![0.1],
        };
        let s = ep.summary(0.5, 1);
        // The last step's true return is 1, its value 2: an overestimate of 1 right before the end.
        assert_eq!(s["tail"]["root_value_err"], json!(1.0));
        assert!(
            (s["all"]["root_value_err"].as_f64().unwrap() - (2.0 - (1.75 + 1.5 + 1.0) / 3.0)).abs()
                < 1e-12
        );
        assert!((s["all"]["prior_entropy"].as_f64().unwrap() - 2f64.ln()).abs() < 1e-12);
        assert_eq!(s["all"]["visit_max_share"], json!(0.75));
        assert_eq!(s["all"]["q_gap"], json!(0.75));
        assert_eq!(s["length"], json!(3));
        let rec = evaluation_record(7, &[ep.clone(), ep], 0.5, 1);
        assert_eq!(rec["terminated"], json!(2));
        assert_eq!(rec["mean"]["reward_abs_err"], json!(0.0));
    }
}

//! A tabular [`DiscreteLatentModel`]: `S` states, latent = one-hot of the state, transitions,
//! rewards, priors and values read from tables. Exact (no learned part), so a search over it
//! can be compared number for number with mctx given the same tables; it counts its calls.
//! `told bench told-zero` times the tree operations over it.

use std::cell::Cell;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use tch::{Kind, Tensor};

use super::SearchConfig;
use super::search::{Expander, Expansion, SearchOutput, run};
use crate::planner::DiscreteLatentModel;

/// The tables (row-major) and their tensors, in `kind` (kept on the CPU, moved to the
/// latents' device per call).
#[derive(Debug)]
pub struct TableModel {
    pub num_states: usize,
    pub num_actions: usize,
    /// `[S, A]`: the next state of (s, a).
    pub next: Vec<i64>,
    /// `[S, A]`: `R(s, a)`.
    pub reward: Vec<f64>,
    /// `[S, A]`: `pi(.|s)`, rows summing to 1.
    pub prior: Vec<f64>,
    /// `[S]`: `V(s)`.
    pub value: Vec<f64>,
    /// `[S]`: the probability that the episode goes on at s (`None`: always).
    pub continuation: Option<Vec<f64>>,
    kind: Kind,
    next_t: Tensor,
    reward_t: Tensor,
    prior_t: Tensor,
    value_t: Tensor,
    recurrent_calls: Cell<usize>,
    prior_value_calls: Cell<usize>,
    model_time: Cell<Duration>,
}

impl TableModel {
    /// A model from its tables (see the fields for shapes); latents and outputs of `kind`.
    pub fn new(
        num_states: usize,
        num_actions: usize,
        next: Vec<i64>,
        reward: Vec<f64>,
        prior: Vec<f64>,
        value: Vec<f64>,
        kind: Kind,
    ) -> Self {
        let (s, a) = (num_states, num_actions);
        assert!(
            next.len() == s * a && reward.len() == s * a && prior.len() == s * a && value.len() == s,
            "TableModel: table sizes"
        );
        assert!(next.iter().all(|&x| (0..s as i64).contains(&x)), "TableModel: next states out of range");
        TableModel {
            num_states,
            num_actions,
            next_t: Tensor::from_slice(&next),
            reward_t: Tensor::from_slice(&reward).to_kind(kind),
            prior_t: Tensor::from_slice(&prior).to_kind(kind).view([s as i64, a as i64]),
            value_t: Tensor::from_slice(&value).to_kind(kind),
            next,
            reward,
            prior,
            value,
            continuation: None,
            kind,
            recurrent_calls: Cell::new(0),
            prior_value_calls: Cell::new(0),
            model_time: Cell::new(Duration::ZERO),
        }
    }

    /// Random tables from `seed`: uniform next states, rewards and values uniform in [-1, 1],
    /// priors `softmax(N(0, 1.5^2))` per state. Float64.
    pub fn random(num_states: usize, num_actions: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (s, a) = (num_states, num_actions);
        let next = (0..s * a).map(|_| rng.random_range(0..s as i64)).collect();
        let reward = (0..s * a).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut prior = Vec::with_capacity(s * a);
        for _ in 0..s {
            let l: Vec<f64> = (0..a).map(|_| 1.5 * rng.sample::<f64, _>(StandardNormal)).collect();
            prior.extend(super::select::softmax(&l));
        }
        let value = (0..s).map(|_| rng.random_range(-1.0..1.0)).collect();
        TableModel::new(num_states, num_actions, next, reward, prior, value, Kind::Double)
    }

    /// The same model with a continuation probability per state (`[S]`).
    pub fn with_continuation(mut self, continuation: Vec<f64>) -> Self {
        assert_eq!(continuation.len(), self.num_states, "TableModel: one continuation per state");
        self.continuation = Some(continuation);
        self
    }

    /// The same model with rewards and values multiplied by `c`.
    pub fn scaled(&self, c: f64) -> Self {
        let scale = |x: &[f64]| x.iter().map(|v| v * c).collect();
        TableModel::new(
            self.num_states,
            self.num_actions,
            self.next.clone(),
            scale(&self.reward),
            self.prior.clone(),
            scale(&self.value),
            self.kind,
        )
    }

    /// One-hot latents of `states`: `[len, S]`.
    pub fn latents(&self, states: &[i64]) -> Tensor {
        Tensor::from_slice(states).one_hot(self.num_states as i64).to_kind(self.kind)
    }

    /// `(recurrent calls, prior_and_value calls)` so far.
    pub fn calls(&self) -> (usize, usize) {
        (self.recurrent_calls.get(), self.prior_value_calls.get())
    }

    /// Wall time spent inside the model's methods so far.
    pub fn model_time(&self) -> Duration {
        self.model_time.get()
    }

    fn timed<T>(&self, f: impl FnOnce() -> T) -> T {
        let t0 = Instant::now();
        let out = f();
        self.model_time.set(self.model_time.get() + t0.elapsed());
        out
    }
}

impl DiscreteLatentModel for TableModel {
    fn num_actions(&self) -> i64 {
        self.num_actions as i64
    }

    fn recurrent(&self, z: &Tensor, a: &Tensor) -> (Tensor, Tensor) {
        self.recurrent_calls.set(self.recurrent_calls.get() + 1);
        self.timed(|| {
            let d = z.device();
            let edge = z.argmax(1, false) * self.num_actions as i64 + a;
            let next = self.next_t.to_device(d).index_select(0, &edge);
            (self.reward_t.to_device(d).index_select(0, &edge), next.one_hot(self.num_states as i64).to_kind(self.kind))
        })
    }

    fn prior_and_value(&self, z: &Tensor) -> (Tensor, Tensor) {
        self.prior_value_calls.set(self.prior_value_calls.get() + 1);
        self.timed(|| {
            let (d, s) = (z.device(), z.argmax(1, false));
            (self.prior_t.to_device(d).index_select(0, &s), self.value_t.to_device(d).index_select(0, &s))
        })
    }

    fn continuation(&self, z: &Tensor) -> Option<Tensor> {
        let c = self.continuation.as_ref()?;
        let s = z.argmax(1, false).to_device(tch::Device::Cpu);
        Some(Tensor::from_slice(c).to_kind(self.kind).index_select(0, &s).to_device(z.device()))
    }
}

/// The table model without tensors: a node's "latent" is its state id.
struct TableExpander<'a> {
    model: &'a TableModel,
    roots: &'a [usize],
    /// `[B * N]`: the state of every node row.
    states: Vec<usize>,
}

impl Expander for TableExpander<'_> {
    fn roots(&mut self, rows: &[usize]) -> (Vec<f64>, Vec<f64>) {
        let a = self.model.num_actions;
        let mut prior = Vec::with_capacity(rows.len() * a);
        let mut value = Vec::with_capacity(rows.len());
        for (&r, &s) in rows.iter().zip(self.roots) {
            self.states[r] = s;
            prior.extend_from_slice(&self.model.prior[s * a..(s + 1) * a]);
            value.push(self.model.value[s]);
        }
        (prior, value)
    }

    fn expand(&mut self, parents: &[usize], actions: &[usize], children: &[usize]) -> Expansion {
        let (m, a) = (self.model, self.model.num_actions);
        let b = parents.len();
        let (mut reward, mut prior, mut value) = (Vec::with_capacity(b), Vec::with_capacity(b * a), Vec::with_capacity(b));
        let mut continuation = m.continuation.as_ref().map(|_| Vec::with_capacity(b));
        for ((&p, &act), &c) in parents.iter().zip(actions).zip(children) {
            let edge = self.states[p] * a + act;
            let s = m.next[edge] as usize;
            self.states[c] = s;
            reward.push(m.reward[edge]);
            prior.extend_from_slice(&m.prior[s * a..(s + 1) * a]);
            value.push(m.value[s]);
            if let (Some(out), Some(table)) = (continuation.as_mut(), m.continuation.as_ref()) {
                out.push(table[s]);
            }
        }
        Expansion { reward, prior, value, continuation }
    }

    fn into_latents(self) -> Tensor {
        let s: Vec<i64> = self.states.iter().map(|&s| s as i64).collect();
        self.model.latents(&s)
    }
}

/// [`search`] over a table model without tensors (states as ids, the tables read in place):
/// the same search, and the tree operations' own cost (`bench_tree_ops`). `states`: the B
/// roots' states; `gumbel`: fixed Gumbel noise `[B, A]`.
pub fn search_table(
    model: &TableModel,
    states: &[usize],
    cfg: &SearchConfig,
    rng: Option<&mut dyn rand::RngCore>,
    gumbel: Option<&[f64]>,
) -> SearchOutput {
    cfg.validate();
    assert!(states.iter().all(|&s| s < model.num_states), "TableModel: root states out of range");
    let n_len = cfg.num_simulations + 1;
    let ex = TableExpander { model, roots: states, states: vec![0; states.len() * n_len] };
    run(ex, states.len(), model.num_actions, cfg, rng, gumbel.map(<[f64]>::to_vec))
}


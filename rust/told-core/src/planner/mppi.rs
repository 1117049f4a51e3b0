//! TD-MPC2's MPPI planner, batched over several environments ("roots").
//!
//! For each action and each of `E` roots (one latent `z` per environment):
//!
//! 1. `num_pi_trajs` (P) trajectories are rolled out once with the policy prior
//!    (`pi_sample`, then `next`, for H steps);
//! 2. the mean starts from the previous call's final mean shifted by one step (the last step
//!    0), or from 0 at an episode's first step; the std starts at `max_std`;
//! 3. `iterations` times: the other `num_samples - P` action sequences are drawn from
//!    `N(mean, std^2)` clamped to [-1, 1]; every trajectory is valued
//!    `sum_{t<H} discount^t R(z_t, a_t) (+ discount^H Q_avg(z_H, pi_sample(z_H)) with
//!    terminal_q)`, NaN values count as 0; the `num_elites` best get weights
//!    `exp(temperature (v - max v))`, normalised, and mean and std become the weighted
//!    moments of the elites, std clamped to `[min_std, max_std]`;
//! 4. the action is the first step of one elite drawn with probability equal to its weight
//!    (also in eval mode, as TD-MPC2 does; [`MppiConfig::eval_mean`] takes the weighted mean
//!    instead), plus `std[0] * N(0, 1)` noise when not in eval mode, clamped to [-1, 1].
//!
//! Batching: every model call of an iteration takes all `E * num_samples` trajectories of
//! all roots at once, so a plan makes `iterations * (2H + 2)` model calls plus `2H - 1` for
//! the policy rollouts, independently of E (see [`Mppi::plan`] for the exact count). On the
//! CPU the valuation goes through those calls in chunks of [`CPU_CHUNK_ROWS`] rows instead
//! (cache-sized; one chunk's whole horizon before the next), so each call of an iteration is
//! made once per chunk.
//! Tensors stay on the device of `z`; randomness comes from libtorch's generator, so
//! `tch::manual_seed` makes plans reproducible.
//!
//! Layouts: `[H, E, n, A]` inside (a horizon step is a contiguous `[E * n, A]` block that
//! goes to the model without a copy); the warm-start state is exposed as `[E, H, A]`.

use tch::{Kind, Tensor};

use super::LatentModel;
use crate::draws;

/// MPPI's hyper-parameters (TD-MPC2's names; see [`crate::config::Config`] for each key's meaning). A run's come from
/// [`crate::config::Resolved::mppi`].
#[derive(Clone, Debug, PartialEq)]
pub struct MppiConfig {
    /// Planning horizon H (at least 1).
    pub horizon: i64,
    /// Refinement iterations (at least 1).
    pub iterations: i64,
    /// Trajectories per root and iteration, the policy rollouts included.
    pub num_samples: i64,
    /// Elites per root the moments are fitted to (1..=num_samples).
    pub num_elites: i64,
    /// Policy-prior trajectories per root (0..num_samples).
    pub num_pi_trajs: i64,
    /// Lower clamp of the sampling std.
    pub min_std: f64,
    /// Upper clamp and initial value of the sampling std.
    pub max_std: f64,
    /// Elite weights are `exp(temperature * (v - max v))`.
    pub temperature: f64,
    /// gamma, per horizon step.
    pub discount: f64,
    /// Include `discount^H Q_avg(z_H, pi(z_H))` in a trajectory's value (the ablation switch).
    pub terminal_q: bool,
    /// The action dimension A.
    pub action_dim: i64,
    /// In eval mode, return the first step of the final weighted mean rather than of an elite
    /// drawn by weight (TD-MPC2 draws; this is not in TD-MPC2, and off by default).
    pub eval_mean: bool,
    /// With a termination head: weight later rewards and the terminal value by the product of
    /// the continuation probabilities (false, the default: TD-MPC2's rule, a trajectory ends at
    /// the first latent with P(terminated) > 0.5).
    pub soft_termination: bool,
    /// On the CPU, trajectories are valued in chunks of at most this many rows, each chunk
    /// through the whole horizon before the next (0: all rows at once). See [`CPU_CHUNK_ROWS`].
    /// Not used on other devices, where one large batch is fastest.
    pub chunk_rows: i64,
}

/// The CPU chunk of [`MppiConfig::chunk_rows`]. A chunk's activations (128 rows x 256 features,
/// 128 KiB a tensor) stay in a core's cache through all the model calls of a horizon; valued
/// all at once, the rows of 10 roots x 128 samples do not. Measured on one thread of this
/// 2-core machine (cpu preset, `cargo run --release -p told-core --example plan_parts`): a
/// model call costs about the same at 64 rows as at 128 and 1.2-1.9x more per row at 256-1280.
pub const CPU_CHUNK_ROWS: i64 = 128;

/// The moments an iteration fits, and the elites and weights they came from.
struct Fit {
    /// `[H, E, A]`.
    mean: Tensor,
    /// `[H, E, A]`.
    std: Tensor,
    /// `[H, E, K, A]`.
    elites: Tensor,
    /// `[E, K]`, each row summing to 1.
    score: Tensor,
}

/// The planner and its warm-start state (the previous call's final mean).
#[derive(Debug)]
pub struct Mppi {
    cfg: MppiConfig,
    /// `[E, H, A]`: the final mean of the last plan, per root.
    prev_mean: Option<Tensor>,
}

impl Mppi {
    /// Panics on settings no plan can run with (the checks of [`crate::config::Config::validate`]).
    pub fn new(cfg: MppiConfig) -> Self {
        let c = &cfg;
        assert!(
            c.horizon >= 1 && c.iterations >= 1 && c.action_dim >= 1,
            "MPPI: horizon, iterations and action_dim must be at least 1: {c:?}"
        );
        assert!(c.num_pi_trajs >= 0 && c.num_pi_trajs < c.num_samples, "MPPI: num_pi_trajs must be in [0, num_samples): {c:?}");
        assert!(c.num_elites >= 1 && c.num_elites <= c.num_samples, "MPPI: num_elites must be in [1, num_samples]: {c:?}");
        assert!(c.min_std > 0.0 && c.min_std <= c.max_std, "MPPI: need 0 < min_std <= max_std: {c:?}");
        Mppi { cfg, prev_mean: None }
    }

    pub fn config(&self) -> &MppiConfig {
        &self.cfg
    }

    /// Plans one action for each of E roots.
    ///
    /// `z`: `[E, latent]`; `t0[e]`: root e is at its episode's first step (its mean starts at
    /// 0, not from the warm start); `eval`: no exploration noise. Returns `[E, A]` actions in
    /// [-1, 1], of `z`'s kind, on `z`'s device.
    ///
    /// Model calls per plan, each over a whole batch (on the CPU, the valuation's calls once
    /// per chunk of [`MppiConfig::chunk_rows`] rows) (P = num_pi_trajs, N = num_samples,
    /// I = iterations): with P > 0, the policy rollouts make H `pi_sample` and H - 1 `next`
    /// calls of `E * P` rows; each iteration makes H `reward` and H `next` calls plus one
    /// `pi_sample` and one `q_avg` of `E * N` rows (H - 1 `next` and no `pi_sample`/`q_avg`
    /// without terminal_q). Besides the model, each iteration runs about 30 + H small tensor
    /// ops (sampling, the discounted sum, top-k, weights, moments; H views) and a plan about
    /// 35 more (set-up, warm start, the final draw), whatever E.
    ///
    /// A warm start kept for a different number of roots is usable only when every root is
    /// at t0 (panics otherwise).
    pub fn plan(&mut self, model: &dyn LatentModel, z: &Tensor, t0: &[bool], eval: bool) -> Tensor {
        let c = &self.cfg;
        let (e, h, a, n) = (z.size()[0], c.horizon, c.action_dim, c.num_samples);
        assert_eq!(z.dim(), 2, "MPPI: z must be [E, latent], got {:?}", z.size());
        assert_eq!(t0.len() as i64, e, "MPPI: one t0 flag per root");
        let opts = (z.kind(), z.device());
        tch::no_grad(|| {
            let pi_actions = self.pi_trajectories(model, z);
            // Initial moments: [H, E, A].
            let mut fit = Fit {
                mean: self.initial_mean(e, t0, opts).permute([1, 0, 2]).contiguous(),
                std: Tensor::full([h, e, a], self.cfg.max_std, opts),
                elites: Tensor::new(),
                score: Tensor::new(),
            };
            let zs = z.repeat_interleave_self_int(n, 0, None); // [E*N, latent], root-major
            let disc: Vec<f64> = (0..h).map(|t| self.cfg.discount.powi(t as i32)).collect();
            let disc = Tensor::from_slice(&disc).to_kind(z.kind()).to_device(z.device()); // [H]
            for _ in 0..self.cfg.iterations {
                fit = self.iterate(model, &zs, pi_actions.as_ref(), &disc, &fit, e);
            }
            let action = self.choose(&fit, eval, e);
            self.prev_mean = Some(fit.mean.permute([1, 0, 2]).contiguous());
            action
        })
    }

    /// The policy prior's trajectories from every root, once per plan: `[H, E, P, A]`.
    fn pi_trajectories(&self, model: &dyn LatentModel, z: &Tensor) -> Option<Tensor> {
        let c = &self.cfg;
        let (e, h, a, p) = (z.size()[0], c.horizon, c.action_dim, c.num_pi_trajs);
        (p > 0).then(|| {
            let mut zp = z.repeat_interleave_self_int(p, 0, None);
            let mut steps = Vec::with_capacity(h as usize);
            for t in 0..h {
                let at = model.pi_sample(&zp);
                if t + 1 < h {
                    zp = model.next(&zp, &at);
                }
                steps.push(at.view([e, p, a]));
            }
            let pa = Tensor::stack(&steps, 0);
            draws::note("mppi.pi_actions", &pa);
            pa
        })
    }

    /// One MPPI iteration: sample `N - P` trajectories around the moments, value them with the
    /// policy's, keep the K elites and refit the moments to them by their weights
    /// `softmax(temperature (v - max v))`.
    /// `disc`: `[discount^t]_{t<H}`.
    fn iterate(&self, model: &dyn LatentModel, zs: &Tensor, pi_actions: Option<&Tensor>, disc: &Tensor, fit: &Fit, e: i64) -> Fit {
        let c = &self.cfg;
        let (h, a, n, p, k) = (c.horizon, c.action_dim, c.num_samples, c.num_pi_trajs, c.num_elites);
        let opts = (zs.kind(), zs.device());
        let noise = draws::randn("mppi.noise", &[h, e, n - p, a], opts);
        let sampled = fit.mean.unsqueeze(2).addcmul(&fit.std.unsqueeze(2), &noise).clamp(-1.0, 1.0);
        let actions = match pi_actions {
            Some(pa) => Tensor::cat(&[pa, &sampled], 2),
            None => sampled,
        }
        .reshape([h, e * n, a]);
        let value = self.value(model, zs, &actions, disc, c.discount.powi(h as i32)).view([e, n]).nan_to_num(0.0, None, None);
        let (top, idx) = value.topk(k, 1, true, true); // [E, K], best first
        draws::note("mppi.value", &value);
        draws::note("mppi.elite_idx", &idx);
        let elites = actions.view([h, e, n, a]).gather(2, &idx.view([1, e, k, 1]).expand([h, e, k, a], false), false); // [H, E, K, A]
        // exp(temperature (v - max v)), normalised (the shift keeps it finite for huge v).
        let score = ((&top - top.narrow(1, 0, 1)) * c.temperature).softmax(1, top.kind());
        let w = score.view([1, e, k, 1]);
        let mean = (&w * &elites).sum_dim_intlist(2, false, elites.kind());
        let std = (&w * (&elites - mean.unsqueeze(2)).square()).sum_dim_intlist(2, false, elites.kind()).sqrt().clamp(c.min_std, c.max_std);
        draws::note("mppi.score", &score);
        draws::note("mppi.mean", &mean);
        draws::note("mppi.std", &std);
        Fit { mean, std, elites, score }
    }

    /// The first action of the plan `[E, A]`: an elite's, drawn by its weight (or, in eval
    /// mode with `eval_mean`, the mean's), plus `std * noise` while collecting.
    fn choose(&self, fit: &Fit, eval: bool, e: i64) -> Tensor {
        let (a, k) = (self.cfg.action_dim, self.cfg.num_elites);
        let opts = (fit.mean.kind(), fit.mean.device());
        let first = if eval && self.cfg.eval_mean {
            fit.mean.get(0)
        } else {
            // An elite drawn with probability equal to its weight, by the Gumbel-max trick as
            // TD-MPC2's `gumbel_softmax_sample` does: argmax(log w - log E), E ~ Exp(1).
            let g = draws::exponential("mppi.gumbel", &[e, k], opts);
            let pick = (fit.score.log() - g.log()).argmax(1, false).view([e, 1, 1]).expand([e, 1, a], false);
            fit.elites.get(0).gather(1, &pick, false).squeeze_dim(1)
        };
        let action = if eval { first } else { first + fit.std.get(0) * draws::randn("mppi.action_noise", &[e, a], opts) };
        action.clamp(-1.0, 1.0)
    }

    /// Values `[E*N]` of the trajectories `actions` (`[H, E*N, A]`) from the latents `zs`
    /// (`[E*N, latent]`); `disc` is `[discount^t]_{t<H}`, `disc_h` is `discount^H`.
    ///
    /// On the CPU the rollouts go in chunks of [`MppiConfig::chunk_rows`] rows; the terminal
    /// `pi_sample` and `q_avg` then take every row at once, so a plan draws the same policy
    /// noise and the same two Q heads per iteration as TD-MPC2's `_estimate_value` (one call
    /// over all samples), chunked or not.
    fn value(&self, model: &dyn LatentModel, zs: &Tensor, actions: &Tensor, disc: &Tensor, disc_h: f64) -> Tensor {
        let rows = zs.size()[0];
        let chunk = self.cfg.chunk_rows;
        let (g, z_h, alive) = if chunk <= 0 || chunk >= rows || zs.device() != tch::Device::Cpu {
            self.rollout(model, zs, actions, disc)
        } else {
            let parts: Vec<(Tensor, Tensor, Option<Tensor>)> = (0..rows)
                .step_by(chunk as usize)
                .map(|start| {
                    let len = chunk.min(rows - start);
                    self.rollout(model, &zs.narrow(0, start, len), &actions.narrow(1, start, len), disc)
                })
                .collect();
            let cat = |f: &dyn Fn(&(Tensor, Tensor, Option<Tensor>)) -> Tensor| Tensor::cat(&parts.iter().map(f).collect::<Vec<_>>(), 0);
            let alive = parts[0].2.is_some().then(|| cat(&|p| p.2.as_ref().expect("every chunk has one").shallow_clone()));
            (cat(&|p| p.0.shallow_clone()), cat(&|p| p.1.shallow_clone()), alive)
        };
        if !self.cfg.terminal_q {
            return g;
        }
        let mut q = model.q_avg(&z_h, &model.pi_sample(&z_h));
        if let Some(w) = &alive {
            q *= w;
        }
        g + q.view([-1]) * disc_h
    }

    /// Rolls `zs` (`[R, latent]`) through `actions` (`[H, R, A]`): the discounted reward sum
    /// `[R]`, the last latent `[R, latent]` (z_H with terminal_q, else z_{H-1}, unused) and,
    /// with a termination head, whether the episode still goes on at it `[R, 1]`.
    ///
    /// Termination as TD-MPC2 does it (`_estimate_value`, `episodic`): a transition into a
    /// latent with P(terminated) > 0.5 ends the trajectory, so the rewards after it and the
    /// terminal value count 0. With [`MppiConfig::soft_termination`] they are weighted by the
    /// product of the continuation probabilities instead (not in TD-MPC2).
    fn rollout(&self, model: &dyn LatentModel, zs: &Tensor, actions: &Tensor, disc: &Tensor) -> (Tensor, Tensor, Option<Tensor>) {
        let h = self.cfg.horizon;
        let mut z = zs.shallow_clone();
        let mut rewards = Vec::with_capacity(h as usize);
        let mut alive: Option<Tensor> = None;
        for t in 0..h {
            let at = actions.get(t);
            let r = model.reward(&z, &at);
            rewards.push(match &alive {
                Some(w) => r * w,
                None => r,
            });
            if t + 1 < h || self.cfg.terminal_q {
                z = model.next(&z, &at);
                if let Some(c) = model.continuation(&z) {
                    // Hard: goes on unless P(terminated) = 1 - c > 0.5.
                    let c = if self.cfg.soft_termination { c } else { (&c * -1.0 + 1.0).le(0.5).to_kind(c.kind()) };
                    alive = Some(match alive {
                        Some(w) => w * c,
                        None => c,
                    });
                }
            }
        }
        (Tensor::cat(&rewards, 1).matmul(disc), z, alive)
    }

    /// The starting mean `[E, H, A]`: per root, the previous final mean shifted by one step
    /// (last step 0), or 0 at t0 or without a previous plan.
    fn initial_mean(&self, e: i64, t0: &[bool], opts: (Kind, tch::Device)) -> Tensor {
        let (h, a) = (self.cfg.horizon, self.cfg.action_dim);
        let zeros = Tensor::zeros([e, h, a], opts);
        let prev = match &self.prev_mean {
            Some(prev) if !t0.iter().all(|&b| b) => prev,
            _ => return zeros,
        };
        assert_eq!(
            prev.size(),
            [e, h, a],
            "MPPI: the warm start is for {:?} roots/steps/actions, this plan has E = {e} and not every root at t0",
            prev.size()
        );
        let prev = prev.to_device(opts.1).to_kind(opts.0);
        let shifted = Tensor::cat(&[prev.narrow(1, 1, h - 1), Tensor::zeros([e, 1, a], opts)], 1);
        if t0.iter().any(|&b| b) {
            let fresh = Tensor::from_slice(t0).to_device(opts.1).view([e, 1, 1]);
            zeros.where_self(&fresh, &shifted)
        } else {
            shifted
        }
    }

    /// Forgets the warm start (the next plan starts from a zero mean).
    pub fn reset(&mut self) {
        self.prev_mean = None;
    }

    /// The warm-start state for checkpoints: a copy of the last plan's final mean `[E, H, A]`.
    pub fn state(&self) -> Option<Tensor> {
        self.prev_mean.as_ref().map(|m| m.copy())
    }

    /// Restores [`state`](Self::state) (any device; moved to `z`'s at the next plan).
    /// Panics unless `s` is `[E, H, A]` for this planner's H and A.
    pub fn set_state(&mut self, s: Option<Tensor>) {
        if let Some(s) = &s {
            let size = s.size();
            assert!(
                size.len() == 3 && size[1] == self.cfg.horizon && size[2] == self.cfg.action_dim,
                "MPPI: a warm start must be [E, {}, {}], got {size:?}",
                self.cfg.horizon,
                self.cfg.action_dim
            );
        }
        self.prev_mean = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use tch::Device;

    /// How the toy models' `pi_sample` acts.
    #[derive(Clone, Copy)]
    enum Prior {
        /// Uniform in [-1, 1]^A: no help to the search.
        Uniform,
        /// The toy's exact optimum (Quad only).
        Optimal,
    }

    /// Latent = state x in R^2, x' = x + a, R(x, a) = -|x + a - target|^2, Q = 0.
    /// The best first action from x is clamp(target - x, -1, 1) (reach the target at once,
    /// then stay: every reward 0; the reward is separable per coordinate).
    struct Quad {
        target: [f64; 2],
        prior: Prior,
        calls: RefCell<Vec<(&'static str, i64)>>,
    }

    impl Quad {
        fn new(target: [f64; 2], prior: Prior) -> Self {
            Quad {
                target,
                prior,
                calls: RefCell::new(Vec::new()),
            }
        }
        fn log(&self, name: &'static str, z: &Tensor) {
            self.calls.borrow_mut().push((name, z.size()[0]));
        }
        fn target(&self, z: &Tensor) -> Tensor {
            Tensor::from_slice(&self.target).to_kind(z.kind()).to_device(z.device()).view([1, 2])
        }
        /// The return of `actions` from `x0` (what the planner maximises, with Q = 0).
        fn ret(&self, x0: [f64; 2], actions: &[[f64; 2]], discount: f64) -> f64 {
            let mut x = x0;
            let mut g = 0.0;
            for (t, a) in actions.iter().enumerate() {
                x = [x[0] + a[0], x[1] + a[1]];
                g -= discount.powi(t as i32) * ((x[0] - self.target[0]).powi(2) + (x[1] - self.target[1]).powi(2));
            }
            g
        }
        fn optimum(&self, x0: [f64; 2]) -> [f64; 2] {
            [(self.target[0] - x0[0]).clamp(-1.0, 1.0), (self.target[1] - x0[1]).clamp(-1.0, 1.0)]
        }
    }

    impl LatentModel for Quad {
        fn next(&self, z: &Tensor, a: &Tensor) -> Tensor {
            self.log("next", z);
            z + a
        }
        fn reward(&self, z: &Tensor, a: &Tensor) -> Tensor {
            self.log("reward", z);
            -(z + a - self.target(z)).square().sum_dim_intlist(1, true, z.kind())
        }
        fn pi_sample(&self, z: &Tensor) -> Tensor {
            self.log("pi_sample", z);
            match self.prior {
                Prior::Uniform => Tensor::rand([z.size()[0], 2], (z.kind(), z.device())) * 2.0 - 1.0,
                Prior::Optimal => (self.target(z) - z).clamp(-1.0, 1.0),
            }
        }
        fn q_avg(&self, z: &Tensor, _a: &Tensor) -> Tensor {
            self.log("q_avg", z);
            Tensor::zeros([z.size()[0], 1], (z.kind(), z.device()))
        }
    }

    /// TD-MPC2's default MPPI settings for a 2-d action.
    fn tdmpc2(horizon: i64) -> MppiConfig {
        MppiConfig {
            horizon,
            iterations: 6,
            num_samples: 512,
            num_elites: 64,
            num_pi_trajs: 24,
            min_std: 0.05,
            max_std: 2.0,
            temperature: 0.5,
            discount: 0.99,
            terminal_q: true,
            action_dim: 2,
            eval_mean: false,
            soft_termination: false,
            chunk_rows: 0,
        }
    }

    fn states(xs: &[[f64; 2]]) -> Tensor {
        let flat: Vec<f32> = xs.iter().flatten().map(|&v| v as f32).collect();
        Tensor::from_slice(&flat).view([xs.len() as i64, 2])
    }

    fn rows(t: &Tensor) -> Vec<Vec<f64>> {
        let t = t.to_kind(Kind::Double).to_device(Device::Cpu);
        (0..t.size()[0]).map(|i| Vec::<f64>::try_from(t.get(i).flatten(0, -1)).unwrap()).collect()
    }

    /// Latent = x in R^2, x' = x + a, R(x, a) = -rw |a - a_r|^2 (prefers the action a_r),
    /// Q(x, .) = -qw |x - a_q|^2 (from x = 0 and H = 1, prefers the action a_q), pi = 0.
    /// With rw = qw = 0 every trajectory has value 0.
    struct Split {
        a_r: [f64; 2],
        a_q: [f64; 2],
        rw: f64,
        qw: f64,
    }

    fn row(v: [f64; 2], z: &Tensor) -> Tensor {
        Tensor::from_slice(&v).to_kind(z.kind()).to_device(z.device()).view([1, 2])
    }

    impl LatentModel for Split {
        fn next(&self, z: &Tensor, a: &Tensor) -> Tensor {
            z + a
        }
        fn reward(&self, z: &Tensor, a: &Tensor) -> Tensor {
            (a - row(self.a_r, z)).square().sum_dim_intlist(1, true, z.kind()) * -self.rw
        }
        fn pi_sample(&self, z: &Tensor) -> Tensor {
            z.zeros_like()
        }
        fn q_avg(&self, z: &Tensor, _a: &Tensor) -> Tensor {
            (z - row(self.a_q, z)).square().sum_dim_intlist(1, true, z.kind()) * -self.qw
        }
    }

    /// Rewards are NaN where a[0] < 0 and at most -1 elsewhere: with NaN counted as 0 the
    /// planner prefers a[0] < 0.
    struct NanReward;

    impl LatentModel for NanReward {
        fn next(&self, z: &Tensor, a: &Tensor) -> Tensor {
            z + a
        }
        fn reward(&self, z: &Tensor, a: &Tensor) -> Tensor {
            let a0 = a.narrow(1, 0, 1);
            let finite = -(a0.ones_like() - &a0).square() - 1.0;
            finite.where_self(&a0.ge(0.0), &a0.full_like(f64::NAN)).to_kind(z.kind())
        }
        fn pi_sample(&self, z: &Tensor) -> Tensor {
            z.zeros_like()
        }
        fn q_avg(&self, z: &Tensor, _a: &Tensor) -> Tensor {
            Tensor::zeros([z.size()[0], 1], (z.kind(), z.device()))
        }
    }

    /// Reward 1 + 0.1 a[0] per step (more speed in x pays a little), x' = x + a, Q = 0; with
    /// `cliff`, the episode ends once x[0] passes 0.5 (continuation sigmoid(40 (0.5 - x[0]))).
    struct Cliff {
        cliff: bool,
    }

    impl LatentModel for Cliff {
        fn next(&self, z: &Tensor, a: &Tensor) -> Tensor {
            z + a
        }
        fn reward(&self, _z: &Tensor, a: &Tensor) -> Tensor {
            a.narrow(1, 0, 1) * 0.1 + 1.0
        }
        fn pi_sample(&self, z: &Tensor) -> Tensor {
            z.zeros_like()
        }
        fn q_avg(&self, z: &Tensor, _a: &Tensor) -> Tensor {
            Tensor::zeros([z.size()[0], 1], (z.kind(), z.device()))
        }
        fn continuation(&self, z: &Tensor) -> Option<Tensor> {
            self.cliff.then(|| ((z.narrow(1, 0, 1) * -1.0 + 0.5) * 40.0).sigmoid())
        }
    }

    #[test]
    fn a_predicted_termination_stops_the_rewards_that_follow_it() {
        let cfg = MppiConfig { horizon: 3, eval_mean: true, ..tdmpc2(3) };
        let first_x = |cliff: bool| {
            tch::manual_seed(4);
            let mut mppi = Mppi::new(cfg.clone());
            let a = mppi.plan(&Cliff { cliff }, &states(&[[0.0, 0.0]]), &[true], true);
            rows(&a)[0][0]
        };
        // Without termination the reward's small preference wins: full speed.
        let free = first_x(false);
        assert!(free > 0.8, "no cliff: first action {free}");
        // With it, three steps of reward ~1 beat one step of 1.1: x must stay below 0.5 over the
        // horizon, so the first step is small.
        let careful = first_x(true);
        assert!(careful < 0.5, "cliff: first action {careful} would end the episode");
    }

    fn dist(a: &[f64], b: [f64; 2]) -> f64 {
        (a[0] - b[0]).abs().max((a[1] - b[1]).abs())
    }

    /// Starting states: two with the target in reach, two where the optimum is on the bounds.
    const STARTS: [[f64; 2]; 4] = [[0.0, 0.0], [0.5, -0.3], [-2.0, 1.5], [1.0, 1.0]];
    const TARGET: [f64; 2] = [0.3, -0.6];

    /// The toy's optimal return over the horizon: full speed (clamped) towards the target.
    fn best_return(toy: &Quad, x0: [f64; 2], h: usize, discount: f64) -> f64 {
        let mut x = x0;
        let mut acts = Vec::new();
        for _ in 0..h {
            let a = toy.optimum(x);
            x = [x[0] + a[0], x[1] + a[1]];
            acts.push(a);
        }
        toy.ret(x0, &acts, discount)
    }

    #[test]
    fn finds_the_toy_optimum_and_beats_random_actions() {
        // Tolerances. With temperature 0.5 and value gaps of ~1e-2 among elites the weights are
        // nearly uniform, so the drawn elite lies about one final std (>= min_std 0.05, in
        // practice 0.05-0.1) from the mean: 0.25 per coordinate is ~3 such stds (worst seen
        // over 200 plans: 0.17). A uniform random action passes it for both coordinates with
        // probability <= 1/16 per state. The weighted mean is within 0.1 (worst seen: 0.064).
        // The plan (final mean, all H steps) is within 0.05 of the optimal return and better
        // than the best of 256 uniform random action sequences (worst margin seen: 0.04).
        let toy = Quad::new(TARGET, Prior::Uniform);
        let h = 3;
        for seed in 0..10 {
            for x0 in STARTS {
                let opt = toy.optimum(x0);
                tch::manual_seed(seed);
                let mut m = Mppi::new(tdmpc2(h));
                let act = rows(&m.plan(&toy, &states(&[x0]), &[true], true));
                assert!(dist(&act[0], opt) < 0.25, "seed {seed}, x0 {x0:?}: action {:?}, optimum {opt:?}", act[0]);

                let plan = rows(&m.state().unwrap())[0].clone();
                let plan: Vec<[f64; 2]> = plan.chunks(2).map(|c| [c[0], c[1]]).collect();
                let v = toy.ret(x0, &plan, 0.99);
                let v_star = best_return(&toy, x0, h as usize, 0.99);
                assert!(v > v_star - 0.05, "seed {seed}, x0 {x0:?}: plan value {v}, optimum {v_star}");
                let r = Vec::<f64>::try_from((Tensor::rand([256 * 6], (Kind::Double, Device::Cpu)) * 2.0 - 1.0).view([-1])).unwrap();
                let best_random = r.chunks(6).map(|c| toy.ret(x0, &[[c[0], c[1]], [c[2], c[3]], [c[4], c[5]]], 0.99)).fold(f64::NEG_INFINITY, f64::max);
                assert!(v > best_random, "seed {seed}, x0 {x0:?}: plan value {v}, best random {best_random}");

                let mut cfg = tdmpc2(h);
                cfg.eval_mean = true;
                let mut m = Mppi::new(cfg);
                let act = m.plan(&toy, &states(&[x0]), &[true], true);
                let mean0 = m.state().unwrap().select(1, 0);
                assert_eq!(
                    Vec::<f32>::try_from(act.view([-1])).unwrap(),
                    Vec::<f32>::try_from(mean0.view([-1])).unwrap(),
                    "eval_mean returns the mean's first step"
                );
                assert!(dist(&rows(&act)[0], opt) < 0.1, "seed {seed}, x0 {x0:?}: mean action {:?}, optimum {opt:?}", rows(&act)[0]);
            }
        }
    }

    #[test]
    fn terminal_q_switch_decides_between_reward_and_q() {
        let (a_r, a_q) = ([0.5, 0.5], [-0.5, -0.5]);
        let model = Split { a_r, a_q, rw: 1.0, qw: 100.0 };
        // With terminal Q the optimum is (a_r + 100 gamma a_q) / (1 + 100 gamma) ~ -0.49.
        let q_opt = [(0.5 - 99.0 * 0.5) / 100.0; 2];
        for seed in 0..5 {
            for (terminal_q, want, other) in [(false, a_r, a_q), (true, q_opt, a_r)] {
                tch::manual_seed(seed);
                let mut cfg = tdmpc2(1);
                cfg.terminal_q = terminal_q;
                let act = rows(&Mppi::new(cfg).plan(&model, &states(&[[0.0, 0.0]]), &[true], true));
                assert!(
                    dist(&act[0], want) < 0.15 && dist(&act[0], other) > 0.75,
                    "terminal_q {terminal_q}, seed {seed}: {:?}, want {want:?}",
                    act[0]
                );
            }
        }
    }

    #[test]
    fn batches_roots_without_mixing_and_counts_model_calls() {
        let toy = Quad::new(TARGET, Prior::Uniform);
        // Optima (0.3, -0.6), (-1, 1) and (1, -1): pairwise at least 0.7 apart per coordinate.
        let xs = [[0.0, 0.0], [2.0, -2.0], [-1.5, 0.5]];
        let (e, n, p, h, iters) = (3i64, 512i64, 24i64, 3i64, 6i64);
        for seed in 0..5 {
            tch::manual_seed(seed);
            toy.calls.borrow_mut().clear();
            let act = rows(&Mppi::new(tdmpc2(h)).plan(&toy, &states(&xs), &[true; 3], true));
            for (i, x0) in xs.iter().enumerate() {
                assert!(dist(&act[i], toy.optimum(*x0)) < 0.25, "seed {seed}, root {i}: {:?}, optimum {:?}", act[i], toy.optimum(*x0));
            }
        }
        // The exact call sequence of the last plan: rollouts of E*P rows, then per iteration
        // H (reward, next) pairs and the terminal (pi_sample, q_avg), all of E*N rows.
        let mut want = Vec::new();
        for t in 0..h {
            want.push(("pi_sample", e * p));
            if t + 1 < h {
                want.push(("next", e * p));
            }
        }
        for _ in 0..iters {
            for _ in 0..h {
                want.extend([("reward", e * n), ("next", e * n)]);
            }
            want.extend([("pi_sample", e * n), ("q_avg", e * n)]);
        }
        assert_eq!(*toy.calls.borrow(), want);
        assert_eq!(want.len() as i64, (2 * h - 1) + iters * (2 * h + 2));

        // Without terminal Q and without policy rollouts: H rewards and H - 1 nexts per iteration.
        let mut cfg = tdmpc2(h);
        cfg.terminal_q = false;
        cfg.num_pi_trajs = 0;
        toy.calls.borrow_mut().clear();
        let _ = Mppi::new(cfg).plan(&toy, &states(&xs), &[true; 3], false);
        let calls = toy.calls.borrow();
        assert_eq!(calls.len() as i64, iters * (2 * h - 1));
        assert!(calls.iter().all(|&(name, rows)| rows == e * n && (name == "reward" || name == "next")), "{calls:?}");
    }

    #[test]
    fn chunked_valuation_equals_valuing_all_rows_at_once() {
        // Own process: libtorch's generator is global, and the other tests draw from it.
        crate::test_util::in_own_process("planner::mppi::tests::chunked_valuation_equals_valuing_all_rows_at_once", || {
            // A deterministic prior, so the only randomness is the sampling noise, drawn before
            // the valuation: the same seed gives the same samples, chunked or not.
            let toy = Quad::new(TARGET, Prior::Optimal);
            let xs = [[0.0, 0.0], [2.0, -2.0], [-1.5, 0.5]];
            let (e, n, h) = (3i64, 512i64, 3i64);
            let plan = |chunk_rows: i64| {
                toy.calls.borrow_mut().clear();
                tch::manual_seed(7);
                let cfg = MppiConfig { chunk_rows, ..tdmpc2(h) };
                let mut mppi = Mppi::new(cfg);
                let a = rows(&mppi.plan(&toy, &states(&xs), &[true; 3], false));
                (a, mppi.state().map(|m| rows(&m.view([-1, 2]))), toy.calls.borrow().clone())
            };
            let (a_all, mean_all, calls_all) = plan(0);
            // 1536 rows in chunks of 100: 15 full chunks and one of 36.
            let (a_chunked, mean_chunked, calls_chunked) = plan(100);
            assert_eq!(a_all, a_chunked);
            assert_eq!(mean_all, mean_chunked);
            let reward_rows: Vec<i64> = calls_chunked.iter().filter(|(name, _)| *name == "reward").map(|&(_, r)| r).collect();
            assert_eq!(reward_rows.len() as i64, 6 * 16 * h, "6 iterations x 16 chunks x H reward calls");
            assert!(reward_rows.iter().all(|&r| r == 100 || r == 36), "{reward_rows:?}");
            assert!(calls_all.iter().filter(|(name, _)| *name == "reward").all(|&(_, r)| r == e * n));
        });
    }

    #[test]
    fn warm_start_shifts_the_previous_mean_or_starts_at_zero() {
        // Every value is 0 and the std is pinned to 0.01, so a plan's final mean stays within
        // ~0.01 of its initial mean (the elites' average of N(mean, 0.01^2) samples).
        let flat = Split {
            a_r: [0.0; 2],
            a_q: [0.0; 2],
            rw: 0.0,
            qw: 0.0,
        };
        let mut cfg = tdmpc2(3);
        (cfg.min_std, cfg.max_std, cfg.num_pi_trajs) = (0.01, 0.01, 0);
        let (e, h, a) = (3i64, 3i64, 2i64);
        let close = |x: &Tensor, y: &Tensor| {
            let d = (x - y).abs().max().double_value(&[]);
            assert!(d < 0.02, "off by {d}:\n{x}\n{y}");
        };
        let shift = |m: &Tensor| Tensor::cat(&[m.narrow(1, 1, h - 1), Tensor::zeros([e, 1, a], (Kind::Float, Device::Cpu))], 1);
        tch::manual_seed(0);
        let mut mppi = Mppi::new(cfg);
        let z = states(&[[0.0, 0.0]; 3]);
        // Distinct values per (root, step, dim), within +-0.6 (clear of the clamp).
        let prev = (Tensor::arange(e * h * a, (Kind::Float, Device::Cpu)).view([e, h, a]) * 0.07 - 0.6).to_kind(Kind::Float);
        mppi.set_state(Some(prev.copy()));
        let _ = mppi.plan(&flat, &z, &[false, true, false], true);
        let s1 = mppi.state().unwrap();
        let want = shift(&prev);
        let _ = want.get(1).fill_(0.0); // root 1 is at t0
        close(&s1, &want);
        assert!((&s1 - &prev).abs().max().double_value(&[]) > 0.1, "the state moved");

        // Chained through plan itself: the next plan starts from the shift of its final mean.
        let _ = mppi.plan(&flat, &z, &[false; 3], false);
        close(&mppi.state().unwrap(), &shift(&s1));
        // At t0 everywhere, and after reset, from zero.
        mppi.set_state(Some(prev.copy()));
        let _ = mppi.plan(&flat, &z, &[true; 3], true);
        close(&mppi.state().unwrap(), &prev.zeros_like());
        mppi.set_state(Some(prev.copy()));
        mppi.reset();
        let _ = mppi.plan(&flat, &z, &[false; 3], true);
        close(&mppi.state().unwrap(), &prev.zeros_like());
    }

    #[test]
    fn actions_stay_in_bounds() {
        // The optimum (1, -1) sits on the bounds and the exploration noise is large, so
        // unclamped actions would leave [-1, 1] about half the time.
        let toy = Quad::new([10.0, -10.0], Prior::Uniform);
        let z = states(&[[0.0, 0.0], [0.5, 0.5], [-0.5, 0.5], [0.0, -9.5]]);
        let mut cfg = tdmpc2(3);
        cfg.min_std = 0.5;
        let mut m = Mppi::new(cfg);
        tch::manual_seed(3);
        let mut at_bound = 0;
        for step in 0..20 {
            for eval in [false, true] {
                let act = m.plan(&toy, &z, &[step == 0; 4], eval);
                assert_eq!(act.size(), [4, 2]);
                let v = Vec::<f32>::try_from(act.view([-1])).unwrap();
                assert!(v.iter().all(|x| x.is_finite() && (-1.0..=1.0).contains(x)), "{v:?}");
                at_bound += v.iter().filter(|x| x.abs() == 1.0).count();
            }
        }
        assert!(at_bound > 40, "the clamp was exercised: {at_bound} of 320 at +-1");
    }

    #[test]
    fn nan_values_count_as_zero() {
        // Horizon 1: with longer ones, one NaN step makes a whole trajectory's value NaN.
        tch::manual_seed(1);
        let act = rows(&Mppi::new(tdmpc2(1)).plan(&NanReward, &states(&[[0.0, 0.0]; 2]), &[true; 2], true));
        for a in act {
            assert!(a.iter().all(|x| (-1.0..=1.0).contains(x)) && a[0] < 0.0, "{a:?}");
        }
    }

    #[test]
    fn eval_is_noise_free_and_policy_trajectories_are_candidates() {
        // The policy prior plays the exact optimum, so its trajectories have the best value
        // (0: the target is in reach) and, with a sharp temperature, the drawn elite is one of
        // them: in eval mode the action is exactly the optimum, in training mode it carries
        // std[0] * N(0, 1) noise with std[0] >= min_std = 0.05.
        let toy = Quad::new(TARGET, Prior::Optimal);
        let xs = [[0.0, 0.0], [0.5, -0.3], [-0.4, 0.2]];
        let mut cfg = tdmpc2(3);
        cfg.temperature = 1e4;
        for seed in 0..5 {
            tch::manual_seed(seed);
            let eval = rows(&Mppi::new(cfg.clone()).plan(&toy, &states(&xs), &[true; 3], true));
            let train = rows(&Mppi::new(cfg.clone()).plan(&toy, &states(&xs), &[true; 3], false));
            for (i, x0) in xs.iter().enumerate() {
                assert!(dist(&eval[i], toy.optimum(*x0)) < 1e-5, "seed {seed}, root {i}: eval {:?}", eval[i]);
                assert!(dist(&train[i], toy.optimum(*x0)) > 1e-3, "seed {seed}, root {i}: train {:?}", train[i]);
            }
        }
    }

    #[test]
    fn plans_are_reproducible_from_the_seed() {
        crate::test_util::in_own_process("planner::mppi::tests::plans_are_reproducible_from_the_seed", || {
            // Same seed, same actions (eval and train, warm-started second plan included);
            // another seed, other training actions.
            let toy = Quad::new(TARGET, Prior::Uniform);
            let xs = [[0.0, 0.0], [0.5, -0.3], [-0.4, 0.2]];
            let run = |seed: i64, eval: bool| {
                tch::manual_seed(seed);
                let mut m = Mppi::new(tdmpc2(3));
                let a1 = Vec::<f32>::try_from(m.plan(&toy, &states(&xs), &[true; 3], eval).view([-1])).unwrap();
                let a2 = Vec::<f32>::try_from(m.plan(&toy, &states(&xs), &[false; 3], eval).view([-1])).unwrap();
                (a1, a2)
            };
            assert_eq!(run(11, true), run(11, true));
            assert_eq!(run(11, false), run(11, false));
            assert_ne!(run(11, false), run(12, false));
        });
    }

    #[test]
    fn plans_on_cuda_when_available() {
        // Only where libtorch sees a GPU: tensors stay on z's device and the result matches.
        if !tch::Cuda::is_available() {
            return;
        }
        let dev = Device::Cuda(0);
        let toy = Quad::new(TARGET, Prior::Uniform);
        tch::manual_seed(0);
        let mut m = Mppi::new(tdmpc2(3));
        let act = m.plan(&toy, &states(&STARTS).to_device(dev), &[true; 4], false);
        assert_eq!(act.device(), dev);
        assert_eq!(m.state().unwrap().device(), dev);
        let act = rows(&m.plan(&toy, &states(&STARTS).to_device(dev), &[false; 4], true));
        for (i, x0) in STARTS.iter().enumerate() {
            assert!(dist(&act[i], toy.optimum(*x0)) < 0.25, "root {i}: {:?}", act[i]);
        }
    }
}

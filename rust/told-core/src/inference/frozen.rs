//! A frozen copy of the world model's search heads in plain Rust, for the tree search on the
//! CPU.
//!
//! The search calls the model twice per simulation on B rows (one row per root: 1 while
//! collecting, the evaluation episodes' count in evaluation). At that size libtorch's cost is
//! its per-op dispatch, not the arithmetic: about 25 ops a simulation. [`FrozenModel`] copies
//! the dynamics, reward, policy, Q and termination networks' parameters into `Vec<f32>`s once
//! (after each update that changed them) and runs the same layers (Linear, LayerNorm, Mish,
//! SimNorm, the two-hot decoding) in loops the compiler vectorises, with no allocation per
//! call beyond the outputs. The values agree with libtorch's to float rounding (a test checks
//! 1e-4 relative); the order of the sums differs, so a search over it is the same search as
//! over the libtorch model except where two scores tie within rounding.
//!
//! Inputs that are a latent joined with a one-hot action (dynamics, reward and Q) skip the
//! one-hot's zeros: the first layer is `b + z W_z + W_a[a]`, and for Q the `z` part is shared
//! by every action.

use tch::{Kind, Tensor};

use crate::layers::{Act, Mlp};
use crate::math::Bins;
use crate::world_model::WorldModel;

/// One layer: `y = act(LN(x W + b))` (or `x W + b` for a plain output layer).
#[derive(Clone, Debug)]
struct Layer {
    inp: usize,
    out: usize,
    /// `[in, out]`, row-major (libtorch's layout of the parameter).
    w: Vec<f32>,
    b: Vec<f32>,
    /// LayerNorm's scale and shift.
    ln: Option<(Vec<f32>, Vec<f32>)>,
    act: Act,
}

/// A single network (or one member of an ensemble) as plain arrays.
#[derive(Clone, Debug)]
pub struct DenseMlp {
    layers: Vec<Layer>,
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    let flat = t.detach().to_device(tch::Device::Cpu).to_kind(Kind::Float).contiguous().view([-1]);
    Vec::<f32>::try_from(&flat).expect("a float tensor")
}

impl DenseMlp {
    /// Copies `mlp`'s parameters: a single network (`member` None) or member `e` of an
    /// ensemble.
    pub fn from_mlp(mlp: &Mlp, member: Option<i64>) -> Self {
        let pick = |t: &Tensor| match member {
            Some(e) => to_vec(&t.get(e)),
            None => to_vec(t),
        };
        let mut params = mlp.params().iter();
        let layers = mlp
            .layer_shapes()
            .into_iter()
            .map(|(inp, out, normed, act)| {
                let (w, b) = (pick(params.next().expect("weight")), pick(params.next().expect("bias")));
                let ln = normed.then(|| (pick(params.next().expect("ln weight")), pick(params.next().expect("ln bias"))));
                let (inp, out) = (inp as usize, out as usize);
                assert!(w.len() == inp * out && b.len() == out, "frozen layer {inp} x {out}: parameter sizes");
                Layer { inp, out, w, b, ln, act }
            })
            .collect();
        DenseMlp { layers }
    }

    /// `rows` inputs `[rows, inp]` -> outputs `[rows, out]`.
    pub fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let l0 = &self.layers[0];
        assert_eq!(x.len(), rows * l0.inp, "frozen MLP: input of {} for {rows} rows of {}", x.len(), l0.inp);
        let mut h = l0.b.repeat(rows);
        affine_rows(x, &l0.w, &mut h, rows);
        self.finish_first_and_rest(h, rows)
    }

    /// The first layer's `b + x W` over the first `x.len()` input features only (the rest of
    /// the input taken as zero), for rows of width `x.len() / rows`: `[rows, hidden]`.
    fn first_partial(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let l0 = &self.layers[0];
        let k = x.len() / rows;
        assert!(k <= l0.inp && x.len() == rows * k, "frozen MLP: partial input");
        let mut h = l0.b.repeat(rows);
        affine_rows(x, &l0.w[..k * l0.out], &mut h, rows);
        h
    }

    /// Adds the first layer's weight row `i` (a one-hot input feature) to `y` `[hidden]`.
    fn add_first_row(&self, i: usize, y: &mut [f32]) {
        let l0 = &self.layers[0];
        for (y, w) in y.iter_mut().zip(&l0.w[i * l0.out..(i + 1) * l0.out]) {
            *y += w;
        }
    }

    /// The rest of the network from the first layer's affine output `h` `[rows, hidden]`.
    fn finish_first_and_rest(&self, mut h: Vec<f32>, rows: usize) -> Vec<f32> {
        for (k, l) in self.layers.iter().enumerate() {
            if k > 0 {
                let mut y = l.b.repeat(rows);
                affine_rows(&h, &l.w, &mut y, rows);
                h = y;
            }
            if let Some((g, beta)) = &l.ln {
                for row in h.chunks_mut(l.out) {
                    layer_norm(row, g, beta);
                }
            }
            // Mish elementwise over every row at once, in place; SimNorm per row.
            match l.act {
                Act::Mish => crate::inference::kernels::mish_inplace(&mut h),
                Act::SimNorm(group) => h.chunks_mut(l.out).for_each(|row| simnorm(row, group as usize)),
                Act::Identity => {}
            }
        }
        h
    }
}

/// `y_r += x_r W` for `rows` rows (`x` `[rows, k]`, `y` `[rows, n]`, `W` `[k, n]`, row-major),
/// two rows a pass over `W`: sums of scaled rows of `W` taken four at a time, in loops over
/// `y` the compiler vectorises (FMA where the CPU has it).
fn affine_rows(x: &[f32], w: &[f32], y: &mut [f32], rows: usize) {
    if rows == 0 {
        return;
    }
    let (k, n) = (x.len() / rows, y.len() / rows);
    assert!(x.len() == rows * k && y.len() == rows * n && w.len() == k * n, "frozen layer: {rows} rows, x {}, W {}, y {}", x.len(), w.len(), y.len());
    crate::flops::add(2 * (rows * k * n) as u64);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU has the features the variant is compiled for (checked at run time).
    #[allow(unsafe_code)]
    match crate::inference::kernels::simd_width() {
        512 => return unsafe { affine_rows_avx512(x, w, y, k, n) },
        256 => return unsafe { affine_rows_avx2(x, w, y, k, n) },
        _ => {}
    }
    affine_rows_loop::<false>(x, w, y, k, n)
}

#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

#[inline(always)]
fn affine_rows_loop<const FMA: bool>(x: &[f32], w: &[f32], y: &mut [f32], k: usize, n: usize) {
    let mut xs = x.chunks_exact(2 * k);
    let mut ys = y.chunks_exact_mut(2 * n);
    for (x2, y2) in (&mut xs).zip(&mut ys) {
        let (xa, xb) = x2.split_at(k);
        let (ya, yb) = y2.split_at_mut(n);
        for q in 0..k / 4 {
            let (a, b) = (&xa[4 * q..4 * q + 4], &xb[4 * q..4 * q + 4]);
            let block = &w[4 * q * n..(4 * q + 4) * n];
            let (r0, rest) = block.split_at(n);
            let (r1, rest) = rest.split_at(n);
            let (r2, r3) = rest.split_at(n);
            for (((((ya, yb), &w0), &w1), &w2), &w3) in ya.iter_mut().zip(yb.iter_mut()).zip(r0).zip(r1).zip(r2).zip(r3) {
                *ya = madd::<FMA>(a[3], w3, madd::<FMA>(a[2], w2, madd::<FMA>(a[1], w1, madd::<FMA>(a[0], w0, *ya))));
                *yb = madd::<FMA>(b[3], w3, madd::<FMA>(b[2], w2, madd::<FMA>(b[1], w1, madd::<FMA>(b[0], w0, *yb))));
            }
        }
        for i in 4 * (k / 4)..k {
            for ((ya, yb), &wv) in ya.iter_mut().zip(yb.iter_mut()).zip(&w[i * n..(i + 1) * n]) {
                *ya = madd::<FMA>(xa[i], wv, *ya);
                *yb = madd::<FMA>(xb[i], wv, *yb);
            }
        }
    }
    // An odd last row alone.
    let (x1, y1) = (xs.remainder(), ys.into_remainder());
    if !x1.is_empty() {
        one_row_loop::<FMA>(x1, w, y1);
    }
}

/// `y += x W` for one row: the scaled rows of `W` four at a time.
#[inline(always)]
fn one_row_loop<const FMA: bool>(x: &[f32], w: &[f32], y: &mut [f32]) {
    let n = y.len();
    for q in 0..x.len() / 4 {
        let a = &x[4 * q..4 * q + 4];
        let block = &w[4 * q * n..(4 * q + 4) * n];
        let (r0, rest) = block.split_at(n);
        let (r1, rest) = rest.split_at(n);
        let (r2, r3) = rest.split_at(n);
        for ((((y, &w0), &w1), &w2), &w3) in y.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
            *y = madd::<FMA>(a[3], w3, madd::<FMA>(a[2], w2, madd::<FMA>(a[1], w1, madd::<FMA>(a[0], w0, *y))));
        }
    }
    for i in 4 * (x.len() / 4)..x.len() {
        for (y, &wv) in y.iter_mut().zip(&w[i * n..(i + 1) * n]) {
            *y = madd::<FMA>(x[i], wv, *y);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn affine_rows_avx512(x: &[f32], w: &[f32], y: &mut [f32], k: usize, n: usize) {
    affine_rows_loop::<true>(x, w, y, k, n)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn affine_rows_avx2(x: &[f32], w: &[f32], y: &mut [f32], k: usize, n: usize) {
    affine_rows_loop::<true>(x, w, y, k, n)
}

/// libtorch's `layer_norm` over one row (biased variance, eps 1e-5), then `g * x + beta`.
fn layer_norm(row: &mut [f32], g: &[f32], beta: &[f32]) {
    let n = row.len() as f32;
    let mean = row.iter().sum::<f32>() / n;
    let var = row.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / n;
    let inv = 1.0 / (var + 1e-5).sqrt();
    for ((x, &g), &b) in row.iter_mut().zip(g).zip(beta) {
        *x = (*x - mean) * inv * g + b;
    }
}

/// Softmax within consecutive groups of `group` features.
fn simnorm(row: &mut [f32], group: usize) {
    for chunk in row.chunks_mut(group) {
        softmax(chunk);
    }
}

fn softmax(x: &mut [f32]) {
    let m = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut s = 0.0;
    for v in x.iter_mut() {
        *v = (*v - m).exp();
        s += *v;
    }
    for v in x.iter_mut() {
        *v /= s;
    }
}

/// The two-hot decoding of logits `[num_bins]`: symexp of the softmax-weighted bin centre.
fn two_hot_inv(logits: &mut [f32], centres: &[f32]) -> f32 {
    softmax(logits);
    let x: f32 = logits.iter().zip(centres).map(|(p, c)| p * c).sum();
    x.signum() * x.abs().exp_m1()
}

/// The world model's search heads, frozen: what [`crate::planner::DiscreteLatentModel`] runs,
/// on plain arrays (`z` `[rows, latent]` row-major, actions as indices).
#[derive(Clone, Debug)]
pub struct FrozenModel {
    pub latent_dim: usize,
    pub num_actions: usize,
    dynamics: DenseMlp,
    reward: DenseMlp,
    pi: DenseMlp,
    /// Every Q head (the ensemble's members).
    qs: Vec<DenseMlp>,
    termination: Option<DenseMlp>,
    centres: Vec<f32>,
}

impl FrozenModel {
    /// Copies the online parameters of a discrete-action `model`.
    pub fn new(model: &WorldModel) -> Self {
        assert!(model.discrete, "the frozen search model is for discrete actions");
        let num_q = model.num_q();
        let bins: Bins = model.bins;
        let centres = Tensor::linspace(bins.vmin, bins.vmax, bins.num_bins, (Kind::Float, tch::Device::Cpu));
        FrozenModel {
            latent_dim: model.latent_dim as usize,
            num_actions: model.action_dim as usize,
            dynamics: DenseMlp::from_mlp(&model.dynamics, None),
            reward: DenseMlp::from_mlp(&model.reward, None),
            pi: DenseMlp::from_mlp(&model.pi, None),
            qs: (0..num_q).map(|e| DenseMlp::from_mlp(&model.qs, Some(e))).collect(),
            termination: model.termination.as_ref().map(|t| DenseMlp::from_mlp(t, None)),
            centres: to_vec(&centres),
        }
    }

    fn rows(&self, z: &[f32]) -> usize {
        assert!(z.len().is_multiple_of(self.latent_dim), "frozen model: latents of {} floats, latent {}", z.len(), self.latent_dim);
        z.len() / self.latent_dim
    }

    /// Runs `net` on `z ⊕ one_hot(a)` per row: `[rows, out]`.
    fn with_action(&self, net: &DenseMlp, z: &[f32], a: &[usize]) -> Vec<f32> {
        let rows = self.rows(z);
        assert_eq!(a.len(), rows, "frozen model: one action per latent");
        let mut h = net.first_partial(z, rows);
        let hidden = h.len() / rows.max(1);
        for (r, &ar) in a.iter().enumerate() {
            assert!(ar < self.num_actions, "frozen model: action {ar} of {}", self.num_actions);
            net.add_first_row(self.latent_dim + ar, &mut h[r * hidden..(r + 1) * hidden]);
        }
        net.finish_first_and_rest(h, rows)
    }

    /// `(R(z, a) [rows], d(z, a) [rows, latent])`.
    pub fn recurrent(&self, z: &[f32], a: &[usize]) -> (Vec<f32>, Vec<f32>) {
        let mut logits = self.with_action(&self.reward, z, a);
        let nb = self.centres.len();
        let r = logits.chunks_mut(nb).map(|l| two_hot_inv(l, &self.centres)).collect();
        (r, self.with_action(&self.dynamics, z, a))
    }

    /// `pi(.|z)` `[rows, A]` and `V(z) = sum_a pi(a|z) Q_avg(z, a)` `[rows]`, with Q_avg the
    /// mean of two Q heads: both of two, else two drawn as [`WorldModel::q`] draws them (a
    /// `randperm` from libtorch's generator, one draw for all rows).
    pub fn prior_and_value(&self, z: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let heads = if self.qs.len() == 2 {
            [0, 1]
        } else {
            let idx = Vec::<i64>::try_from(Tensor::randperm(self.qs.len() as i64, (Kind::Int64, tch::Device::Cpu)).narrow(0, 0, 2)).expect("two heads");
            [idx[0] as usize, idx[1] as usize]
        };
        let rows = self.rows(z);
        let n = self.num_actions;
        let mut probs = self.pi.forward(z, rows);
        for row in probs.chunks_mut(n) {
            softmax(row);
        }
        let nb = self.centres.len();
        let mut q = vec![0.0f32; rows * n];
        for &e in &heads {
            let net = &self.qs[e];
            let base = net.first_partial(z, rows);
            let hidden = base.len() / rows.max(1);
            // Rows ordered (row, action), as libtorch's q_every_action lays them out.
            let mut h = Vec::with_capacity(rows * n * hidden);
            for r in 0..rows {
                for a in 0..n {
                    let start = h.len();
                    h.extend_from_slice(&base[r * hidden..(r + 1) * hidden]);
                    net.add_first_row(self.latent_dim + a, &mut h[start..]);
                }
            }
            let mut logits = net.finish_first_and_rest(h, rows * n);
            for (qv, l) in q.iter_mut().zip(logits.chunks_mut(nb)) {
                *qv += two_hot_inv(l, &self.centres);
            }
        }
        let value = probs.chunks(n).zip(q.chunks(n)).map(|(p, q)| p.iter().zip(q).map(|(p, q)| p * (q / 2.0)).sum()).collect();
        (probs, value)
    }

    /// The probability `[rows]` that the episode goes on at `z` (`None` without a termination
    /// head).
    pub fn continuation(&self, z: &[f32]) -> Option<Vec<f32>> {
        let t = self.termination.as_ref()?;
        let l = t.forward(z, self.rows(z));
        Some(l.iter().map(|&l| 1.0 / (1.0 + l.exp())).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::planner::DiscreteLatentModel;
    use crate::planner::mcts::{self, GumbelConfig, SearchConfig, SearchKind};
    use tch::Device;

    /// A discrete model with every parameter drawn (so no layer is the identity or zero),
    /// with a termination head when `episodic`.
    fn model(num_q: i64, episodic: bool, seed: i64) -> WorldModel {
        let mut c = Config::preset("1").unwrap();
        c.apply(&["enc_dim=32", "mlp_dim=48", "latent_dim=16", &format!("num_q={num_q}"), &format!("episodic={episodic}")]).unwrap();
        tch::manual_seed(seed);
        let m = WorldModel::new(&c, 4, 3, true, Device::Cpu);
        // In name order: `variables()` is a hash map, whose order changes from process to process.
        let mut vars: Vec<_> = m.vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        tch::no_grad(|| {
            for (_, p) in vars {
                let mut p = p.shallow_clone();
                let _ = p.g_add_(&(p.randn_like() * 0.3));
            }
        });
        m
    }

    fn floats(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(t.to_kind(Kind::Float).contiguous().view([-1])).unwrap()
    }

    fn assert_close(what: &str, ours: &[f32], torch: &[f32]) {
        assert_eq!(ours.len(), torch.len(), "{what}: lengths");
        for (i, (a, b)) in ours.iter().zip(torch).enumerate() {
            assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{what}[{i}]: frozen {a}, libtorch {b}");
        }
    }

    #[test]
    fn affine_rows_is_the_matrix_product_for_any_sizes() {
        // Inner sizes not a multiple of 4 and odd row counts take the remainder loops.
        for (rows, k, n) in [(1, 7, 5), (2, 9, 3), (3, 4, 8), (4, 13, 17), (5, 2, 1)] {
            let x: Vec<f32> = (0..rows * k).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.3).collect();
            let w: Vec<f32> = (0..k * n).map(|i| ((i * 5 % 13) as f32 - 6.0) * 0.2).collect();
            let b: Vec<f32> = (0..n).map(|j| j as f32 * 0.1 - 0.2).collect();
            let mut y = b.repeat(rows);
            affine_rows(&x, &w, &mut y, rows);
            for r in 0..rows {
                for j in 0..n {
                    let want: f32 = b[j] + (0..k).map(|i| x[r * k + i] * w[i * n + j]).sum::<f32>();
                    let got = y[r * n + j];
                    assert!((got - want).abs() < 1e-5 * (1.0 + want.abs()), "{rows}x{k}x{n} at ({r}, {j}): {got} vs {want}");
                }
            }
        }
    }

    #[test]
    fn frozen_heads_equal_the_libtorch_model() {
        // The model's weights and the latents come from libtorch's global RNG: its own process, so that
        // tests running beside it cannot move the draws (and the checks that they explore).
        crate::test_util::in_own_process("inference::frozen::tests::frozen_heads_equal_the_libtorch_model", || {
            let m = model(2, true, 1);
            let f = FrozenModel::new(&m);
            let z = tch::no_grad(|| m.encode(&(Tensor::randn([7, 4], (Kind::Float, Device::Cpu)) * 2.0)));
            let zf = floats(&z);
            let a: Vec<usize> = vec![0, 1, 2, 2, 1, 0, 1];
            let at = Tensor::from_slice(&a.iter().map(|&x| x as i64).collect::<Vec<_>>());
            let ((r, next), (p, v), c) = tch::no_grad(|| (m.recurrent(&z, &at), m.prior_and_value(&z), m.continuation(&z).unwrap()));
            let (fr, fnext) = f.recurrent(&zf, &a);
            let (fp, fv) = f.prior_and_value(&zf);
            assert_close("reward", &fr, &floats(&r));
            assert_close("next latent", &fnext, &floats(&next));
            assert_close("prior", &fp, &floats(&p));
            assert_close("value", &fv, &floats(&v));
            assert_close("continuation", &f.continuation(&zf).unwrap(), &floats(&c));
            // Values that could fail: rewards, values and priors that differ across rows.
            assert!(fr.iter().any(|&x| (x - fr[0]).abs() > 1e-3) && fv.iter().any(|&x| (x - fv[0]).abs() > 1e-3));
            assert!(fp.iter().any(|&x| (x - 1.0 / 3.0).abs() > 1e-2));
            // A model without a termination head has none frozen either.
            assert!(FrozenModel::new(&model(2, false, 1)).continuation(&zf).is_none());
        });
    }

    #[test]
    fn frozen_search_is_the_libtorch_search() {
        // The model's weights and the latents come from libtorch's global RNG: its own process, so that
        // tests running beside it cannot move the draws (and the checks that they explore).
        crate::test_util::in_own_process("inference::frozen::tests::frozen_search_is_the_libtorch_search", || {
            let m = model(2, false, 2);
            let f = FrozenModel::new(&m);
            let z = tch::no_grad(|| m.encode(&(Tensor::randn([5, 4], (Kind::Float, Device::Cpu)) * 2.0)));
            let zf = floats(&z);
            let noise = Tensor::randn([5, 3], (Kind::Double, Device::Cpu));
            let noise_f: Vec<f64> = Vec::<f64>::try_from(noise.view([-1])).unwrap();
            for kind in [SearchKind::Puct, SearchKind::Gumbel(GumbelConfig::MCTX)] {
                let cfg = SearchConfig { num_simulations: 30, discount: 0.97, kind, ..SearchConfig::MUZERO };
                let gumbel = matches!(kind, SearchKind::Gumbel(_));
                let torch = mcts::search(&m, &z, &cfg, None, gumbel.then_some(&noise));
                let ours = mcts::search_frozen(&f, &zf, &cfg, None, gumbel.then_some(noise_f.as_slice()));
                assert_eq!(ours.visit_counts, torch.visit_counts, "{kind:?}: visit counts");
                assert_eq!(ours.tree.parent, torch.tree.parent, "{kind:?}: tree shape");
                assert_eq!(ours.gumbel_action, torch.gumbel_action, "{kind:?}: Gumbel's action");
                for (a, b) in ours.root_value.iter().zip(&torch.root_value) {
                    assert!((a - b).abs() < 1e-4 * (1.0 + b.abs()), "{kind:?}: root value {a} vs {b}");
                }
                for (a, b) in ours.action_weights.iter().zip(&torch.action_weights) {
                    assert!((a - b).abs() < 1e-4, "{kind:?}: action weights {a} vs {b}");
                }
                assert_close("latents", &floats(&ours.latents), &floats(&torch.latents));
                // A search that explored: more than one action visited at some root.
                assert!(ours.visit_counts.chunks(3).any(|n| n.iter().filter(|&&x| x > 0).count() > 1), "{kind:?}: {:?}", ours.visit_counts);
            }
        });
    }

    #[test]
    fn four_heads_draw_two_as_libtorch_does() {
        crate::test_util::in_own_process("inference::frozen::tests::four_heads_draw_two_as_libtorch_does", || {
            let m = model(4, false, 3);
            let f = FrozenModel::new(&m);
            let z = tch::no_grad(|| m.encode(&Tensor::randn([6, 4], (Kind::Float, Device::Cpu))));
            let zf = floats(&z);
            let mut seen = Vec::new();
            for s in 0..4 {
                tch::manual_seed(100 + s);
                let (_, v) = tch::no_grad(|| m.prior_and_value(&z));
                tch::manual_seed(100 + s);
                let (_, fv) = f.prior_and_value(&zf);
                assert_close("value with 4 heads", &fv, &floats(&v));
                seen.push(fv[0]);
            }
            assert!(seen.iter().any(|&x| (x - seen[0]).abs() > 1e-4), "different draws pick different heads: {seen:?}");
        });
    }
}

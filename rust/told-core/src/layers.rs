//! TD-MPC2's building blocks: NormedLinear MLPs, SimNorm, and stacked ensembles.
//!
//! One [`Mlp`] type serves both single networks and ensembles: an ensemble of `E` members
//! stores every weight stacked along a leading dim (`[E, in, out]`), so the whole ensemble
//! runs as one batched matmul per layer (no loop over members). Parameters are a flat
//! list, so the same layer structure can run with other parameter sets (a detached copy,
//! Polyak targets) via [`Mlp::forward_with`].

use tch::nn::{Init, Path};
use tch::{Kind, Tensor};

/// The nonlinearity that ends a layer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Act {
    /// Mish, after every hidden layer's LayerNorm.
    Mish,
    /// Simplicial normalisation: softmax within consecutive groups of this many features.
    SimNorm(i64),
    /// A plain linear output.
    Identity,
}

/// Mish, `x tanh(softplus(x))`. CPU f32 tensors go through the fused kernels of
/// [`crate::inference::kernels`]: one pass forward, and with a gradient a backward of one multiply.
/// At 256 x 256 to 2,048 x 384 on one thread, forward alone takes 0.22-0.31x the time of
/// the arithmetic form below, and forward + backward 0.54-0.64x that of softplus-tanh
/// (`cargo run --release -p told-core --example mish_forms`).
/// Elsewhere (CUDA) one of two equal libtorch forms, picked by whether a gradient will flow.
/// Without one (planning, search, targets): `x n / (n + 2)` with `n = e^x (e^x + 2)`
/// (tanh(ln(1 + e^x)) = n / (n + 2)), one exp and plain arithmetic, the fastest forward of
/// libtorch's. With one (updates): `x * tanh(softplus(x))`, whose backward runs libtorch's
/// fused softplus and tanh kernels; autograd through the arithmetic form records about twice
/// as many ops. On the CPU, forward, the arithmetic form is 1.05-2.4x faster than
/// softplus-tanh and 1.6-2.4x faster than `Tensor::mish`; forward + backward, softplus-tanh
/// is 1.3-2.5x faster than the arithmetic form and 1.2-3x faster than `Tensor::mish`.
/// Inputs above 20 use e^20 in the arithmetic form (there Mish(x) = x to float precision).
pub fn mish(x: &Tensor) -> Tensor {
    if crate::inference::kernels::fusable(x) {
        return if x.requires_grad() { crate::inference::kernels::mish_tensor_grad(x) } else { crate::inference::kernels::mish_tensor(x) };
    }
    if x.requires_grad() {
        return x * x.softplus().tanh();
    }
    // In place where possible: 7 kernels, 3 temporaries.
    let mut t = x.clamp_max(20.0);
    let _ = t.exp_();
    let mut n = &t + 2.0;
    let _ = n.g_mul_(&t);
    let d = &n + 2.0;
    let _ = n.g_mul_(x).g_div_(&d);
    n
}

/// Up to this rate, [`dropout`] draws the dropped positions as geometric gaps; above it,
/// libtorch's dropout (one random draw an element) is as cheap.
const SPARSE_DROPOUT_MAX_P: f64 = 0.1;

/// Inverted dropout: each element is zeroed with probability `p` independently and the rest
/// scaled by `1 / (1 - p)`, as `Tensor::dropout` in training mode; identity when `!train`.
/// For small `p` (TD-MPC2's Q networks use 0.01) the dropped positions are drawn as
/// geometric gaps from libtorch's generator, about `n p` draws instead of `n`: libtorch's
/// Bernoulli kernel draws one number an element, serially: 5.7-7.6 ms forward at size 1's
/// 2 x 768-1,024 x 384 elements, 6-12x this form's time forward and 3.3-3.6x forward +
/// backward (`examples/simnorm_dropout_forms.rs`).
pub fn dropout(x: &Tensor, p: f64, train: bool) -> Tensor {
    if !train || p <= 0.0 {
        return x.shallow_clone();
    }
    if p > SPARSE_DROPOUT_MAX_P {
        let mask = x.ones_like().dropout(p, true);
        crate::draws::note("dropout", &mask);
        return x * mask;
    }
    let n = x.numel() as f64;
    // Enough gaps for all but ~1e-15 of draws at once.
    let k = (n * p + 8.0 * (n * p * (1.0 - p)).sqrt() + 16.0).ceil() as i64;
    let idx = dropped_positions(x.numel() as i64, p, k, x.device());
    let mask = Tensor::full(x.size(), 1.0 / (1.0 - p), (x.kind(), x.device()));
    let _ = mask.view([-1]).index_fill_(0, &idx, 0.0);
    crate::draws::note("dropout", &mask);
    x * mask
}

/// The positions in `0..n` that [`dropout`] zeroes, each with probability `p` independently:
/// the partial sums of gaps G ~ Geometric(p) (support 1, 2, ...) minus one, drawn `k` at a
/// time until they pass the end.
fn dropped_positions(n: i64, p: f64, k: i64, dev: tch::Device) -> Tensor {
    let mut parts = Vec::new();
    let mut last = -1.0;
    while last < (n - 1) as f64 {
        let mut gaps = Tensor::empty([k], (Kind::Double, dev));
        let _ = gaps.geometric_(p);
        let pos = gaps.cumsum(0, Kind::Double) + last;
        last = pos.double_value(&[k - 1]);
        parts.push(pos);
    }
    let pos = Tensor::cat(&parts, 0);
    pos.masked_select(&pos.lt(n as f64)).to_kind(Kind::Int64)
}

/// SimNorm over the last dim `[..., d]`, groups of `group` features (d divisible by group).
pub fn simnorm(x: &Tensor, group: i64) -> Tensor {
    let shape = x.size();
    let d = *shape.last().expect("at least one dim");
    let mut grouped = shape[..shape.len() - 1].to_vec();
    grouped.extend([d / group, group]);
    // The softmax written out: libtorch's softmax kernel over a last dim of 8 is slow on the
    // CPU. At 128-1,280 rows by 64-128 this form is 2.7-7x faster forward and 1.1-1.7x
    // forward + backward (`examples/simnorm_dropout_forms.rs`).
    let y = x.reshape(&grouped);
    let mut e = &y - y.amax(-1, true);
    if x.requires_grad() {
        let e = e.exp();
        return (&e / e.sum_dim_intlist(-1, true, x.kind())).reshape(&shape);
    }
    let _ = e.exp_();
    let s = e.sum_dim_intlist(-1, true, x.kind());
    let _ = e.g_div_(&s);
    e.reshape(&shape)
}

#[derive(Clone, Debug)]
struct LayerSpec {
    inp: i64,
    out: i64,
    /// Linear -> (dropout) -> LayerNorm -> act, or a plain Linear when false.
    normed: bool,
    act: Act,
    dropout: f64,
}

/// A multi-layer perceptron of NormedLinear layers (Linear -> LayerNorm -> act), possibly
/// stacked into an ensemble of `members` independent networks.
#[derive(Debug)]
pub struct Mlp {
    specs: Vec<LayerSpec>,
    /// None: a single network; Some(E): an ensemble of E stacked networks.
    members: Option<i64>,
    /// Per layer: weight, bias, and (normed layers) LayerNorm weight and bias.
    params: Vec<Tensor>,
}

impl Mlp {
    /// `inp -> hidden[0] -> ... -> out`. Hidden layers are NormedLinear with Mish (dropout
    /// `dropout` after the first Linear only); the last layer is a plain Linear, or a
    /// NormedLinear ending in `last_act` when that is not `Identity` (TD-MPC2's encoder and
    /// dynamics end in LayerNorm -> SimNorm). Weights start as N(0, 0.02) (TD-MPC2's
    /// truncated normal at +-2 never truncates at that std), biases at 0, LayerNorm at (1, 0).
    pub fn new(path: &Path<'_>, inp: i64, hidden: &[i64], out: i64, last_act: Act, dropout: f64, members: Option<i64>) -> Self {
        let mut specs = Vec::new();
        let mut d = inp;
        for (i, &h) in hidden.iter().enumerate() {
            specs.push(LayerSpec { inp: d, out: h, normed: true, act: Act::Mish, dropout: if i == 0 { dropout } else { 0.0 } });
            d = h;
        }
        specs.push(LayerSpec { inp: d, out, normed: last_act != Act::Identity, act: last_act, dropout: 0.0 });
        let lead: Vec<i64> = members.map_or(vec![], |e| vec![e]);
        let shape = |tail: &[i64]| {
            let mut s = lead.clone();
            if members.is_some() && tail.len() == 1 {
                s.push(1);
            }
            s.extend_from_slice(tail);
            s
        };
        let mut params = Vec::new();
        for (i, s) in specs.iter().enumerate() {
            let layer = path / i;
            params.push(layer.var("weight", &shape(&[s.inp, s.out]), Init::Randn { mean: 0.0, stdev: 0.02 }));
            params.push(layer.var("bias", &shape(&[s.out]), Init::Const(0.0)));
            if s.normed {
                params.push(layer.var("ln_weight", &shape(&[s.out]), Init::Const(1.0)));
                params.push(layer.var("ln_bias", &shape(&[s.out]), Init::Const(0.0)));
            }
        }
        Mlp { specs, members, params }
    }

    /// The parameters, in a fixed order (for optimisers, copies and Polyak averaging).
    pub fn params(&self) -> &[Tensor] {
        &self.params
    }

    /// Per layer, in order: `(in, out, normed, act)` (a normed layer's parameters are weight,
    /// bias, LayerNorm weight and bias; a plain one's weight and bias).
    pub fn layer_shapes(&self) -> Vec<(i64, i64, bool, Act)> {
        self.specs.iter().map(|s| (s.inp, s.out, s.normed, s.act)).collect()
    }

    /// Sets the last layer's weight to zero (TD-MPC2 does so for the reward and Q heads).
    pub fn zero_last_weight(&mut self) {
        let i = self.params.len() - if self.specs.last().is_some_and(|s| s.normed) { 4 } else { 2 };
        tch::no_grad(|| {
            let _ = self.params[i].zero_();
        });
    }

    /// Runs the network with its own parameters. `train` enables dropout.
    ///
    /// Single network: `[..., inp] -> [..., out]`. Ensemble of E: `[..., inp] -> [E, ..., out]`.
    pub fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        self.forward_with(&self.params, x, train)
    }

    /// Runs the network with another parameter set of the same structure (e.g. detached
    /// copies, or Polyak targets).
    pub fn forward_with(&self, params: &[Tensor], x: &Tensor, train: bool) -> Tensor {
        let in_shape = x.size();
        let lead = &in_shape[..in_shape.len() - 1];
        // Rows flattened to 2-D (a view for contiguous inputs), so every layer is one addmm
        // (an ensemble: one baddbmm from its second layer on).
        let mut h = x.reshape([-1, *in_shape.last().expect("a last dim")]);
        let mut p = params.iter();
        for s in &self.specs {
            let (w, b) = (p.next().expect("weight"), p.next().expect("bias"));
            // The bias is added inside the matmul (one fused op, and one fewer in backward).
            let x = h;
            h = match (self.members, x.dim()) {
                (None, 2) => b.addmm(&x, w),
                (Some(_), 3) => b.baddbmm(&x, w, 1.0, 1.0),
                _ => x.matmul(w) + b,
            };
            if crate::flops::active() {
                // Rows times members: a 3-D input holds every member's rows; a 2-D one is
                // broadcast to this parameter set's members.
                let members = if self.members.is_some() && x.dim() == 2 { w.size()[0] } else { 1 };
                let rows = x.numel() as i64 / s.inp;
                let recorded = h.requires_grad();
                crate::flops::add(crate::flops::dense(rows as u64, s.inp as u64, s.out as u64, members as u64, recorded && w.requires_grad(), recorded && x.requires_grad()));
            }
            if s.normed {
                if s.dropout > 0.0 {
                    h = dropout(&h, s.dropout, train);
                }
                let (g, beta) = (p.next().expect("ln weight"), p.next().expect("ln bias"));
                // A single network's affine LayerNorm is one op; an ensemble's per-member
                // scale and shift ([E, 1, out]) are applied after it.
                h = if self.members.is_none() {
                    h.layer_norm([s.out], Some(g), Some(beta), 1e-5, true)
                } else {
                    beta.addcmul(&h.layer_norm([s.out], None::<Tensor>, None::<Tensor>, 1e-5, true), g)
                };
            }
            h = match s.act {
                Act::Mish => mish(&h),
                Act::SimNorm(g) => simnorm(&h, g),
                Act::Identity => h,
            };
        }
        // The members of this parameter set lead (a subset of the ensemble may be passed).
        let mut out_shape = match self.members {
            None => vec![],
            Some(_) => vec![params[0].size()[0]],
        };
        out_shape.extend_from_slice(lead);
        out_shape.push(self.specs.last().expect("a layer").out);
        h.reshape(&out_shape)
    }
}

/// Detached views of `params` (shared storage, no gradient).
pub fn detached(params: &[Tensor]) -> Vec<Tensor> {
    params.iter().map(Tensor::detach).collect()
}

/// Deep copies of `params`, without gradient (for Polyak targets).
pub fn copied(params: &[Tensor]) -> Vec<Tensor> {
    tch::no_grad(|| params.iter().map(|p| p.detach().copy()).collect())
}

/// `target <- target + tau (source - target)`, in place.
pub fn polyak(target: &mut [Tensor], source: &[Tensor], tau: f64) {
    tch::no_grad(|| {
        for (t, s) in target.iter_mut().zip(source) {
            let _ = t.lerp_(s, tau);
        }
    });
}

/// The number of scalars in `params`.
pub fn numel(params: &[Tensor]) -> i64 {
    params.iter().map(|p| p.numel() as i64).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::in_own_process;
    use tch::Device;

    /// The libtorch forms (what CUDA runs; here reached with f64 tensors) against the fused
    /// f32 kernels: the same values and gradients, with and without a gradient.
    #[test]
    fn mish_forms_agree_across_paths() {
        let x64 = (Tensor::arange(4001, (Kind::Double, Device::Cpu)) * 0.01 - 20.0).reshape([-1, 1]);
        let x32 = x64.to_kind(Kind::Float);
        assert!(!crate::inference::kernels::fusable(&x64) && crate::inference::kernels::fusable(&x32));
        let (a, b) = tch::no_grad(|| (mish(&x64), mish(&x32)));
        assert!((a - b.to_kind(Kind::Double)).abs().max().double_value(&[]) < 1e-5);
        let (x64, x32) = (x64.set_requires_grad(true), x32.set_requires_grad(true));
        let (y64, y32) = (mish(&x64), mish(&x32));
        assert!((&y64 - y32.to_kind(Kind::Double)).abs().max().double_value(&[]) < 1e-5);
        let g64 = Tensor::run_backward(&[y64.sum(Kind::Double)], &[&x64], false, false);
        let g32 = Tensor::run_backward(&[y32.sum(Kind::Float)], &[&x32], false, false);
        assert!((&g64[0] - g32[0].to_kind(Kind::Double)).abs().max().double_value(&[]) < 1e-5);
        assert!(g64[0].abs().max().double_value(&[]) > 0.5, "a gradient that could fail");
    }

    #[test]
    fn sparse_dropout_is_inverted_bernoulli_dropout() {
        in_own_process("layers::tests::sparse_dropout_is_inverted_bernoulli_dropout", || {
            let (p, n) = (0.01, 2_000_000i64);
            let x = Tensor::rand([2, n / 2], (Kind::Float, Device::Cpu)) + 0.5;
            tch::manual_seed(7);
            let y = dropout(&x, p, true);
            let dropped = y.eq(0.0);
            // Kept elements scaled by exactly 1 / (1 - p).
            let kept = (y.masked_select(&dropped.logical_not()) - x.masked_select(&dropped.logical_not()) * (1.0 / (1.0 - p))).abs().max();
            assert!(kept.double_value(&[]) < 1e-6, "kept elements off by {kept:?}");
            // The dropped share is p within 5 binomial standard deviations, in each quarter of
            // the tensor (a short run of gaps would leave the end undropped).
            let flat = dropped.view([-1]).to_kind(Kind::Float);
            let q = n / 4;
            for i in 0..4 {
                let c = flat.narrow(0, i * q, q).sum(Kind::Float).double_value(&[]);
                let (mean, sd) = (q as f64 * p, (q as f64 * p * (1.0 - p)).sqrt());
                assert!((c - mean).abs() < 5.0 * sd, "quarter {i}: {c} dropped, expected {mean} +- {sd}");
            }
            // Gaps between consecutive drops are geometric: P(gap = 1) = p (adjacent drops).
            let pos = flat.nonzero().view([-1]);
            let gaps = pos.narrow(0, 1, pos.size()[0] - 1) - pos.narrow(0, 0, pos.size()[0] - 1);
            let share_adjacent = gaps.eq(1).to_kind(Kind::Float).mean(Kind::Float).double_value(&[]);
            assert!((share_adjacent - p).abs() < 0.003, "P(gap 1) = {share_adjacent}");
            // The same generator state, the same mask; the gradient is the mask.
            tch::manual_seed(7);
            let xg = x.detach().set_requires_grad(true);
            let y2 = dropout(&xg, p, true);
            assert!(y2.detach().equal(&y), "not reproducible from the seed");
            y2.sum(Kind::Float).backward();
            let want = dropped.logical_not().to_kind(Kind::Float) * (1.0 / (1.0 - p));
            assert!(xg.grad().allclose(&want, 1e-6, 1e-7, false), "gradient is not the mask");
            // Drawn a few gaps at a time (the loop that the one-shot draw almost never needs):
            // the same rate, up to the end.
            let few = dropped_positions(n, p, 10, Device::Cpu);
            let (c, sd) = (few.size()[0] as f64, (n as f64 * p * (1.0 - p)).sqrt());
            assert!((c - n as f64 * p).abs() < 5.0 * sd, "{c} positions drawn 10 gaps at a time");
            let max = few.max().int64_value(&[]);
            assert!(max < n && max > n - 2000, "last position {max} of {n}");
            // Off in evaluation, and libtorch's own dropout above the sparse range.
            assert!(dropout(&x, p, false).equal(&x));
            let big = dropout(&x, 0.5, true).eq(0.0).to_kind(Kind::Float).mean(Kind::Float).double_value(&[]);
            assert!((big - 0.5).abs() < 0.01, "p = 0.5 dropped {big}");
        });
    }
}

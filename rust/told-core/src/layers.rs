//! TD-MPC2's building blocks: NormedLinear MLPs, SimNorm, and stacked ensembles.
//!
//! One [`Mlp`] type serves both single networks and ensembles: an ensemble of `E` members
//! stores every weight stacked along a leading dim (`[E, in, out]`), so the whole ensemble
//! runs as one batched matmul per layer (no loop over members). Parameters are a flat
//! list, so the same layer structure can run with other parameter sets (a detached copy,
//! Polyak targets) via [`Mlp::forward_with`].

use tch::nn::{Init, Path};
use tch::Tensor;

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

/// Mish, `x tanh(softplus(x))`, in one of two equal forms picked by whether a gradient will
/// flow. Without one (planning, search, targets): `x n / (n + 2)` with `n = e^x (e^x + 2)`
/// (tanh(ln(1 + e^x)) = n / (n + 2)), one exp and plain arithmetic, the fastest forward.
/// With one (updates): `x * tanh(softplus(x))`, whose backward runs libtorch's fused softplus
/// and tanh kernels; autograd through the arithmetic form records about twice as many ops.
/// Measured side by side on one CPU thread, inputs 256 x 256 to 1024 x 384
/// (`cargo run --release -p told-core --example mish_forms`): forward, the arithmetic form is
/// 1.05-2.4x faster than softplus-tanh and 1.6-2.4x faster than `Tensor::mish`; forward +
/// backward, softplus-tanh is 1.3-2.5x faster than the arithmetic form and 1.2-3x faster
/// than `Tensor::mish`.
/// Inputs above 20 use e^20 in the arithmetic form (there Mish(x) = x to float precision).
pub fn mish(x: &Tensor) -> Tensor {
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

/// SimNorm over the last dim `[..., d]`, groups of `group` features (d divisible by group).
pub fn simnorm(x: &Tensor, group: i64) -> Tensor {
    let shape = x.size();
    let d = *shape.last().expect("at least one dim");
    let mut grouped = shape[..shape.len() - 1].to_vec();
    grouped.extend([d / group, group]);
    x.reshape(&grouped).softmax(-1, x.kind()).reshape(&shape)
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
            h = match (self.members, h.dim()) {
                (None, 2) => b.addmm(&h, w),
                (Some(_), 3) => b.baddbmm(&h, w, 1.0, 1.0),
                _ => h.matmul(w) + b,
            };
            if s.normed {
                if s.dropout > 0.0 {
                    h = h.dropout(s.dropout, train);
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


//! The small pure functions of TD-MPC2: symlog, two-hot regression targets, soft
//! cross-entropy, the policy's log-std squashing and Gaussian log-likelihood.
//!
//! Shapes are written `[..., k]`: any leading dims, then a last dim of size k.

use tch::{Kind, Tensor};

/// The discretisation of scalar regression targets: `num_bins` bins evenly spaced over
/// `[vmin, vmax]` in symlog space (TD-MPC2 defaults: 101 bins over [-10, 10]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bins {
    pub num_bins: i64,
    pub vmin: f64,
    pub vmax: f64,
}

impl Bins {
    pub fn bin_size(&self) -> f64 {
        (self.vmax - self.vmin) / (self.num_bins - 1) as f64
    }
}

/// `sign(x) * ln(1 + |x|)`.
pub fn symlog(x: &Tensor) -> Tensor {
    x.sign() * x.abs().log1p()
}

/// The inverse of [`symlog`]: `sign(x) * (exp(|x|) - 1)`.
pub fn symexp(x: &Tensor) -> Tensor {
    x.sign() * x.abs().expm1()
}

/// Two-hot encoding of scalars `[..., 1]` -> `[..., num_bins]`: `clamp(symlog(x))` split
/// between its two neighbouring bins in proportion to its distance from each.
/// (As in TD-MPC2, the upper neighbour of the last bin wraps to bin 0 with weight 0.)
///
/// Panics unless the last dim of `x` is 1 (a `[B]` input would otherwise be scattered
/// into a single histogram of all B targets).
pub fn two_hot(x: &Tensor, bins: &Bins) -> Tensor {
    assert_eq!(x.size().last(), Some(&1), "two_hot takes scalars as [..., 1], got shape {:?}", x.size());
    let x = symlog(x).clamp(bins.vmin, bins.vmax);
    let pos = (x - bins.vmin) / bins.bin_size();
    let idx = pos.floor();
    let offset = &pos - &idx;
    let idx = idx.to_kind(Kind::Int64);
    let mut size = pos.size();
    *size.last_mut().expect("a last dim of 1") = bins.num_bins;
    let out = Tensor::zeros(&size, (pos.kind(), pos.device()));
    let upper = (&idx + 1).remainder(bins.num_bins);
    out.scatter_add(-1, &idx, &(1.0 - &offset)).scatter_add(-1, &upper, &offset)
}

/// Decodes logits `[..., num_bins]` -> scalars `[..., 1]`: symexp of the softmax-weighted bin centre.
pub fn two_hot_inv(logits: &Tensor, bins: &Bins) -> Tensor {
    let centres = Tensor::linspace(bins.vmin, bins.vmax, bins.num_bins, (logits.kind(), logits.device()));
    let p = logits.softmax(-1, logits.kind());
    // The weighted sum as a matrix-vector product: one kernel, no [..., num_bins] product.
    symexp(&p.matmul(&centres.unsqueeze(1)))
}

/// Soft cross-entropy of logits `[..., num_bins]` against the two-hot encoding of scalar
/// targets `[..., 1]`; returns `[..., 1]`.
pub fn soft_ce(logits: &Tensor, target: &Tensor, bins: &Bins) -> Tensor {
    let logp = logits.log_softmax(-1, logits.kind());
    -(two_hot(target, bins) * logp).sum_dim_intlist(-1, true, logits.kind())
}

/// Maps unbounded network outputs to log-stds in `[min, min + dif]`: `min + dif/2 (tanh(x) + 1)`.
pub fn log_std(x: &Tensor, min: f64, dif: f64) -> Tensor {
    min + 0.5 * dif * (x.tanh() + 1.0)
}

/// Log-density of `eps ~ N(0, 1)` reparameterised with `log_std`, summed over the last dim: `[..., 1]`.
pub fn gaussian_logprob(eps: &Tensor, log_std: &Tensor) -> Tensor {
    const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_8;
    let r: Tensor = eps.square() * -0.5 - log_std - HALF_LOG_2PI;
    r.sum_dim_intlist(-1, true, r.kind())
}

/// tanh-squashes the mean and the sample and corrects the log-density for the squashing.
pub fn squash(mu: &Tensor, pi: &Tensor, log_pi: &Tensor) -> (Tensor, Tensor, Tensor) {
    let mu = mu.tanh();
    let pi = pi.tanh();
    let corr: Tensor = (pi.square() * -1.0 + 1.0).relu().g_add_scalar(1e-6).log();
    let log_pi = log_pi - corr.sum_dim_intlist(-1, true, corr.kind());
    (mu, pi, log_pi)
}

//! Adam with gradient-norm clipping, on plain tensors, with its state exposed for checkpoints
//! (libtorch's optimizers in tch keep their moments out of reach, which rules out exact resumes).

use tch::Tensor;

/// Adam (Kingma & Ba) over groups of parameters with their own learning rates, as
/// `torch.optim.Adam` computes it (no weight decay, no amsgrad).
pub struct Adam {
    params: Vec<Tensor>,
    lrs: Vec<f64>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    beta1: f64,
    beta2: f64,
    eps: f64,
    /// Steps taken.
    pub step: i64,
}

impl Adam {
    /// `groups`: (parameters, learning rate) pairs.
    pub fn new(groups: Vec<(Vec<Tensor>, f64)>, eps: f64) -> Self {
        let mut params = Vec::new();
        let mut lrs = Vec::new();
        for (ps, lr) in groups {
            for p in ps {
                params.push(p);
                lrs.push(lr);
            }
        }
        let zeros = |ps: &[Tensor]| ps.iter().map(Tensor::zeros_like).collect::<Vec<_>>();
        Adam { m: zeros(&params), v: zeros(&params), params, lrs, beta1: 0.9, beta2: 0.999, eps, step: 0 }
    }

    /// Zeroes the gradients of every parameter.
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.zero_grad();
        }
    }

    /// The global L2 norm of the gradients; when above `max_norm`, scales them to it (as
    /// `torch.nn.utils.clip_grad_norm_` does). Returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        tch::no_grad(|| {
            let grads: Vec<Tensor> = self.params.iter().map(Tensor::grad).filter(Tensor::defined).collect();
            if grads.is_empty() {
                return 0.0;
            }
            let sq: Vec<Tensor> = grads.iter().map(|g| g.square().sum(g.kind())).collect();
            let norm = Tensor::stack(&sq, 0).sum(tch::Kind::Float).sqrt().double_value(&[]);
            let coef = max_norm / (norm + 1e-6);
            if coef < 1.0 {
                for mut g in grads {
                    let _ = g.g_mul_scalar_(coef);
                }
            }
            norm
        })
    }

    /// One Adam step on the current gradients.
    pub fn step(&mut self) {
        self.step += 1;
        let t = self.step as f64;
        let bc1 = 1.0 - self.beta1.powf(t);
        let bc2_sqrt = (1.0 - self.beta2.powf(t)).sqrt();
        tch::no_grad(|| {
            for i in 0..self.params.len() {
                let g = self.params[i].grad();
                if !g.defined() {
                    continue;
                }
                if fused::takes(&[&self.params[i], &g, &self.m[i], &self.v[i]]) {
                    let c = fused::Coefs { beta1: self.beta1, beta2: self.beta2, bc2_sqrt, eps: self.eps, step: self.lrs[i] / bc1 };
                    fused::adam(&self.params[i], &g, &self.m[i], &self.v[i], &c);
                    continue;
                }
                // m <- beta1 m + (1 - beta1) g and v <- beta2 v + (1 - beta2) g^2 as lerps, and
                // the step in place: 9 kernels and 3 temporaries per parameter (13 and 8 as
                // separate products and sums).
                let _ = self.m[i].lerp_(&g, 1.0 - self.beta1);
                let _ = self.v[i].lerp_(&g.square(), 1.0 - self.beta2);
                let mut denom = self.v[i].sqrt();
                let _ = denom.g_div_scalar_(bc2_sqrt).g_add_scalar_(self.eps);
                let mut update = &self.m[i] / &denom;
                let _ = update.g_mul_scalar_(self.lrs[i] / bc1);
                let _ = self.params[i].g_sub_(&update);
            }
        });
    }

    /// The parameters, in the order of [`Adam::state`]'s moments.
    pub fn params(&self) -> &[Tensor] {
        &self.params
    }

    /// The moments, for checkpoints: (first moments, second moments).
    pub fn state(&self) -> (&[Tensor], &[Tensor]) {
        (&self.m, &self.v)
    }

    /// Restores moments saved by [`Adam::state`] (same parameter order and shapes).
    pub fn load_state(&mut self, m: &[Tensor], v: &[Tensor], step: i64) {
        tch::no_grad(|| {
            for (dst, src) in self.m.iter_mut().zip(m).chain(self.v.iter_mut().zip(v)) {
                dst.copy_(src);
            }
        });
        self.step = step;
    }
}

/// Adam's step in two passes over a parameter's data (and libtorch's `sqrt` between them),
/// for contiguous f32 CPU tensors, where [`Adam::step`]'s general form runs nine libtorch
/// kernels: the same float operations in the same order with the same roundings (the lerps are
/// fused multiply-adds in libtorch's kernels as here), so the same result to the bit (a test
/// checks). The square root stays libtorch's: its vectorised `sqrt` is not the correctly
/// rounded one (it differs by an ulp in about one element in six), and a correctly rounded one
/// here would change every run's numbers.
mod fused {
    use tch::{Device, Kind, Tensor};

    pub struct Coefs {
        pub beta1: f64,
        pub beta2: f64,
        pub bc2_sqrt: f64,
        pub eps: f64,
        /// `lr / (1 - beta1^t)`.
        pub step: f64,
    }

    /// Whether every tensor is a contiguous f32 CPU tensor of the first one's size.
    pub fn takes(ts: &[&Tensor]) -> bool {
        let n = ts[0].numel();
        ts.iter().all(|t| t.device() == Device::Cpu && t.kind() == Kind::Float && t.is_contiguous() && t.numel() == n)
    }

    /// libtorch's CPU `lerp` with a scalar weight: `start + w (end - start)` for `|w| < 0.5`,
    /// else `end + (w - 1) (end - start)`, each one fused multiply-add.
    #[inline(always)]
    fn lerp(start: f32, end: f32, w: f32) -> f32 {
        if w.abs() < 0.5 { w.mul_add(end - start, start) } else { (w - 1.0).mul_add(end - start, end) }
    }

    /// The moments: `m <- lerp(m, g, 1 - beta1)`, `v <- lerp(v, g^2, 1 - beta2)`.
    #[inline(always)]
    fn moments(g: &[f32], m: &mut [f32], v: &mut [f32], w1: f32, w2: f32) {
        for ((&g, m), v) in g.iter().zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = lerp(*m, g, w1);
            *v = lerp(*v, g * g, w2);
        }
    }

    /// The step from the moments and `sqrt(v)`: `p <- p - m / (sqrt(v) / bc2_sqrt + eps) * step`.
    #[inline(always)]
    fn apply(p: &mut [f32], m: &[f32], sqrt_v: &[f32], bc2_sqrt: f32, eps: f32, step: f32) {
        for ((p, &m), &s) in p.iter_mut().zip(m).zip(sqrt_v) {
            *p -= m / (s / bc2_sqrt + eps) * step;
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn moments_fma(g: &[f32], m: &mut [f32], v: &mut [f32], w1: f32, w2: f32) {
        moments(g, m, v, w1, w2)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn apply_avx2(p: &mut [f32], m: &[f32], sqrt_v: &[f32], bc2_sqrt: f32, eps: f32, step: f32) {
        apply(p, m, sqrt_v, bc2_sqrt, eps, step)
    }

    /// The f32 data of a contiguous CPU tensor.
    ///
    /// SAFETY (for the caller): `t` is a contiguous f32 CPU tensor, and no other slice of its
    /// storage is alive while this one is.
    #[allow(unsafe_code, clippy::mut_from_ref)]
    unsafe fn data(t: &Tensor) -> &mut [f32] {
        unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, t.numel()) }
    }

    /// One step on `p` from gradient `g` and moments `m`, `v` (all checked by [`takes`]).
    pub fn adam(p: &Tensor, g: &Tensor, m: &Tensor, v: &Tensor, c: &Coefs) {
        assert!(takes(&[p, g, m, v]), "fused Adam takes contiguous f32 CPU tensors of one size");
        // Scalars as libtorch's float kernels see them.
        let (w1, w2) = ((1.0 - c.beta1) as f32, (1.0 - c.beta2) as f32);
        #[cfg(target_arch = "x86_64")]
        let fma = crate::inference::kernels::simd_width() >= 256;
        // SAFETY: `p`, `g`, `m`, `v` are contiguous f32 CPU tensors of one size (checked
        // above) with distinct storages (a parameter, its gradient, its two moments); each
        // slice is the only one of its storage while it lives.
        #[allow(unsafe_code)]
        unsafe {
            let (gs, ms, vs) = (data(g), data(m), data(v));
            #[cfg(target_arch = "x86_64")]
            if fma {
                moments_fma(gs, ms, vs, w1, w2);
            } else {
                moments(gs, ms, vs, w1, w2);
            }
            #[cfg(not(target_arch = "x86_64"))]
            moments(gs, ms, vs, w1, w2);
        }
        let sqrt_v = v.sqrt();
        let (bc2, eps, step) = (c.bc2_sqrt as f32, c.eps as f32, c.step as f32);
        // SAFETY: as above; `sqrt_v` is a new contiguous f32 CPU tensor of the same size.
        #[allow(unsafe_code)]
        unsafe {
            let (ps, ms, ss) = (data(p), data(m), data(&sqrt_v));
            #[cfg(target_arch = "x86_64")]
            if fma {
                return apply_avx2(ps, ms, ss, bc2, eps, step);
            }
            apply(ps, ms, ss, bc2, eps, step)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Kind, nn};

    #[test]
    fn adam_matches_its_closed_form_first_steps() {
        // With a constant gradient g, Adam's bias-corrected step is lr * g / (|g| + eps') each time.
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let p = vs.root().var("p", &[3], nn::Init::Const(1.0));
        let mut opt = Adam::new(vec![(vec![p.shallow_clone()], 0.1)], 1e-8);
        for k in 1..=3 {
            opt.zero_grad();
            let loss = (&p * Tensor::from_slice(&[2.0f32, -1.0, 0.5])).sum(Kind::Float);
            loss.backward();
            opt.step();
            let got = Vec::<f32>::try_from(&p).unwrap();
            let want = [1.0 - 0.1 * k as f32, 1.0 + 0.1 * k as f32, 1.0 - 0.1 * k as f32];
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 1e-5, "step {k}: {got:?} vs {want:?}");
            }
        }
    }

    /// The fused step against libtorch's nine kernels (the form `step` runs for other
    /// tensors) on random parameters, gradients and lengths with vector remainders, over
    /// several steps and two learning rates: equal to the bit.
    #[test]
    fn the_fused_step_is_libtorchs_to_the_bit() {
        let reference = |p: &Tensor, g: &Tensor, m: &Tensor, v: &Tensor, c: &fused::Coefs| {
            tch::no_grad(|| {
                let _ = m.shallow_clone().lerp_(g, 1.0 - c.beta1);
                let _ = v.shallow_clone().lerp_(&g.square(), 1.0 - c.beta2);
                let mut denom = v.sqrt();
                let _ = denom.g_div_scalar_(c.bc2_sqrt).g_add_scalar_(c.eps);
                let mut update = m / &denom;
                let _ = update.g_mul_scalar_(c.step);
                let _ = p.shallow_clone().g_sub_(&update);
            })
        };
        for (n, lr) in [(101i64, 3e-4), (65 * 256 + 3, 1e-2), (7, 0.3)] {
            let opts = (Kind::Float, tch::Device::Cpu);
            let (p0, m0, v0) = (Tensor::randn([n], opts), Tensor::randn([n], opts) * 0.1, Tensor::rand([n], opts) * 0.01);
            let (pa, ma, va) = (p0.copy(), m0.copy(), v0.copy());
            let (pb, mb, vb) = (p0.copy(), m0.copy(), v0.copy());
            for t in 1..=4 {
                let g = Tensor::randn([n], opts) * 10f64.powi(-t);
                let c = fused::Coefs { beta1: 0.9, beta2: 0.999, bc2_sqrt: (1.0 - 0.999f64.powi(t)).sqrt(), eps: 1e-8, step: lr / (1.0 - 0.9f64.powi(t)) };
                reference(&pa, &g, &ma, &va, &c);
                fused::adam(&pb, &g, &mb, &vb, &c);
            }
            assert!(ma.equal(&mb) && va.equal(&vb), "moments differ at n = {n}");
            assert!(pa.equal(&pb), "parameters differ at n = {n}: max {}", (&pa - &pb).abs().max().double_value(&[]));
            assert!(!pa.equal(&p0), "the step moved nothing");
        }
    }

    #[test]
    fn clipping_scales_the_global_norm() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let a = vs.root().var("a", &[2], nn::Init::Const(0.0));
        let b = vs.root().var("b", &[1], nn::Init::Const(0.0));
        let mut opt = Adam::new(vec![(vec![a.shallow_clone()], 0.1), (vec![b.shallow_clone()], 0.01)], 1e-8);
        let loss = (&a * Tensor::from_slice(&[3.0f32, 0.0])).sum(Kind::Float) + (&b * Tensor::from_slice(&[4.0f32])).sum(Kind::Float);
        loss.backward();
        let norm = opt.clip_grad_norm(1.0);
        assert!((norm - 5.0).abs() < 1e-5);
        let ga = Vec::<f32>::try_from(a.grad()).unwrap();
        let gb = Vec::<f32>::try_from(b.grad()).unwrap();
        assert!((ga[0] - 0.6).abs() < 1e-5 && (gb[0] - 0.8).abs() < 1e-5, "{ga:?} {gb:?}");
    }
}

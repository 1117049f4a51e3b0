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

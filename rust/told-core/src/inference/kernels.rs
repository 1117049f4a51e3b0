//! Fused CPU kernels for Mish, the elementwise op every hidden layer ends with.
//!
//! libtorch runs Mish as several kernels, each a pass over the tensor: forward
//! `x * tanh(softplus(x))` is three (softplus, tanh, multiply), its backward four more. These
//! kernels compute, in one pass over contiguous f32 data, Mish itself (no gradient), or the
//! derivative `G = mish'(x)` and the remainder `C = mish(x) - x G` (with one), so that
//! `C + x G` (one `addcmul`, which autograd records) has the value of Mish and the backward
//! of a single multiply by `G`.
//!
//! With `t = e^x`, `n = t (t + 2)` and `d = n + 2`: `tanh(softplus(x)) = n / d`, so
//! `mish(x) = x n / d` and `mish'(x) = n / d + 4 x t (t + 1) / d^2` (the sigmoid and sech^2
//! of the chain rule in terms of `t`). Above 20, `mish(x) = x` and `mish'(x) = 1` to f32
//! precision. `e^x` is a Cephes-style polynomial (within 3e-7 relative), written so the compiler
//! vectorises the loop; on x86-64 the loops are compiled for AVX-512 and for AVX2 (+ FMA)
//! as well, and the widest the CPU has is picked at run time. Large tensors are split over
//! libtorch's intra-op thread count.

/// Above this input, Mish is the identity in f32 (`e^-40` is below its resolution at 1).
const LINEAR_ABOVE: f32 = 20.0;
/// Below this input, `e^x` underflows to 0 in the polynomial's range reduction.
const EXP_MIN: f32 = -87.0;

/// `e^x` for `x` in `[EXP_MIN, LINEAR_ABOVE]`: `2^k p(r)` with `r = x - k ln 2`, `|r| <= ln2/2`
/// (Cephes `expf`, degree-5 polynomial in `r` after `1 + r`; relative error below 3e-7).
#[inline(always)]
fn exp_poly(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Round to nearest by adding 1.5 * 2^23: the sum's low mantissa bits hold k (|k| < 2^22),
    // in plain float and integer arithmetic the compiler vectorises (`floor` and `as i32`
    // would not).
    const MAGIC: f32 = 12_582_912.0;
    let kf = x * LOG2E + MAGIC;
    let k_int = kf.to_bits() as i32 - MAGIC.to_bits() as i32;
    let k = kf - MAGIC;
    let r = x - k * LN2_HI - k * LN2_LO;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let y = p * r * r + r + 1.0;
    // 2^k through the exponent bits (k >= -126 for x >= -87).
    let scale = f32::from_bits(((k_int + 127) as u32) << 23);
    y * scale
}

/// `(mish(x), mish'(x))` for one element.
#[inline(always)]
fn mish_and_grad(x: f32) -> (f32, f32) {
    let xc = x.clamp(EXP_MIN, LINEAR_ABOVE);
    let t = exp_poly(xc);
    let n = t * (t + 2.0);
    let d = n + 2.0;
    let inv = 1.0 / d;
    let w = n * inv;
    let g = w + 4.0 * x * t * (t + 1.0) * (inv * inv);
    if x > LINEAR_ABOVE { (x, 1.0) } else { (x * w, g) }
}

#[inline(always)]
fn mish_loop(x: &[f32], y: &mut [f32]) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y = mish_and_grad(x).0;
    }
}

#[inline(always)]
fn mish_inplace_loop(y: &mut [f32]) {
    for y in y.iter_mut() {
        *y = mish_and_grad(*y).0;
    }
}

#[inline(always)]
fn mish_grad_loop(x: &[f32], g: &mut [f32], c: &mut [f32]) {
    for ((g, c), &x) in g.iter_mut().zip(c.iter_mut()).zip(x) {
        let (m, d) = mish_and_grad(x);
        *g = d;
        *c = m - x * d;
    }
}

/// The widest vector units this CPU has, as the kernels use them.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, PartialEq)]
enum Simd {
    Avx512,
    Avx2,
    Baseline,
}

#[cfg(target_arch = "x86_64")]
fn simd() -> Simd {
    use std::sync::OnceLock;
    static LEVEL: OnceLock<Simd> = OnceLock::new();
    *LEVEL.get_or_init(|| {
        if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma") {
            Simd::Avx512
        } else if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            Simd::Avx2
        } else {
            Simd::Baseline
        }
    })
}

/// The widest vector units of this CPU, for other kernels (e.g. [`crate::inference::frozen`]'s) that
/// compile loops for each: 512 (AVX-512F and FMA), 256 (AVX2 and FMA) or 0 (baseline).
#[cfg(target_arch = "x86_64")]
pub fn simd_width() -> u32 {
    match simd() {
        Simd::Avx512 => 512,
        Simd::Avx2 => 256,
        Simd::Baseline => 0,
    }
}

/// The same loop compiled for AVX-512 and for AVX2 (+ FMA), picked at run time.
macro_rules! dispatch {
    ($loop:ident, $avx512:ident, $avx2:ident, ($($arg:ident: $ty:ty),*)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,avx2,fma")]
        fn $avx512($($arg: $ty),*) {
            $loop($($arg),*)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2($($arg: $ty),*) {
            $loop($($arg),*)
        }
    };
}
dispatch!(mish_loop, mish_loop_avx512, mish_loop_avx2, (x: &[f32], y: &mut [f32]));
dispatch!(mish_grad_loop, mish_grad_loop_avx512, mish_grad_loop_avx2, (x: &[f32], g: &mut [f32], c: &mut [f32]));
dispatch!(mish_inplace_loop, mish_inplace_loop_avx512, mish_inplace_loop_avx2, (y: &mut [f32]));

/// `y[i] = mish(y[i])` in place (the same values as [`mish_slice`]).
pub fn mish_inplace(y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU has the features each variant is compiled for (checked at run time).
    #[allow(unsafe_code)]
    match simd() {
        Simd::Avx512 => return unsafe { mish_inplace_loop_avx512(y) },
        Simd::Avx2 => return unsafe { mish_inplace_loop_avx2(y) },
        Simd::Baseline => {}
    }
    mish_inplace_loop(y)
}

/// `y[i] = mish(x[i])`.
pub fn mish_slice(x: &[f32], y: &mut [f32]) {
    assert_eq!(x.len(), y.len(), "mish_slice: input and output lengths differ");
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU has the features each variant is compiled for (checked at run time).
    #[allow(unsafe_code)]
    match simd() {
        Simd::Avx512 => return unsafe { mish_loop_avx512(x, y) },
        Simd::Avx2 => return unsafe { mish_loop_avx2(x, y) },
        Simd::Baseline => {}
    }
    mish_loop(x, y)
}

/// `g[i] = mish'(x[i])` and `c[i] = mish(x[i]) - x[i] g[i]`.
pub fn mish_grad_slice(x: &[f32], g: &mut [f32], c: &mut [f32]) {
    assert!(x.len() == g.len() && x.len() == c.len(), "mish_grad_slice: lengths differ");
    #[cfg(target_arch = "x86_64")]
    // SAFETY: as in `mish_slice`.
    #[allow(unsafe_code)]
    match simd() {
        Simd::Avx512 => return unsafe { mish_grad_loop_avx512(x, g, c) },
        Simd::Avx2 => return unsafe { mish_grad_loop_avx2(x, g, c) },
        Simd::Baseline => {}
    }
    mish_grad_loop(x, g, c)
}

/// Whether the fused kernels can take `x`: a CPU f32 tensor (made contiguous by the caller).
pub fn fusable(x: &tch::Tensor) -> bool {
    x.device() == tch::Device::Cpu && x.kind() == tch::Kind::Float && x.numel() > 0
}

fn assert_fusable(x: &tch::Tensor) {
    assert!(fusable(x), "the fused Mish kernels take non-empty CPU f32 tensors, not {:?} {:?} (use layers::mish, which falls back to libtorch's ops)", x.device(), x.kind());
}

/// The f32 data of a contiguous CPU tensor, to read.
///
/// SAFETY (for the caller): `t` is contiguous, f32 and on the CPU, and nothing writes to its
/// storage while the slice is alive.
#[allow(unsafe_code)]
unsafe fn data(t: &tch::Tensor) -> &[f32] {
    debug_assert!(t.is_contiguous() && t.kind() == tch::Kind::Float && t.device() == tch::Device::Cpu);
    unsafe { std::slice::from_raw_parts(t.data_ptr() as *const f32, t.numel()) }
}

/// The f32 data of a contiguous CPU tensor, to write.
///
/// SAFETY (for the caller): as [`data`], and no other slice of its storage is alive.
#[allow(unsafe_code, clippy::mut_from_ref)]
unsafe fn data_mut(t: &tch::Tensor) -> &mut [f32] {
    debug_assert!(t.is_contiguous() && t.kind() == tch::Kind::Float && t.device() == tch::Device::Cpu);
    unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, t.numel()) }
}

/// Below this many elements a kernel runs on the calling thread alone.
const PARALLEL_MIN: usize = 1 << 16;

/// Runs `f` on `threads` consecutive chunks of the same length of each slice (libtorch's
/// intra-op thread count, as its own kernels would use), or on the whole slices.
fn split<const N: usize>(x: &[f32], outs: [&mut [f32]; N], f: impl Fn(&[f32], [&mut [f32]; N]) + Sync) {
    let threads = (tch::get_num_threads().max(1) as usize).min(x.len() / PARALLEL_MIN).max(1);
    if threads == 1 {
        return f(x, outs);
    }
    let chunk = x.len().div_ceil(threads);
    let mut rest = outs;
    std::thread::scope(|s| {
        let f = &f;
        for xs in x.chunks(chunk) {
            let parts: [&mut [f32]; N] = std::array::from_fn(|j| {
                let (head, tail) = std::mem::take(&mut rest[j]).split_at_mut(xs.len());
                rest[j] = tail;
                head
            });
            s.spawn(move || f(xs, parts));
        }
    });
}

/// Mish of a CPU f32 tensor without autograd: one pass. Panics unless `x` satisfies
/// [`fusable`] (the raw data access below is only sound for such tensors).
pub fn mish_tensor(x: &tch::Tensor) -> tch::Tensor {
    assert_fusable(x);
    let x = x.contiguous();
    let y = x.empty_like();
    // SAFETY: both are fresh or contiguous f32 CPU tensors; `y` is new, so it shares no
    // storage with `x`, and `x` is only read.
    #[allow(unsafe_code)]
    unsafe {
        split(data(&x), [data_mut(&y)], |x, [y]| mish_slice(x, y));
    }
    y
}

/// Mish of a CPU f32 tensor that autograd records as `c + x g` with `g = mish'(x)` and
/// `c = mish(x) - x g` constants: the backward is one multiply by `g`. The gradient is
/// exact; a second derivative through it is not (`g` is a constant to autograd; nothing
/// here differentiates twice). Panics unless `x` satisfies [`fusable`].
pub fn mish_tensor_grad(x: &tch::Tensor) -> tch::Tensor {
    assert_fusable(x);
    let (g, c) = tch::no_grad(|| {
        let xc = x.contiguous();
        let (g, c) = (xc.empty_like(), xc.empty_like());
        // SAFETY: `g` and `c` are new contiguous f32 CPU tensors; `xc` is only read.
        #[allow(unsafe_code)]
        unsafe {
            split(data(&xc), [data_mut(&g), data_mut(&c)], |x, [g, c]| mish_grad_slice(x, g, c));
        }
        (g, c)
    });
    c.addcmul(x, &g)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind, Tensor};

    /// Inputs over the whole range that matters: dense in [-30, 30], the switch points, and
    /// extremes.
    fn inputs() -> Vec<f32> {
        let mut v: Vec<f32> = (-60_000..=60_000).map(|i| i as f32 * 5e-4).collect();
        v.extend([-1e4, -200.0, -88.0, -87.0, -86.9, -20.0, 19.999, 20.0, 20.001, 50.0, 1e4, 0.0, -0.0, 1e-30]);
        v
    }

    #[test]
    fn exp_poly_is_within_a_few_ulp_of_exp() {
        let mut worst = 0.0f64;
        for i in -87_000..=20_000 {
            let x = i as f32 * 1e-3;
            let want = (x as f64).exp();
            let rel = ((exp_poly(x) as f64 - want) / want).abs();
            worst = worst.max(rel);
        }
        assert!(worst < 3e-7, "worst relative error {worst:e}");
    }

    #[test]
    fn mish_and_its_derivative_match_f64_references() {
        let mish64 = |x: f64| x * (x.exp().ln_1p()).tanh();
        for x in inputs() {
            let (m, g) = mish_and_grad(x);
            let xd = x as f64;
            let want = mish64(xd);
            assert!((m as f64 - want).abs() <= 2e-6 * want.abs().max(1e-3), "mish({x}) = {m}, want {want}");
            // The derivative by central differences in f64, and in closed form.
            let h = 1e-6 * xd.abs().max(1.0);
            let fd = (mish64(xd + h) - mish64(xd - h)) / (2.0 * h);
            let sp = xd.exp().ln_1p();
            let sig = 1.0 / (1.0 + (-xd).exp());
            let closed = sp.tanh() + xd * (1.0 - sp.tanh().powi(2)) * sig;
            assert!((closed - fd).abs() < 1e-5 * fd.abs().max(1.0), "reference disagrees at {x}");
            // Relative, with an absolute floor where mish' crosses zero (near -1.19, the two
            // terms of order 0.3 cancel in f32 as in libtorch's form).
            assert!((g as f64 - closed).abs() <= 4e-6 * closed.abs() + 1e-7, "mish'({x}) = {g}, want {closed}");
        }
        assert!(mish_and_grad(f32::NAN).0.is_nan());
    }

    /// Every variant this CPU can run: the portable loops, and the AVX2 and AVX-512 builds of
    /// them where the CPU has those units.
    #[allow(clippy::type_complexity)]
    fn variants() -> Vec<(&'static str, fn(&[f32], &mut [f32]), fn(&[f32], &mut [f32], &mut [f32]))> {
        let mut v: Vec<(&'static str, fn(&[f32], &mut [f32]), fn(&[f32], &mut [f32], &mut [f32]))> =
            vec![("portable", mish_loop, mish_grad_loop), ("dispatched", mish_slice, mish_grad_slice)];
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        {
            // SAFETY: each is only added when the CPU has its features.
            if simd() != Simd::Baseline {
                v.push(("avx2", |x, y| unsafe { mish_loop_avx2(x, y) }, |x, g, c| unsafe { mish_grad_loop_avx2(x, g, c) }));
            }
            if simd() == Simd::Avx512 {
                v.push(("avx512", |x, y| unsafe { mish_loop_avx512(x, y) }, |x, g, c| unsafe { mish_grad_loop_avx512(x, g, c) }));
            }
        }
        v
    }

    #[test]
    fn every_variant_equals_the_scalar_form() {
        // Lengths that leave remainders after any vector width.
        let mut x = inputs();
        x.truncate(x.len() - 3);
        for (name, fwd, grad) in variants() {
            let (mut y, mut g, mut c) = (vec![0.0; x.len()], vec![0.0; x.len()], vec![0.0; x.len()]);
            fwd(&x, &mut y);
            grad(&x, &mut g, &mut c);
            for i in 0..x.len() {
                let (m, d) = mish_and_grad(x[i]);
                // FMA contraction in the vector builds may change the last bit.
                let close = |a: f32, b: f32| (a - b).abs() <= 4e-7 * a.abs().max(b.abs()) + 1e-30;
                assert!(close(y[i], m), "{name}: mish({}) = {} vs {m}", x[i], y[i]);
                assert!(close(g[i], d) || (g[i] - d).abs() < 1e-7, "{name}: mish'({}) = {} vs {d}", x[i], g[i]);
                // c + x g gives back Mish.
                assert!((c[i] + x[i] * g[i] - m).abs() <= 1e-6 * m.abs().max(1.0), "{name}: c + x g at {}", x[i]);
            }
        }
    }

    #[test]
    fn in_place_mish_is_the_out_of_place_one_to_the_bit() {
        let x = inputs();
        let mut want = vec![0.0; x.len()];
        mish_slice(&x, &mut want);
        let mut y = x.clone();
        mish_inplace(&mut y);
        assert!(y.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())));
        assert!(y.iter().zip(&x).any(|(a, b)| a != b), "nothing changed");
    }

    #[test]
    fn split_over_threads_gives_the_same_result() {
        crate::test_util::in_own_process("inference::kernels::tests::split_over_threads_gives_the_same_result", || {
            // Not a multiple of the chunk, so the last chunk is shorter.
            let n = 3 * PARALLEL_MIN as i64 + 5;
            let x = (Tensor::arange(n, (Kind::Float, Device::Cpu)) * 1e-4 - 10.0).set_requires_grad(true);
            let run = || {
                let y = tch::no_grad(|| mish_tensor(&x));
                let z = mish_tensor_grad(&x);
                let g = Tensor::run_backward(&[z.sum(Kind::Float)], &[&x], false, false);
                (y, z.detach(), g[0].shallow_clone())
            };
            tch::set_num_threads(1);
            let one = run();
            tch::set_num_threads(3);
            let three = run();
            assert!(one.0.equal(&three.0) && one.1.equal(&three.1) && one.2.equal(&three.2));
            // And the values are Mish's.
            let want = tch::no_grad(|| &x * x.softplus().tanh());
            assert!((&three.0 - &want).abs().max().double_value(&[]) < 1e-5);
        });
    }

    #[test]
    fn tensor_forms_match_libtorch_values_and_gradients() {
        let x0 = Tensor::from_slice(&inputs()).reshape([-1, 7]);
        // A non-contiguous view goes through too.
        let x = x0.transpose(0, 1).set_requires_grad(true);
        let want = &x * x.softplus().tanh();
        let got = mish_tensor_grad(&x);
        let plain = tch::no_grad(|| mish_tensor(&x));
        assert_eq!(got.size(), x.size());
        let tol = |a: &Tensor, b: &Tensor, rtol: f64| {
            let err = (a - b).abs() - b.abs() * rtol;
            err.max().double_value(&[])
        };
        assert!(tol(&got, &want, 3e-6) <= 1e-6, "with grad");
        assert!(tol(&plain, &want, 3e-6) <= 1e-6, "no grad");
        // A fixed upstream gradient (no draw from libtorch's generator, which other tests
        // share).
        let gy = Tensor::arange(x.numel() as i64, (Kind::Float, Device::Cpu)).sin().reshape(x.size());
        let gw = Tensor::run_backward(&[(&want * &gy).sum(Kind::Float)], &[&x], true, false);
        let gg = Tensor::run_backward(&[(&got * &gy).sum(Kind::Float)], &[&x], true, false);
        assert!(tol(&gg[0], &gw[0], 1e-5) <= 1e-5, "gradients differ");
        // Tensors the raw kernels cannot read are refused, not read.
        let f64x = Tensor::zeros([3], (Kind::Double, Device::Cpu));
        assert!(std::panic::catch_unwind(|| mish_tensor(&f64x)).is_err());
        assert!(std::panic::catch_unwind(|| mish_tensor_grad(&f64x)).is_err());
    }
}

//! Times the forms of Mish side by side on one CPU thread, forward alone (no gradient) and
//! forward + backward, and checks that their gradients agree: the measurement behind
//! `told_core::layers::mish` (`fused` is what it runs on CPU f32 tensors).
//! Run: `cargo run --release -p told-core --example mish_forms`.

use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// The arithmetic form (`layers::mish` without a gradient).
fn custom(x: &Tensor) -> Tensor {
    let t = x.clamp_max(20.0).exp();
    let n = &t * (&t + 2.0);
    x * &n / (n + 2.0)
}
/// The form `layers::mish` takes with a gradient.
fn sptanh(x: &Tensor) -> Tensor {
    x * x.softplus().tanh()
}
fn native(x: &Tensor) -> Tensor {
    x.mish()
}
/// The fused CPU kernels (`layers::mish` on CPU f32 tensors).
fn fused(x: &Tensor) -> Tensor {
    told_core::layers::mish(x)
}

fn main() {
    tch::set_num_threads(1);
    type Form = (&'static str, fn(&Tensor) -> Tensor);
    let fs: [Form; 4] = [
        ("custom", custom),
        ("softplus_tanh", sptanh),
        ("native", native),
        ("fused", fused),
    ];
    for &(rows, cols) in &[(768i64, 384i64), (1024, 384), (2048, 384), (256, 256)] {
        let x0 = Tensor::randn([rows, cols], (Kind::Float, Device::Cpu)) * 3.0;
        let g = Tensor::randn([rows, cols], (Kind::Float, Device::Cpu));
        for round in 0..2 {
            for (name, f) in fs.iter() {
                let n = 300;
                let t0 = Instant::now();
                for _ in 0..n {
                    let _y = tch::no_grad(|| f(&x0));
                }
                let fwd = t0.elapsed().as_secs_f64() / n as f64 * 1e6;
                let t0 = Instant::now();
                for _ in 0..n {
                    let x = x0.detach().set_requires_grad(true);
                    let y = f(&x);
                    (y * &g).sum(Kind::Float).backward();
                }
                let fb = t0.elapsed().as_secs_f64() / n as f64 * 1e6;
                if round == 1 {
                    println!("{rows}x{cols} {name:<14} fwd {fwd:8.1} us  fwd+bwd {fb:8.1} us");
                }
            }
        }
        // agreement
        let x = x0.detach().set_requires_grad(true);
        (custom(&x) * &g).sum(Kind::Float).backward();
        let ga = x.grad().copy();
        let x = x0.detach().set_requires_grad(true);
        (sptanh(&x) * &g).sum(Kind::Float).backward();
        let gb = x.grad().copy();
        let x = x0.detach().set_requires_grad(true);
        (fused(&x) * &g).sum(Kind::Float).backward();
        let gc = x.grad().copy();
        println!(
            "  max |grad diff| vs softplus_tanh: custom {:.2e}, fused {:.2e}",
            (&ga - &gb).abs().max().double_value(&[]),
            (&gc - &gb).abs().max().double_value(&[])
        );
    }
}

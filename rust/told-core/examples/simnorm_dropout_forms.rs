//! Times two layer pieces in the forms `told_core::layers` chooses between, on one CPU
//! thread, forward alone and forward + backward: SimNorm as libtorch's softmax over groups of
//! 8 against the softmax written out (`layers::simnorm`), and libtorch's dropout against
//! `layers::dropout` (dropped positions drawn as geometric gaps) at TD-MPC2's Q dropout rate.
//! Run: `cargo run --release -p told-core --example simnorm_dropout_forms`.

use std::time::Instant;
use tch::{Device, Kind, Tensor};
use told_core::layers::{dropout, simnorm};

fn softmax_form(x: &Tensor, group: i64) -> Tensor {
    let (rows, d) = (x.size()[0], x.size()[1]);
    x.reshape([rows, d / group, group]).softmax(-1, Kind::Float).reshape([rows, d])
}

fn time(f: &dyn Fn() -> Tensor, n: usize) -> f64 {
    let _ = f();
    let t0 = Instant::now();
    for _ in 0..n {
        let _ = f();
    }
    t0.elapsed().as_secs_f64() / n as f64 * 1e6
}

fn simnorm_forms() {
    let forms: [(&str, fn(&Tensor, i64) -> Tensor); 2] = [("softmax", softmax_form), ("written out", simnorm)];
    // MPPI chunks (128 x 64), an evaluation step's rows (1,280 x 64), size 1's rollout and
    // encoder rows (768 and 1,024 x 128).
    for &(rows, d) in &[(128i64, 64i64), (1280, 64), (768, 128), (1024, 128)] {
        let x = Tensor::randn([rows, d], (Kind::Float, Device::Cpu)) * 3.0;
        let g = Tensor::randn([rows, d], (Kind::Float, Device::Cpu));
        for (name, f) in forms.iter() {
            let fwd = time(&|| tch::no_grad(|| f(&x, 8)), 500);
            let fb = time(
                &|| {
                    let xg = x.detach().set_requires_grad(true);
                    (f(&xg, 8) * &g).sum(Kind::Float).backward();
                    xg.grad()
                },
                200,
            );
            println!("{rows:>5}x{d:<4} {name:<12} fwd {fwd:8.1} us  fwd+bwd {fb:8.1} us");
        }
        let diff = (softmax_form(&x, 8) - tch::no_grad(|| simnorm(&x, 8))).abs().max().double_value(&[]);
        println!("  max |difference| {diff:.1e}");
    }
}

fn dropout_forms() {
    let p = 0.01;
    let forms: [(&str, fn(&Tensor, f64) -> Tensor); 2] =
        [("libtorch", |x, p| x.dropout(p, true)), ("geometric gaps", |x, p| dropout(x, p, true))];
    // The Q ensemble's first layer: cpu preset (2 x 192 x 256), size 1 (2 x 768 and
    // 2 x 1,024 x 384).
    for shape in [[2i64, 192, 256], [2, 768, 384], [2, 1024, 384]] {
        let x = Tensor::randn(shape, (Kind::Float, Device::Cpu));
        let g = Tensor::randn(shape, (Kind::Float, Device::Cpu));
        for (name, f) in forms.iter() {
            let fwd = time(&|| tch::no_grad(|| f(&x, p)), 100);
            let fb = time(
                &|| {
                    let xg = x.detach().set_requires_grad(true);
                    (f(&xg, p) * &g).sum(Kind::Float).backward();
                    xg.grad()
                },
                100,
            );
            let share = tch::no_grad(|| f(&x, p)).eq(0.0).to_kind(Kind::Float).mean(Kind::Float).double_value(&[]);
            println!("{shape:?} {name:<15} fwd {fwd:8.1} us  fwd+bwd {fb:8.1} us  dropped {share:.4}");
        }
    }
}

fn main() {
    tch::set_num_threads(1);
    simnorm_forms();
    dropout_forms();
}

//! The frozen plain-Rust MLP against libtorch's, forward, no gradient, one thread, at the cpu
//! preset's dynamics network (65 -> 256 -> 256 -> 64) for 8 to 1,280 rows: whether MPPI's
//! model calls (128 rows a chunk) would gain from the plain-Rust path the search uses at 1-10
//! rows. Run: `cargo run --release -p told-core --example frozen_rows`.

use std::time::Instant;
use tch::{Device, Kind, Tensor};
use told_core::config::Config;
use told_core::inference::frozen::DenseMlp;
use told_core::world_model::WorldModel;

fn main() {
    tch::set_num_threads(1);
    let cfg = Config::preset("cpu").expect("the cpu preset");
    let m = WorldModel::new(&cfg, 3, 1, false, Device::Cpu);
    let frozen = DenseMlp::from_mlp(&m.dynamics, None);
    println!("{:>6} {:>12} {:>12} {:>8}", "rows", "libtorch ms", "frozen ms", "ratio");
    for n in [8i64, 32, 128, 256, 1280] {
        let x = Tensor::randn([n, 65], (Kind::Float, Device::Cpu));
        let xv = Vec::<f32>::try_from(x.view([-1])).expect("floats");
        let k = 200;
        let time = |f: &dyn Fn()| {
            f();
            let t0 = Instant::now();
            for _ in 0..k {
                f();
            }
            t0.elapsed().as_secs_f64() / k as f64 * 1e3
        };
        let a = time(&|| {
            let _ = tch::no_grad(|| m.dynamics.forward(&x, false));
        });
        let b = time(&|| {
            let _ = frozen.forward(&xv, n as usize);
        });
        println!("{n:>6} {a:>12.3} {b:>12.3} {:>7.2}x", b / a);
    }
}

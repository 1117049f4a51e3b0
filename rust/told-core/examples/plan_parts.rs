//! Times the model calls MPPI makes (dynamics, reward, policy sample, averaged Q) at the CPU
//! preset's sizes, one thread, for batches of 64 to 1,280 rows: the measurement behind
//! `planner::mppi::CPU_CHUNK_ROWS`. Run: `cargo run --release -p told-core --example plan_parts`.

use std::time::Instant;
use tch::{Device, Kind, Tensor};
use told_core::config::Config;
use told_core::planner::LatentModel;
use told_core::world_model::WorldModel;

fn main() {
    tch::set_num_threads(1);
    let cfg = Config::preset("cpu").expect("the cpu preset");
    let m = WorldModel::new(&cfg, 3, 1, false, Device::Cpu);
    println!("{:>6} {:<10} {:>10} {:>14}", "rows", "call", "ms", "ms / 128 rows");
    for n in [64i64, 128, 256, 384, 512, 1280] {
        let z = tch::no_grad(|| m.encode(&Tensor::randn([n, 3], (Kind::Float, Device::Cpu))));
        let a = Tensor::rand([n, 1], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
        let time = |name: &str, f: &dyn Fn() -> Tensor| {
            let _ = tch::no_grad(f); // warm-up
            let k = 100;
            let t0 = Instant::now();
            for _ in 0..k {
                let _ = tch::no_grad(f);
            }
            let ms = t0.elapsed().as_secs_f64() / k as f64 * 1e3;
            println!("{n:>6} {name:<10} {ms:>10.3} {:>14.3}", ms * 128.0 / n as f64);
        };
        time("next", &|| LatentModel::next(&m, &z, &a));
        time("reward", &|| LatentModel::reward(&m, &z, &a));
        time("pi_sample", &|| LatentModel::pi_sample(&m, &z));
        time("q_avg", &|| LatentModel::q_avg(&m, &z, &a));
    }
}

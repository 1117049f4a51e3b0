use std::time::Instant;
use tch::{Kind, Tensor, Device};
use told_core::config::Config;
use told_core::world_model::WorldModel;
use told_core::planner::LatentModel;
fn main() {
    tch::set_num_threads(1);
    let cfg = Config::preset("cpu").unwrap();
    let m = WorldModel::new(&cfg, 3, 1, false, Device::Cpu);
    for n in [64i64, 128, 256, 384, 512, 1280] {
        let z = tch::no_grad(|| m.encode(&Tensor::randn([n, 3], (Kind::Float, Device::Cpu))));
        let a = Tensor::rand([n, 1], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
        let t = |name: &str, f: &dyn Fn() -> Tensor| {
            let _ = tch::no_grad(f);
            let k = 100;
            let t0 = Instant::now();
            for _ in 0..k { let _ = tch::no_grad(f); }
            println!("n={n:5} {name:<12} {:8.3} ms", t0.elapsed().as_secs_f64() / k as f64 * 1e3);
        };
        t("next", &|| LatentModel::next(&m, &z, &a));
        t("reward", &|| LatentModel::reward(&m, &z, &a));
        t("pi_sample", &|| LatentModel::pi_sample(&m, &z));
        t("q_avg", &|| LatentModel::q_avg(&m, &z, &a));
        t("cat", &|| Tensor::cat(&[&z, &a], -1));
        t("mish256", &|| told_core::layers::mish(&Tensor::zeros([n, 256], (Kind::Float, Device::Cpu))));
    }
}

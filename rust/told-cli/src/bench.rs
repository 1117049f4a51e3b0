//! `told bench envs`: native env steps/s against gymnasium's own, side by side in one run.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use told_core::planner::mcts;

use anyhow::{Context, bail};
use rand::SeedableRng;
use serde_json::{Value, json};
use told_core::agent::sample_space;
use told_envs::{Action, EnvOptions};

/// Times gymnasium on the same ids with the same number of pre-drawn random actions.
const GYM_TIMER: &str = r#"
import json, sys, time
import gymnasium as gym
ids, steps = json.loads(sys.argv[1]), int(sys.argv[2])
out = {}
for env_id in ids:
    env = gym.make(env_id)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    out[env_id] = steps / (time.perf_counter() - t0)
print(json.dumps(out))
"#;


pub fn envs(steps: u64, out: &Path, python: Option<PathBuf>) -> anyhow::Result<()> {
    if steps == 0 {
        bail!("--steps must be at least 1");
    }
    let ids: Vec<&str> = told_envs::native::IDS.to_vec();
    let mut native = serde_json::Map::new();
    for id in &ids {
        let mut env = told_envs::make(id, &EnvOptions::default())?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let actions: Vec<Action> = (0..steps).map(|_| sample_space(env.action_space(), &mut rng)).collect();
        env.reset(Some(0))?;
        let t0 = Instant::now();
        for a in &actions {
            let s = env.step(a)?;
            if s.terminated || s.truncated {
                env.reset(None)?;
            }
        }
        let rate = steps as f64 / t0.elapsed().as_secs_f64();
        eprintln!("native    {id:<26} {rate:>12.0} steps/s");
        native.insert(id.to_string(), json!(rate));
    }
    let py = python.unwrap_or_else(told_envs::pyscript::project_python);
    eprintln!("gymnasium (timing with {}) ...", py.display());
    let output = std::process::Command::new(&py)
        .args(["-c", GYM_TIMER, &serde_json::to_string(&ids)?, &steps.min(50_000).to_string()])
        .output()
        .with_context(|| format!("running {} (run scripts/bootstrap.sh, then eval \"$(scripts/bootstrap.sh --env)\")", py.display()))?;
    if !output.status.success() {
        bail!("the gymnasium timer failed (is gymnasium installed? run scripts/bootstrap.sh):\n{}", String::from_utf8_lossy(&output.stderr));
    }
    let gym: Value = serde_json::from_slice(&output.stdout).context("parsing the gymnasium timer's output")?;
    let mut rows = Vec::new();
    println!("{:<26} {:>14} {:>14} {:>8}", "env", "native/s", "gymnasium/s", "ratio");
    for id in &ids {
        let n = native[*id].as_f64().unwrap_or(f64::NAN);
        let g = gym[*id].as_f64().unwrap_or(f64::NAN);
        println!("{id:<26} {n:>14.0} {g:>14.0} {:>7.1}x", n / g);
        rows.push(json!({"env": id, "native_steps_per_s": n, "gymnasium_steps_per_s": g, "ratio": n / g}));
    }
    let report = json!({
        "benchmark": "env steps per second, random actions, one thread, native Rust vs gymnasium.make (with its default wrappers)",
        "steps_native": steps, "steps_gymnasium": steps.min(50_000),
        "results": rows,
    });
    write_report(out, report)
}

/// Evaluation episodes planned together in the `mppi_eval_step_ms` figure (SPEC §4's default).
const EVAL_ROOTS: usize = 10;

/// `told bench tdmpc2`: updates per second and milliseconds per action (MPPI and policy
/// alone; MPPI also for one evaluation step of [`EVAL_ROOTS`] episodes) for model sizes 1
/// and 5 and the CPU preset, on Pendulum-sized inputs, with the machine's 512-wide fp32
/// matmul rate measured in the same run.
pub fn tdmpc2(presets: &[String], updates: usize, actions: usize, threads: i32, out: &Path) -> anyhow::Result<()> {
    use told_core::agent::{Agent, TdMpc2, Transition};
    use told_core::config::{Config, Resolved, Task};
    tch::set_num_threads(1);
    let gflops = matmul_gflops();
    eprintln!("512x512 fp32 matmul, 1 thread: {gflops:.1} GFLOP/s");
    tch::set_num_threads(threads.max(1));
    let mut rows = Vec::new();
    for preset in presets {
        let cfg = Config::for_run(preset, &["seed_steps=0", "mpc=true"], None)?;
        let (obs_dim, action_dim) = (3usize, 1usize);
        let task = Task { obs_dim, action_dim, discrete: false, episode_length: 200 };
        let mut agent = TdMpc2::new(Resolved::new(cfg.clone(), task)?, 0, tch::Device::Cpu)?;
        // Fill the buffer with a random episode so updates can sample.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut obs: Vec<f32> = vec![0.0; obs_dim];
        for t in 0..400 {
            let next: Vec<f32> = (0..obs_dim).map(|_| rand::Rng::random::<f32>(&mut rng)).collect();
            let a = Action::Continuous(vec![rand::Rng::random::<f32>(&mut rng) * 2.0 - 1.0]);
            agent.observe(&Transition { obs: &obs, action: &a, reward: -1.0, next_obs: &next, terminated: false, truncated: t % 200 == 199 })?;
            obs = next;
        }
        let time = |f: &mut dyn FnMut() -> anyhow::Result<()>, n: usize| -> anyhow::Result<f64> {
            f()?; // warm-up
            let t0 = Instant::now();
            for _ in 0..n {
                f()?;
            }
            Ok(t0.elapsed().as_secs_f64() / n as f64)
        };
        let upd = time(&mut || agent.update_once().map(|_| ()).map_err(Into::into), updates)?;
        let o = obs.clone();
        let mppi = time(&mut || { let _ = agent.plan(&[&o], &[false], false); Ok(()) }, actions)?;
        // One evaluation step: the plans of 10 evaluation episodes in one batched call.
        let roots: Vec<&[f32]> = vec![o.as_slice(); EVAL_ROOTS];
        let mppi_eval = time(&mut || { let _ = agent.plan(&roots, &[false; EVAL_ROOTS], true); Ok(()) }, actions)?;
        let pol = time(&mut || { let _ = agent.prior(&[&o], false); Ok(()) }, actions * 10)?;
        eprintln!(
            "preset {preset:<6} params {:>9}  update {:>8.1} ms ({:.1}/s)  MPPI action {:>7.1} ms ({EVAL_ROOTS} roots: {:>7.1} ms)  policy action {:>6.2} ms",
            agent.learner().model().num_params(), upd * 1e3, 1.0 / upd, mppi * 1e3, mppi_eval * 1e3, pol * 1e3
        );
        // Each figure also in units of one 512x512x512 fp32 matmul at the rate measured above,
        // which compares across machines (the official code's figures were taken at ~50 GFLOP/s).
        let unit_ms = 2.0 * 512f64.powi(3) / (gflops * 1e9) * 1e3;
        rows.push(json!({
            "preset": preset, "model_size": cfg.model_size, "num_params": agent.learner().model().num_params(),
            "update_ms": upd * 1e3, "updates_per_s": 1.0 / upd, "mppi_action_ms": mppi * 1e3, "policy_action_ms": pol * 1e3,
            "mppi_eval_step_ms": mppi_eval * 1e3, "eval_roots": EVAL_ROOTS,
            "update_in_matmul_units": upd * 1e3 / unit_ms, "mppi_action_in_matmul_units": mppi * 1e3 / unit_ms,
            "num_samples": cfg.num_samples, "iterations": cfg.iterations, "horizon": cfg.horizon, "batch_size": cfg.batch_size,
        }));
    }
    let report = json!({
        "benchmark": "TD-MPC2 on Pendulum-sized inputs (obs 3, action 1), CPU",
        "threads": threads, "omp_wait_policy": std::env::var("OMP_WAIT_POLICY").ok(),
        "matmul_512_gflops": gflops, "updates_timed": updates, "actions_timed": actions,
        "official_pytorch_single_thread": {
            "note": "nicklashansen/tdmpc2 measured on this machine type, one thread (the figures of the project's targets); ~50 GFLOP/s matmul, so one unit = 5.37 ms",
            "size_1": {"update_ms": 230, "mppi_action_ms": 330, "update_in_matmul_units": 42.8, "mppi_action_in_matmul_units": 61.4},
            "size_5": {"update_ms": 840, "mppi_action_ms": 860, "update_in_matmul_units": 156.4, "mppi_action_in_matmul_units": 160.1},
        },
        "results": rows,
    });
    write_report(out, report)
}

/// GFLOP/s of a 512x512 by 512x512 fp32 matmul on the current libtorch thread setting.
pub fn matmul_gflops() -> f64 {
    let a = tch::Tensor::randn([512, 512], (tch::Kind::Float, tch::Device::Cpu));
    let b = tch::Tensor::randn([512, 512], (tch::Kind::Float, tch::Device::Cpu));
    let _ = a.matmul(&b);
    let n = 50;
    let t0 = Instant::now();
    for _ in 0..n {
        let _ = a.matmul(&b);
    }
    2.0 * 512f64.powi(3) * n as f64 / t0.elapsed().as_secs_f64() / 1e9
}

/// `told bench told-zero`: search throughput, side by side the two ways LightZero's C++ tree
/// is quoted: the tree operations alone (a table model read in place, no tensors; also with
/// the latents kept in a tensor, as the libtorch search keeps them, and the model's time
/// taken out), and with a latent-128 MLP world model on one thread, frozen into plain Rust
/// (what TOLD-ZERO searches with on the CPU) and in libtorch. Root-simulations per second
/// (one per root per simulation).
pub fn told_zero(roots: usize, simulations: usize, actions: usize, searches: usize, out: &Path) -> anyhow::Result<()> {
    use told_core::config::{Config, Resolved, Task};
    use told_core::world_model::WorldModel;
    tch::set_num_threads(1);
    let mut rows = Vec::new();
    for name in ["puct", "gumbel"] {
        // The zero preset's search with a latent-128 model.
        let set = [format!("search={name}"), format!("simulations={simulations}"), "enc_dim=128".into(), "mlp_dim=128".into(), "latent_dim=128".into()];
        let cfg = Config::for_run("zero", &set, None)?;
        let task = Task { obs_dim: 4, action_dim: actions, discrete: true, episode_length: 500 };
        let scfg = Resolved::new(cfg.clone(), task)?.search();
        let tree = bench_tree_ops(roots, simulations, actions, searches, scfg.kind);
        let model = WorldModel::new(&cfg, 4, actions as i64, true, tch::Device::Cpu);
        let obs = tch::Tensor::randn([roots as i64, 4], (tch::Kind::Float, tch::Device::Cpu));
        let z = tch::no_grad(|| model.encode(&obs));
        let _ = tch::no_grad(|| mcts::search(&model, &z, &scfg, None, None));
        let t0 = Instant::now();
        for _ in 0..searches {
            let _ = tch::no_grad(|| mcts::search(&model, &z, &scfg, None, None));
        }
        let with_model = (roots * simulations * searches) as f64 / t0.elapsed().as_secs_f64();
        // The same model frozen into plain Rust (what TOLD-ZERO searches with on the CPU).
        let frozen = told_core::inference::FrozenModel::new(&model);
        let zf = Vec::<f32>::try_from(z.contiguous().view([-1]))?;
        let _ = mcts::search_frozen(&frozen, &zf, &scfg, None, None);
        let t0 = Instant::now();
        for _ in 0..searches {
            let _ = mcts::search_frozen(&frozen, &zf, &scfg, None, None);
        }
        let with_frozen = (roots * simulations * searches) as f64 / t0.elapsed().as_secs_f64();
        eprintln!(
            "{name:<6} {roots} roots x {simulations} sims, {actions} actions: tree ops alone {:>9.0} sims/s ({:>7.0} with tensor latents); with the latent-128 MLP model {:>6.0} sims/s frozen, {:>6.0} libtorch",
            tree.tree_only_sims_per_sec, tree.tree_sims_per_sec, with_frozen, with_model
        );
        rows.push(json!({
            "search": name,
            "tree_ops_sims_per_s": tree.tree_only_sims_per_sec,
            "tensor_latents_tree_ops_sims_per_s": tree.tree_sims_per_sec,
            "table_model_sims_per_s": tree.sims_per_sec,
            "frozen_mlp_model_sims_per_s": with_frozen,
            "libtorch_mlp_model_sims_per_s": with_model,
        }));
    }
    let report = json!({
        "benchmark": "TOLD-ZERO tree search throughput, root-simulations per second, CPU, 1 libtorch thread",
        "roots": roots, "simulations": simulations, "actions": actions, "searches": searches,
        "lightzero_reference": {"tree_ops_sims_per_s": 780000, "with_latent128_mlp_torch_sims_per_s": 15000, "note": "LightZero's compiled C++ tree, measured on this machine (the figures of the project's targets)"},
        "results": rows,
    });
    write_report(out, report)
}

/// Writes a benchmark report (with the machine, git revision and time added) atomically.
fn write_report(out: &Path, mut report: Value) -> anyhow::Result<()> {
    report["machine"] = told_core::results::machine_info();
    report["git_revision"] = json!(told_core::results::git_revision());
    report["time"] = json!(told_core::results::now_rfc3339());
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    told_core::results::write_atomic(out, serde_json::to_string_pretty(&report)?.as_bytes())?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// Throughput of one configuration of [`bench_tree_ops`].
#[derive(Clone, Debug, PartialEq)]
struct TreeOpsBench {
    num_roots: usize,
    num_simulations: usize,
    num_actions: usize,
    searches: usize,
    /// Wall time of all searches.
    total: Duration,
    /// Of which inside the table model's calls.
    model: Duration,
    /// Root-simulations (one per root per simulation) per second, model included.
    sims_per_sec: f64,
    /// Root-simulations per second of everything but the model calls: selection, backup,
    /// latent gathers and writes, copies to the CPU.
    tree_sims_per_sec: f64,
    /// Root-simulations per second of the same searches without tensors
    /// ([`search_table`]): selection, expansion and backup, and reading the tables.
    tree_only_sims_per_sec: f64,
}

/// Times `searches` pUCT searches (after one warm-up) of `num_roots` roots with
/// `num_simulations` simulations over a random 64-state table model with `num_actions`
/// actions, on the CPU, and separates the time inside the model from the rest.
fn bench_tree_ops(
    num_roots: usize,
    num_simulations: usize,
    num_actions: usize,
    searches: usize,
    kind: mcts::SearchKind,
) -> TreeOpsBench {
    let model = mcts::TableModel::random(64, num_actions, 0);
    let roots: Vec<i64> = (0..num_roots as i64).map(|i| i % 64).collect();
    let z = model.latents(&roots);
    let cfg = mcts::SearchConfig { num_simulations, kind, ..mcts::SearchConfig::MUZERO };
    let _ = mcts::search(&model, &z, &cfg, None, None);
    let m0 = model.model_time();
    let t0 = Instant::now();
    for _ in 0..searches {
        let _ = mcts::search(&model, &z, &cfg, None, None);
    }
    let total = t0.elapsed();
    let model_dt = model.model_time() - m0;
    let sims = (searches * num_roots * num_simulations) as f64;
    let states: Vec<usize> = roots.iter().map(|&s| s as usize).collect();
    let _ = mcts::search_table(&model, &states, &cfg, None, None);
    let t1 = Instant::now();
    for _ in 0..searches {
        let _ = mcts::search_table(&model, &states, &cfg, None, None);
    }
    let tree_only = sims / t1.elapsed().as_secs_f64();
    TreeOpsBench {
        num_roots,
        num_simulations,
        num_actions,
        searches,
        total,
        model: model_dt,
        sims_per_sec: sims / total.as_secs_f64(),
        tree_sims_per_sec: sims / (total.saturating_sub(model_dt)).as_secs_f64().max(1e-12),
        tree_only_sims_per_sec: tree_only,
    }
}

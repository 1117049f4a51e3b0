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
pub fn tdmpc2(presets: &[String], updates: usize, actions: usize, threads: i32, set: &[String], official_src: Option<&Path>, out: &Path) -> anyhow::Result<()> {
    use told_core::agent::{Agent, TdMpc2, Transition};
    use told_core::config::{Config, Resolved, Task};
    if let Some(src) = official_src
        && !src.join("tdmpc2").join("tdmpc2.py").is_file()
    {
        bail!("--official-src {}: not a checkout of nicklashansen/tdmpc2 (no tdmpc2/tdmpc2.py); git clone https://github.com/nicklashansen/tdmpc2 and pass its folder", src.display());
    }
    tch::set_num_threads(1);
    let gflops = matmul_gflops();
    eprintln!("512x512 fp32 matmul, 1 thread: {gflops:.1} GFLOP/s");
    tch::set_num_threads(threads.max(1));
    let mut rows = Vec::new();
    // Each preset's agent and root observation, kept for the second timing beside the official code.
    let mut kept: Vec<(TdMpc2, Vec<f32>, Config)> = Vec::new();
    for preset in presets {
        let mut overrides = vec!["seed_steps=0".to_string(), "mpc=true".to_string()];
        overrides.extend(set.iter().cloned());
        let cfg = Config::for_run(preset, &overrides, None)?;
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
        let upd = timed(updates, &mut || agent.update_once().map(|_| ()).map_err(Into::into))?;
        let o = obs.clone();
        let mppi = timed(actions, &mut || { let _ = agent.plan(&[&o], &[false], false); Ok(()) })?;
        // One evaluation step: the plans of 10 evaluation episodes in one batched call.
        let roots: Vec<&[f32]> = vec![o.as_slice(); EVAL_ROOTS];
        let mppi_eval = timed(actions, &mut || { let _ = agent.plan(&roots, &[false; EVAL_ROOTS], true); Ok(()) })?;
        let pol = timed(actions * 10, &mut || { let _ = agent.prior(&[&o], false); Ok(()) })?;
        eprintln!(
            "preset {preset:<6} params {:>9}  update {:>8.1} ms ({:.1}/s)  MPPI action {:>7.1} ms ({EVAL_ROOTS} roots: {:>7.1} ms)  policy action {:>6.2} ms",
            agent.learner().model().num_params(), upd.s * 1e3, 1.0 / upd.s, mppi.s * 1e3, mppi_eval.s * 1e3, pol.s * 1e3
        );
        eprintln!(
            "              matmul work  update {:>6.3} GFLOP ({:>4.0}% of the matmul rate)  MPPI action {:>6.3} GFLOP ({:>4.0}%; {EVAL_ROOTS} roots {:>4.0}%)",
            upd.flops / 1e9, 100.0 * upd.fraction(gflops), mppi.flops / 1e9, 100.0 * mppi.fraction(gflops), 100.0 * mppi_eval.fraction(gflops)
        );
        // Each figure also in units of one 512x512x512 fp32 matmul at the rate measured above,
        // which compares across machines.
        let unit_ms = 2.0 * 512f64.powi(3) / (gflops * 1e9) * 1e3;
        rows.push(json!({
            "preset": preset, "model_size": cfg.model_size, "num_params": agent.learner().model().num_params(),
            "update_ms": upd.s * 1e3, "updates_per_s": 1.0 / upd.s, "mppi_action_ms": mppi.s * 1e3, "policy_action_ms": pol.s * 1e3,
            "mppi_eval_step_ms": mppi_eval.s * 1e3, "eval_roots": EVAL_ROOTS,
            "update_in_matmul_units": upd.s * 1e3 / unit_ms, "mppi_action_in_matmul_units": mppi.s * 1e3 / unit_ms,
            "update_gflop": upd.flops / 1e9, "mppi_action_gflop": mppi.flops / 1e9, "mppi_eval_step_gflop": mppi_eval.flops / 1e9, "policy_action_gflop": pol.flops / 1e9,
            "update_fraction_of_matmul_rate": upd.fraction(gflops), "mppi_action_fraction_of_matmul_rate": mppi.fraction(gflops),
            "mppi_eval_step_fraction_of_matmul_rate": mppi_eval.fraction(gflops), "policy_action_fraction_of_matmul_rate": pol.fraction(gflops),
            "num_samples": cfg.num_samples, "iterations": cfg.iterations, "horizon": cfg.horizon, "batch_size": cfg.batch_size, "td_steps": cfg.td_steps,
        }));
        if official_src.is_some() {
            kept.push((agent, obs, cfg));
        }
    }
    let official = match official_src {
        Some(src) => official_side_by_side(src, &mut kept, presets, updates, actions, &mut rows)?,
        None => Value::Null,
    };
    let report = json!({
        "benchmark": "TD-MPC2 on Pendulum-sized inputs (obs 3, action 1), CPU", "overrides": set,
        "official": official,
        "threads": threads, "omp_wait_policy": std::env::var("OMP_WAIT_POLICY").ok(),
        "matmul_512_gflops": gflops, "updates_timed": updates, "actions_timed": actions,
        "flops": FLOPS_NOTE,
        "results": rows,
    });
    write_report(out, report)
}

/// The official code's timer (`scripts/official_tdmpc2_bench.py`), carried by the binary.
const OFFICIAL_BENCH: &str = include_str!("../../../scripts/official_tdmpc2_bench.py");

/// Times the official TD-MPC2 code (the checkout `src`, patched for the CPU in a temporary copy)
/// on each preset's config, then ours again on the same agents: each row gets the official
/// update and MPPI action, ours twice (before and after), and official / ours (ours' faster).
fn official_side_by_side(
    src: &Path,
    kept: &mut [(told_core::agent::TdMpc2, Vec<f32>, told_core::config::Config)],
    presets: &[String],
    updates: usize,
    actions: usize,
    rows: &mut [Value],
) -> anyhow::Result<Value> {
    let configs: Vec<Value> = presets.iter().zip(kept.iter()).map(|(p, k)| json!({"name": p, "config": serde_json::to_value(&k.2).unwrap_or(Value::Null)})).collect();
    let req = json!({"src": src, "obs_dim": 3, "action_dim": 1, "episode_length": 200, "updates": updates.max(1), "actions": actions.max(1), "presets": configs});
    let hint = "run scripts/bootstrap.sh (it installs tensordict), then eval \"$(scripts/bootstrap.sh --env)\"";
    let answer = run_carried_script(&told_envs::pyscript::project_python(), "official-bench", OFFICIAL_BENCH, &req, "the official code", hint)?;
    for (i, (agent, obs, _)) in kept.iter_mut().enumerate() {
        let upd = timed(updates.max(1), &mut || agent.update_once().map(|_| ()).map_err(Into::into))?.s * 1e3;
        let o = obs.clone();
        let act = timed(actions.max(1), &mut || { let _ = agent.plan(&[&o], &[false], false); Ok(()) })?.s * 1e3;
        let off = &answer["results"][i];
        let row = &mut rows[i];
        let (u0, a0) = (row["update_ms"].as_f64().unwrap_or(f64::NAN), row["mppi_action_ms"].as_f64().unwrap_or(f64::NAN));
        let (ou, oa) = (off["update_ms"].as_f64().unwrap_or(f64::NAN), off["mppi_action_ms"].as_f64().unwrap_or(f64::NAN));
        eprintln!(
            "preset {:<6} official: update {ou:>7.1} ms, MPPI action {oa:>7.1} ms ({} parameters); ours {:.1}-{:.1} / {:.1}-{:.1} ms: official / ours {:.2}x / {:.2}x",
            row["preset"].as_str().unwrap_or("?"), off["num_params"], u0.min(upd), u0.max(upd), a0.min(act), a0.max(act), ou / u0.min(upd), oa / a0.min(act)
        );
        row["official"] = json!({
            "update_ms": ou, "mppi_action_ms": oa, "num_params": off["num_params"],
            "ours_update_ms": [u0, upd], "ours_mppi_action_ms": [a0, act],
            "update_ratio_official_over_ours": ou / u0.min(upd), "mppi_action_ratio_official_over_ours": oa / a0.min(act),
        });
    }
    Ok(json!({"src": src, "commit": answer["commit"], "versions": answer["versions"], "order": "ours, then the official code (all presets, one process), then ours again",
              "patch": "tdmpc2.py and common/*.py copied; cuda:0 -> cpu, Adam capturable=False, the world model not moved with .to(device); compile false"}))
}

/// How the benches count floating-point operations (see `told_core::flops`).
const FLOPS_NOTE: &str = "matmul FLOPs only, counted as the layers run: 2 x rows x in x out per layer and ensemble member forward, and the same again for each gradient autograd computes in backward (the weight's, when it requires one; the input's, when it requires one); LayerNorm, Mish, SimNorm, softmax, two-hot decoding and the optimiser are not counted. A fraction of the matmul rate is (counted FLOPs / time) / the 512x512x512 fp32 matmul rate measured in the same run on one thread";

/// Seconds and counted matmul FLOPs of one call.
struct Timed {
    s: f64,
    flops: f64,
}

impl Timed {
    /// The achieved rate as a fraction of `gflops`.
    fn fraction(&self, gflops: f64) -> f64 {
        self.flops / self.s / (gflops * 1e9)
    }
}

/// Seconds and counted matmul FLOPs per call of `f`, over `n` calls after one warm-up (NaN for
/// `n = 0`).
fn timed(n: usize, f: &mut dyn FnMut() -> anyhow::Result<()>) -> anyhow::Result<Timed> {
    if n == 0 {
        return Ok(Timed { s: f64::NAN, flops: f64::NAN });
    }
    f()?; // warm-up
    let t0 = Instant::now();
    let (out, flops) = told_core::flops::counted(|| (0..n).try_for_each(|_| f()));
    out?;
    Ok(Timed { s: t0.elapsed().as_secs_f64() / n as f64, flops: flops as f64 / n as f64 })
}

/// Root-simulations per second (and counted FLOPs per second) of `searches` frozen-model
/// searches from the roots `z` (after one warm-up), without noise.
fn frozen_search_rate(frozen: &told_core::inference::FrozenModel, z: &[f32], cfg: &mcts::SearchConfig, searches: usize) -> (f64, f64) {
    let roots = z.len() / frozen.latent_dim;
    let _ = mcts::search_frozen(frozen, z, cfg, None, None);
    let t0 = Instant::now();
    let ((), flops) = told_core::flops::counted(|| {
        for _ in 0..searches {
            let _ = mcts::search_frozen(frozen, z, cfg, None, None);
        }
    });
    let s = t0.elapsed().as_secs_f64();
    ((roots * cfg.num_simulations * searches) as f64 / s, flops as f64 / s)
}

/// The zero preset's search settings and networks at enc, mlp and latent 128 (what the search
/// benches time, the size of LightZero's CartPole latent), with `search` and `simulations`.
fn latent128(search: &str, simulations: usize, actions: usize) -> anyhow::Result<(told_core::config::Config, mcts::SearchConfig)> {
    use told_core::config::{Config, Resolved, Task};
    let set = [format!("search={search}"), format!("simulations={simulations}"), "enc_dim=128".into(), "mlp_dim=128".into(), "latent_dim=128".into()];
    let cfg = Config::for_run("zero", &set, None)?;
    let task = Task { obs_dim: 4, action_dim: actions, discrete: true, episode_length: 500 };
    let scfg = Resolved::new(cfg.clone(), task)?.search();
    Ok((cfg, scfg))
}

/// Runs one of the Python timers the binary carries (`name`, its text `body`) with `py` on the
/// request `req`: written to a temporary file, run, removed. `what` and `hint` go into errors.
fn run_carried_script(py: &Path, name: &str, body: &str, req: &Value, what: &str, hint: &str) -> anyhow::Result<Value> {
    let script = std::env::temp_dir().join(format!("told-{name}-{}.py", std::process::id()));
    std::fs::write(&script, body)?;
    eprintln!("{what} (timing with {}) ...", py.display());
    let answer = told_envs::pyscript::run_json(py, &[], &script, req, what, hint);
    let _ = std::fs::remove_file(&script);
    answer.map_err(anyhow::Error::msg)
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
/// What `told bench told-zero` times besides the searches.
pub struct ToldZeroExtras {
    /// The TOLD-ZERO agent at the zero preset.
    pub agent: bool,
    /// mctx over a JAX copy of the same model.
    pub mctx: bool,
    /// LightZero's ctree search, with this Python (None: not timed).
    pub lightzero: Option<Option<PathBuf>>,
}

pub fn told_zero(roots: usize, simulations: usize, actions: usize, searches: usize, extras: ToldZeroExtras, out: &Path) -> anyhow::Result<()> {
    let lightzero_py = extras.lightzero.map(lightzero_python).transpose()?;
    use told_core::world_model::WorldModel;
    tch::set_num_threads(1);
    let gflops = matmul_gflops();
    eprintln!("512x512 fp32 matmul, 1 thread: {gflops:.1} GFLOP/s");
    let mut rows = Vec::new();
    for name in ["puct", "gumbel"] {
        // The zero preset's search with a latent-128 model.
        let (cfg, scfg) = latent128(name, simulations, actions)?;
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
        let (with_frozen, frozen_flops_per_s) = frozen_search_rate(&frozen, &zf, &scfg, searches);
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
            "frozen_mlp_model_flops_per_sim": frozen_flops_per_s / with_frozen,
            "frozen_mlp_model_gflops": frozen_flops_per_s / 1e9,
            "frozen_mlp_model_fraction_of_matmul_rate": frozen_flops_per_s / (gflops * 1e9),
            "libtorch_mlp_model_sims_per_s": with_model,
        }));
    }
    let agent = if extras.agent { told_zero_agent(actions, searches.clamp(5, 50), gflops)? } else { Value::Null };
    let mctx = if extras.mctx { mctx_side_by_side(roots, simulations, actions, searches, None)? } else { Value::Null };
    let lightzero = match lightzero_py {
        Some(py) => lightzero_side_by_side(roots, simulations, actions, searches, py)?,
        None => Value::Null,
    };
    let report = json!({
        "benchmark": "TOLD-ZERO tree search throughput, root-simulations per second, CPU, 1 libtorch thread",
        "roots": roots, "simulations": simulations, "actions": actions, "searches": searches,
        "matmul_512_gflops": gflops, "flops": FLOPS_NOTE,
        "results": rows,
        "zero_preset_agent": agent,
        "mctx_same_model": mctx,
        "lightzero_ctree": lightzero,
    });
    write_report(out, report)
}

/// mctx's search timer (`scripts/mctx_bench.py`), carried by the binary.
const MCTX_BENCH: &str = include_str!("../../../scripts/mctx_bench.py");

/// One network of the frozen model as the mctx timer reads it: per layer the weight `[in, out]`
/// (member `member` of an ensemble), the bias, LayerNorm's scale and shift, the activation.
fn export_mlp(mlp: &told_core::layers::Mlp, member: Option<i64>) -> anyhow::Result<Value> {
    use told_core::layers::Act;
    let flat = |t: &tch::Tensor| -> anyhow::Result<Vec<f32>> {
        let t = match member {
            Some(e) => t.get(e),
            None => t.shallow_clone(),
        };
        Ok(Vec::<f32>::try_from(t.detach().contiguous().view([-1]))?)
    };
    let mut params = mlp.params().iter();
    let mut next = || params.next().context("a layer's parameter");
    let mut layers = Vec::new();
    for (inp, out, normed, act) in mlp.layer_shapes() {
        let (w, b) = (flat(next()?)?, flat(next()?)?);
        let (g, beta) = if normed { (Some(flat(next()?)?), Some(flat(next()?)?)) } else { (None, None) };
        let act = match act {
            Act::Mish => "mish",
            Act::SimNorm(_) => "simnorm",
            Act::Identity => "identity",
        };
        layers.push(json!({"inp": inp, "out": out, "w": w, "b": b, "ln_g": g, "ln_b": beta, "act": act}));
    }
    Ok(Value::Array(layers))
}

/// Our frozen-model searches and mctx's (`muzero_policy`, `gumbel_muzero_policy`, jit-compiled
/// by JAX on one CPU thread) over the same model: the latent-128 model of the other rows, its
/// weights (all perturbed by N(0, 0.02), so that rewards and values are not the initial zeros)
/// exported to a JAX copy that does the same arithmetic per simulation. Ours is timed before
/// and after mctx; the JAX copy's root priors and values are checked against ours.
fn mctx_side_by_side(roots: usize, simulations: usize, actions: usize, searches: usize, python: Option<PathBuf>) -> anyhow::Result<Value> {
    use told_core::planner::mcts::SearchKind;
    use told_core::world_model::WorldModel;
    let (cfg, gumbel_cfg) = latent128("gumbel", simulations, actions)?;
    let SearchKind::Gumbel(g) = gumbel_cfg.kind else { bail!("the zero preset searches with Gumbel") };
    let puct_cfg = mcts::SearchConfig { kind: SearchKind::Puct, ..gumbel_cfg };
    tch::manual_seed(0);
    let model = WorldModel::new(&cfg, 4, actions as i64, true, tch::Device::Cpu);
    tch::no_grad(|| {
        for mut p in model.vs.trainable_variables() {
            let _ = p.g_add_(&(p.randn_like() * 0.02));
        }
    });
    if model.num_q() != 2 {
        bail!("the mctx copy averages two Q heads; this model has {}", model.num_q());
    }
    let frozen = told_core::inference::FrozenModel::new(&model);
    let obs = tch::Tensor::randn([roots as i64, 4], (tch::Kind::Float, tch::Device::Cpu));
    let z = tch::no_grad(|| model.encode(&obs));
    let zf = Vec::<f32>::try_from(z.contiguous().view([-1]))?;
    let (prior, value) = frozen.prior_and_value(&zf);
    let ours = |cfg: &mcts::SearchConfig| frozen_search_rate(&frozen, &zf, cfg, searches).0;
    let before = (ours(&puct_cfg), ours(&gumbel_cfg));
    let mut nets = serde_json::Map::new();
    for (name, mlp) in [("dynamics", &model.dynamics), ("reward", &model.reward), ("pi", &model.pi)] {
        nets.insert(name.into(), export_mlp(mlp, None)?);
    }
    nets.insert("qs".into(), json!([export_mlp(&model.qs, Some(0))?, export_mlp(&model.qs, Some(1))?]));
    nets.insert("termination".into(), match &model.termination { Some(t) => export_mlp(t, None)?, None => Value::Null });
    let req = json!({
        "latent_dim": cfg.latent_dim, "num_actions": actions, "simnorm_dim": cfg.simnorm_dim,
        "bins": {"num_bins": cfg.num_bins, "vmin": cfg.vmin, "vmax": cfg.vmax}, "nets": nets,
        "roots_z": zf, "roots_prior": prior, "roots_value": value,
        "num_simulations": simulations, "searches": searches, "discount": gumbel_cfg.discount, "c1": puct_cfg.c1, "c2": puct_cfg.c2,
        "gumbel": {"max_considered": g.max_considered, "gumbel_scale": g.gumbel_scale, "value_scale": g.value_scale, "maxvisit_init": g.maxvisit_init},
    });
    let hint = "run scripts/bootstrap.sh (it installs jax and mctx), then eval \"$(scripts/bootstrap.sh --env)\"";
    let py = python.unwrap_or_else(told_envs::pyscript::project_python);
    let answer = run_carried_script(&py, "mctx-bench", MCTX_BENCH, &req, "mctx", hint)?;
    let after = (ours(&puct_cfg), ours(&gumbel_cfg));
    let rate = |k: &str| answer[k]["sims_per_s"].as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "same model, {roots} roots x {simulations} sims: pUCT ours {:.0}-{:.0} sims/s, mctx muzero_policy {:.0}; Gumbel ours {:.0}-{:.0}, mctx gumbel_muzero_policy {:.0} (JAX copy's root prior/value off by {:.1e}/{:.1e})",
        before.0.min(after.0), before.0.max(after.0), rate("muzero"), before.1.min(after.1), before.1.max(after.1), rate("gumbel"),
        answer["check"]["prior_max_abs_diff"].as_f64().unwrap_or(f64::NAN), answer["check"]["value_max_abs_diff"].as_f64().unwrap_or(f64::NAN)
    );
    Ok(json!({
        "roots": roots, "simulations": simulations, "actions": actions, "searches": searches,
        "model": "the zero preset's networks at enc, mlp and latent 128 (2 Q heads), weights perturbed by N(0, 0.02)",
        "ours_frozen_sims_per_s": {"puct": [before.0, after.0], "gumbel": [before.1, after.1]},
        "ours_note": "timed before and after mctx, no root noise (pUCT) and no Gumbel noise (no RNG given)",
        "mctx": answer,
        "puct_ratio_ours_over_mctx": before.0.min(after.0) / rate("muzero"),
        "gumbel_ratio_ours_over_mctx": before.1.min(after.1) / rate("gumbel"),
    }))
}

/// LightZero's search timer (`scripts/lightzero_search_bench.py`), carried by the binary.
const LIGHTZERO_BENCH: &str = include_str!("../../../scripts/lightzero_search_bench.py");

/// The LightZero environment's Python: `python`, else `$TOLD_LIGHTZERO_PYTHON`, else
/// `$VIRTUAL_ENV/bin/python` when that environment is not the project's own (`$TOLD_VENV`), as
/// `eval "$(scripts/bootstrap.sh --env --lightzero)"` sets them.
pub(crate) fn lightzero_python(python: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    if let Some(p) = python {
        return Ok(p);
    }
    if let Some(p) = std::env::var_os("TOLD_LIGHTZERO_PYTHON").filter(|v| !v.is_empty()) {
        return Ok(PathBuf::from(p));
    }
    let venv = std::env::var_os("VIRTUAL_ENV").filter(|v| !v.is_empty());
    match venv {
        Some(v) if std::env::var_os("TOLD_VENV").as_ref() != Some(&v) => Ok(Path::new(&v).join("bin").join("python")),
        _ => bail!("a LightZero run needs the LightZero environment's Python: run scripts/bootstrap.sh --lightzero, then eval \"$(scripts/bootstrap.sh --env --lightzero)\" (or set TOLD_LIGHTZERO_PYTHON=PATH)"),
    }
}

/// LightZero's compiled MuZero search (`MuZeroMCTSCtree`) with its own CartPole MLP model and
/// with a constant model, in its environment, between two timings of our frozen-model pUCT
/// search and tree operations on the same roots, simulations and actions.
fn lightzero_side_by_side(roots: usize, simulations: usize, actions: usize, searches: usize, python: PathBuf) -> anyhow::Result<Value> {
    use told_core::planner::mcts::SearchKind;
    use told_core::world_model::WorldModel;
    let (cfg, scfg) = latent128("puct", simulations, actions)?;
    let model = WorldModel::new(&cfg, 4, actions as i64, true, tch::Device::Cpu);
    let frozen = told_core::inference::FrozenModel::new(&model);
    let z = tch::no_grad(|| model.encode(&tch::Tensor::randn([roots as i64, 4], (tch::Kind::Float, tch::Device::Cpu))));
    let zf = Vec::<f32>::try_from(z.contiguous().view([-1]))?;
    let ours = || (frozen_search_rate(&frozen, &zf, &scfg, searches).0, bench_tree_ops(roots, simulations, actions, searches, SearchKind::Puct).tree_only_sims_per_sec);
    let before = ours();
    let req = json!({"roots": roots, "simulations": simulations, "actions": actions, "searches": searches, "discount": scfg.discount});
    let hint = "run scripts/bootstrap.sh --lightzero, then eval \"$(scripts/bootstrap.sh --env --lightzero)\"";
    let answer = run_carried_script(&python, "lightzero-bench", LIGHTZERO_BENCH, &req, "LightZero", hint)?;
    let after = ours();
    let lz = |k: &str| answer[k].as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "pUCT, {roots} roots x {simulations} sims: ours {:.0}-{:.0} sims/s with our frozen latent-128 model, LightZero ctree {:.0} with its MuZeroModelMLP; tree alone: ours {:.0}-{:.0}, LightZero with a constant model {:.0}",
        before.0.min(after.0), before.0.max(after.0), lz("with_mlp_model_sims_per_s"), before.1.min(after.1), before.1.max(after.1), lz("constant_model_sims_per_s")
    );
    Ok(json!({
        "roots": roots, "simulations": simulations, "actions": actions, "searches": searches,
        "ours_frozen_latent128_sims_per_s": [before.0, after.0], "ours_tree_ops_sims_per_s": [before.1, after.1],
        "ours_note": "pUCT without root noise, the zero preset's networks at enc, mlp and latent 128, timed before and after LightZero's",
        "lightzero": answer,
        "ratio_ours_over_lightzero_with_models": before.0.min(after.0) / lz("with_mlp_model_sims_per_s"),
        "ratio_ours_tree_over_lightzero_constant_model": before.1.min(after.1) / lz("constant_model_sims_per_s"),
    }))
}

/// The TOLD-ZERO agent at the zero preset on CartPole-sized inputs (4 observations,
/// `actions` actions): one update, one search step while collecting (1 root) and one
/// evaluation step (10 roots), `n` of each timed after a warm-up, with their matmul work.
fn told_zero_agent(actions: usize, n: usize, gflops: f64) -> anyhow::Result<Value> {
    use told_core::agent::{Agent, ToldZero, Transition};
    use told_core::config::{Config, Resolved, Task};
    let cfg = Config::for_run("zero", &[] as &[&str], None)?;
    let task = Task { obs_dim: 4, action_dim: actions, discrete: true, episode_length: 500 };
    let mut agent = ToldZero::new(Resolved::new(cfg.clone(), task)?, 0, tch::Device::Cpu)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut obs: Vec<f32> = vec![0.0; 4];
    for t in 0..(cfg.batch_size as usize * 2).max(600) {
        let next: Vec<f32> = (0..4).map(|_| rand::Rng::random::<f32>(&mut rng) - 0.5).collect();
        let a = agent.act(&[&obs], &[t == 0], false)?.remove(0);
        agent.observe(&Transition { obs: &obs, action: &a, reward: 1.0, next_obs: &next, terminated: t % 100 == 99, truncated: false })?;
        obs = next;
    }
    let update = timed(n, &mut || agent.update_once().map(|_| ()).map_err(Into::into))?;
    let o = obs.clone();
    let act = timed(n, &mut || agent.act(&[&o], &[false], false).map(|_| ()).map_err(Into::into))?;
    let roots: Vec<&[f32]> = vec![o.as_slice(); EVAL_ROOTS];
    let eval = timed(n, &mut || agent.act(&roots, &[false; EVAL_ROOTS], true).map(|_| ()).map_err(Into::into))?;
    eprintln!(
        "TOLD-ZERO, zero preset ({} simulations, batch {}): update {:>7.1} ms ({:.0}% of the matmul rate)  search step {:>6.2} ms ({:.0}%)  {EVAL_ROOTS}-root evaluation step {:>6.2} ms ({:.0}%)",
        cfg.simulations, cfg.batch_size, update.s * 1e3, 100.0 * update.fraction(gflops), act.s * 1e3, 100.0 * act.fraction(gflops), eval.s * 1e3, 100.0 * eval.fraction(gflops)
    );
    let row = |t: &Timed| json!({"ms": t.s * 1e3, "gflop": t.flops / 1e9, "fraction_of_matmul_rate": t.fraction(gflops)});
    Ok(json!({
        "preset": "zero", "simulations": cfg.simulations, "batch_size": cfg.batch_size, "td_steps": cfg.td_steps, "timed": n,
        "num_params": agent.learner().model().num_params(),
        "update": row(&update), "search_step": row(&act), "eval_step": row(&eval), "eval_roots": EVAL_ROOTS,
    }))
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

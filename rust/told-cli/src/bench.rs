//! `told bench envs`: native env steps/s against gymnasium's own, side by side in one run.

use std::path::{Path, PathBuf};
use std::time::Instant;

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

fn python_exe(python: Option<PathBuf>) -> PathBuf {
    python.unwrap_or_else(|| match std::env::var_os("VIRTUAL_ENV") {
        Some(v) => Path::new(&v).join("bin/python"),
        None => PathBuf::from("python3"),
    })
}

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
    let py = python_exe(python);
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
        "machine": told_core::results::machine_info(), "git_revision": told_core::results::git_revision(),
        "time": told_core::results::now_rfc3339(), "results": rows,
    });
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    told_core::results::write_atomic(out, serde_json::to_string_pretty(&report)?.as_bytes())?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

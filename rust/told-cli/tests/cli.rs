//! End-to-end tests of the `told` binary: its output, its files and its errors.

use std::path::PathBuf;
use std::process::{Command, Output};

fn told(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_told")).args(args).output().expect("the told binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("told-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn unknown_env_names_close_ids_without_a_backtrace() {
    let o = told(&["rollout", "--env", "CartPol-v1", "--steps", "5"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("unknown env id 'CartPol-v1'") && err.contains("CartPole-v1"), "{err}");
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{err}");
}

#[test]
fn rollout_jsonl_is_one_transition_per_line() {
    let o = told(&["rollout", "--env", "CartPole-v1", "--seed", "3", "--steps", "300", "--jsonl"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let rows: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).expect("each line is JSON")).collect();
    assert_eq!(rows.len(), 300);
    for (t, r) in rows.iter().enumerate() {
        assert_eq!(r["t"], t as u64);
        assert_eq!(r["obs"].as_array().unwrap().len(), 4);
        assert!(r["action"] == 0 || r["action"] == 1);
        assert!(r["terminated"].is_boolean() && r["truncated"].is_boolean());
    }
    // A random CartPole policy ends episodes well within 300 steps, and the next
    // transition starts a new episode from a fresh obs.
    let end = rows.iter().position(|r| r["terminated"] == true).expect("an episode terminates");
    assert_eq!(rows[end + 1]["episode"], 1);
    assert_ne!(rows[end + 1]["obs"], rows[end]["next_obs"]);
    // Within an episode, each obs is the previous next_obs.
    assert_eq!(rows[1]["obs"], rows[0]["next_obs"]);
    // The same seed gives the same rollout.
    let again = told(&["rollout", "--env", "CartPole-v1", "--seed", "3", "--steps", "300", "--jsonl"]);
    assert_eq!(String::from_utf8(again.stdout).unwrap(), text);
}

#[test]
fn train_random_writes_the_result_format() {
    let dir = tmp("train");
    let out = dir.to_str().unwrap();
    let o = told(&["train", "--algo", "random", "--env", "Pendulum-v1", "--seed", "4", "--steps", "400", "--eval-every", "200", "--eval-episodes", "3", "--out", out, "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let head: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(head["status"], "complete");
    assert_eq!(head["seed"], 4);
    assert_eq!(head["config"]["env"], "Pendulum-v1");
    for key in ["git_revision", "machine", "start_time", "end_time", "peak_rss_mib"] {
        assert!(!head[key].is_null(), "run.json lacks {key}");
    }
    let csv = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("step,reward,seed"), "{}", lines[0]);
    let steps: Vec<&str> = lines[1..].iter().map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(steps, ["0", "200", "400"]);
    for l in &lines[1..] {
        let reward: f64 = l.split(',').nth(1).unwrap().parse().unwrap();
        // Pendulum returns of 200 steps lie in [-16.27 * 200, 0].
        assert!((-3300.0..=0.0).contains(&reward), "{l}");
    }
    // Pendulum never terminates: two truncated episodes of 200 steps in 400 steps.
    let train = std::fs::read_to_string(dir.join("train.jsonl")).unwrap();
    let eps: Vec<serde_json::Value> = train.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(eps.len(), 2);
    assert!(eps.iter().all(|e| e["episode_length"] == 200 && e["terminated"] == false));
    // The revision is the build's, wherever the binary runs (here from outside any checkout).
    let elsewhere = tmp("train-cwd");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_told"))
        .args(["train", "--algo", "random", "--env", "CartPole-v1", "--steps", "20", "--eval-every", "20", "--eval-episodes", "1", "--out", "run", "--quiet"])
        .current_dir(&elsewhere)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let there: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(elsewhere.join("run/run.json")).unwrap()).unwrap();
    let head_rev = Command::new("git").args(["rev-parse", "HEAD"]).current_dir(env!("CARGO_MANIFEST_DIR")).output().ok().filter(|o| o.status.success());
    if let Some(h) = head_rev {
        let want = String::from_utf8_lossy(&h.stdout).trim().to_string();
        let got = there["git_revision"].as_str().unwrap();
        assert!(got.starts_with(&want), "run.json names {got}, the build is {want}");
    }
    std::fs::remove_dir_all(&elsewhere).unwrap();
    // A second run into the same folder is refused, naming --resume.
    let again = told(&["train", "--algo", "random", "--env", "Pendulum-v1", "--steps", "10", "--out", out, "--quiet"]);
    assert!(!again.status.success());
    assert!(stderr(&again).contains("--resume"), "{}", stderr(&again));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_gym_kwargs_are_explained() {
    let o = told(&["rollout", "--env", "gym:BipedalWalker-v3", "--gym-kwargs", "[1]"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--gym-kwargs must be a JSON object"), "{}", stderr(&o));
}

#[test]
fn tdmpc2_trains_checkpoints_and_evaluates() {
    let dir = tmp("tdmpc2");
    let out = dir.to_str().unwrap();
    let sets = [
        "enc_dim=16", "mlp_dim=16", "latent_dim=8", "batch_size=8", "num_samples=16", "num_elites=4",
        "num_pi_trajs=2", "iterations=1", "seed_steps=200",
    ];
    let mut args = vec!["train", "--algo", "tdmpc2", "--env", "Pendulum-v1", "--preset", "1", "--steps", "250", "--eval-every", "250", "--eval-episodes", "2", "--out", out, "--quiet"];
    for s in &sets {
        args.extend(["--set", s]);
    }
    let o = told(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let head: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(head["config"]["agent"]["mlp_dim"], 16);
    assert_eq!(head["derived"]["seed_steps"], 200);
    assert_eq!(head["derived"]["discount"], 0.975);
    // The wall time by phase: every phase measured, and together no more than the total.
    let t = &head["time_s"];
    let phase = |k: &str| t[k].as_f64().unwrap_or_else(|| panic!("time_s lacks {k}: {t}"));
    let parts: f64 = ["act", "env", "update", "eval", "checkpoint"].iter().map(|k| phase(k)).sum();
    assert!(parts <= phase("total") + 1e-6, "phases {parts} s beyond the total: {t}");
    // 250 steps of MPPI and 50 updates (after 200 seed steps), 2 evaluations of 2 episodes.
    assert!(phase("act") > 0.0 && phase("update") > 0.0 && phase("eval") > 0.0 && phase("env") > 0.0, "{t}");
    assert!(phase("eval") > phase("env"), "evaluation plans 400 steps; the env alone is cheap: {t}");
    assert!(dir.join("checkpoint/model.ot").exists() && dir.join("checkpoint/buffer.bin").exists());
    let e = told(&["eval", "--checkpoint", out, "--episodes", "2"]);
    assert!(e.status.success(), "{}", stderr(&e));
    let text = String::from_utf8_lossy(&e.stdout);
    assert!(text.contains("tdmpc2 on Pendulum-v1: mean") && text.contains("over 2 episodes"), "{text}");
    // Acting overrides apply; a bad key is named; a key that changes the model's shapes fails at loading.
    let e = told(&["eval", "--checkpoint", out, "--episodes", "2", "--set", "mppi_eval_mean=true", "iterations=2"]);
    assert!(e.status.success(), "{}", stderr(&e));
    let e = told(&["eval", "--checkpoint", out, "--episodes", "2", "--set", "iteratons=2"]);
    assert!(!e.status.success() && stderr(&e).contains("unknown config key 'iteratons'"), "{}", stderr(&e));
    let e = told(&["eval", "--checkpoint", out, "--episodes", "2", "--set", "mlp_dim=32"]);
    assert!(!e.status.success() && stderr(&e).contains("another config?"), "{}", stderr(&e));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn config_mistakes_are_explained() {
    let o = told(&["train", "--algo", "tdmpc2", "--env", "Pendulum-v1", "--steps", "10", "--set", "horizn=3"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("unknown config key 'horizn'") && err.contains("horizon"), "{err}");
    let o = told(&["train", "--algo", "tdmpc2", "--env", "Pendulum-v1", "--steps", "10", "--preset", "big"]);
    assert!(stderr(&o).contains("unknown preset 'big'"), "{}", stderr(&o));
    let o = told(&["train", "--algo", "tdmpc2", "--env", "CartPole-v1", "--steps", "10"]);
    let err = stderr(&o);
    assert!(err.contains("needs a continuous (Box) action space") && !err.contains("panicked"), "{err}");
}

#[test]
fn eval_refuses_zero_episodes() {
    let o = told(&["eval", "--checkpoint", "nowhere", "--episodes", "0"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("'--episodes <EPISODES>'") && err.contains("at least 1"), "{err}");
}

#[test]
fn non_finite_and_misspelt_config_values_name_the_key() {
    for (set, want) in [("lr=nan", "bad value 'nan' for lr: expected a finite number"), ("tau=inf", "bad value 'inf' for tau: expected a finite number")] {
        let o = told(&["train", "--algo", "tdmpc2", "--env", "Pendulum-v1", "--preset", "cpu", "--steps", "10", "--set", set]);
        assert!(!o.status.success());
        assert!(stderr(&o).contains(want) && !stderr(&o).contains("invalid type"), "{}", stderr(&o));
    }
    let o = told(&["train", "--algo", "tdmpc2", "--env", "Pendulum-v1", "--steps", "10", "--set", "horizn=3"]);
    assert!(stderr(&o).contains("unknown config key 'horizn' (did you mean 'horizon'?)"), "{}", stderr(&o));
}

#[test]
fn range_errors_name_the_one_key_and_the_value_passed() {
    let o = told(&["train", "--algo", "told-zero", "--env", "CartPole-v0", "--preset", "zero", "--set", "simulations=-1", "--steps", "10"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("simulations = -1 is out of range: at least 1") && !err.contains("max_considered_actions"), "{err}");
    let o = told(&["train", "--algo", "tdmpc2", "--env", "Pendulum-v1", "--preset", "cpu", "--eval-every", "0", "--eval-episodes", "1", "--steps", "10"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("eval_every = 0 is out of range: at least 1") && !err.contains("eval_episodes") && !err.contains("10"), "{err}");
}

#[test]
fn negative_seeds_are_explained() {
    for args in [
        &["train", "--algo", "random", "--env", "Pendulum-v1", "--steps", "10", "--seed", "-1"][..],
        &["rollout", "--env", "Pendulum-v1", "--seed", "-1"][..],
        &["eval", "--checkpoint", "nowhere", "--seed", "-3"][..],
    ] {
        let o = told(args);
        assert!(!o.status.success());
        let err = stderr(&o);
        assert!(err.contains("'--seed <SEED>'") && err.contains("seeds are non-negative integers"), "{args:?}: {err}");
    }
}

#[test]
fn a_sweep_spec_with_a_bad_algo_or_env_fails_before_any_run() {
    let dir = tmp("bad-spec");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("bad.toml");
    let runs = dir.join("runs");
    let text = |algo: &str, task: &str| {
        format!("name = \"bad\"\n[run]\nalgos = [\"{algo}\"]\ntasks = [\"{task}\"]\npreset = \"cpu\"\nseeds = [0]\nsteps = 10\nout = \"{}\"\n", runs.display())
    };
    for (algo, task, want) in [
        ("told-zro", "CartPole-v1", "unknown algo 'told-zro' (did you mean 'told-zero'?); the algos are random, tdmpc2, told, told-zero"),
        ("told-zero", "CartPole-v9", "unknown env id 'CartPole-v9' (did you mean CartPole-v0, CartPole-v1"),
    ] {
        std::fs::write(&spec, text(algo, task)).unwrap();
        for extra in [&["--dry-run"][..], &["--jobs", "1"][..]] {
            let mut args = vec!["sweep", spec.to_str().unwrap()];
            args.extend(extra);
            let o = told(&args);
            assert!(!o.status.success());
            let err = stderr(&o);
            assert!(err.contains(spec.to_str().unwrap()) && err.contains(want), "{extra:?}: {err}");
        }
        assert!(!runs.exists(), "nothing ran");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn regress_shows_why_a_run_failed() {
    let dir = tmp("regress-cause");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("regression.toml");
    // tdmpc2 on a discrete task: valid ids, refused inside the run.
    std::fs::write(&spec, "[[check]]\nname = \"wrong space\"\nalgo = \"tdmpc2\"\ntask = \"CartPole-v1\"\npreset = \"cpu\"\nseeds = [0]\nsteps = 10\nmetric = \"best\"\nthreshold = 0\nwhy = \"a test\"\n").unwrap();
    let runs = dir.join("runs");
    let o = told(&["regress", "--spec", spec.to_str().unwrap(), "--out", runs.to_str().unwrap(), "--jobs", "1"]);
    assert!(!o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("| wrong space | Best | missing | missing | 0.0 | FAIL |"), "{out}");
    assert!(out.contains("wrong space seed 0 missing: error: tdmpc2 needs a continuous (Box) action space"), "{out}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn zero_jobs_are_refused() {
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/../../benchmarks/fig4a.toml");
    for args in [&["sweep", spec, "--jobs", "0", "--dry-run"][..], &["regress", "--jobs", "0"][..]] {
        let o = told(args);
        assert!(!o.status.success());
        let err = stderr(&o);
        assert!(err.contains("'--jobs <JOBS>'") && err.contains("at least 1"), "{args:?}: {err}");
        assert!(!err.contains("at a time"), "{err}");
    }
}

#[test]
fn eval_of_a_run_without_a_checkpoint_says_so() {
    let dir = tmp("eval-no-ckpt");
    std::fs::create_dir_all(&dir).unwrap();
    let head = serde_json::json!({"status": "running", "config": {"algo": "tdmpc2", "env": "Pendulum-v1", "seed": 0, "preset": "cpu", "agent": {}}});
    std::fs::write(dir.join("run.json"), head.to_string()).unwrap();
    let o = told(&["eval", "--checkpoint", dir.to_str().unwrap(), "--episodes", "1"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("has no checkpoint to evaluate yet") && !err.contains("--resume"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `told bench tdmpc2` applies `--set` to the preset it times and reports each call's counted
/// matmul work: for the update, exactly what the cpu preset's shapes give at batch 8 (so the
/// count is wired into the layers the update runs), and a share of the matmul rate that is a
/// rate, not a count.
#[test]
fn bench_tdmpc2_reports_the_counted_work_of_the_config_it_timed() {
    let dir = tmp("bench-tdmpc2");
    let out = dir.join("b.json");
    let o = told(&[
        "bench", "tdmpc2", "--preset", "cpu", "--updates", "2", "--actions", "1", "--set", "batch_size=8", "--set", "num_samples=16",
        "--set", "num_elites=4", "--set", "num_pi_trajs=2", "--out", out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let row = &r["results"][0];
    assert_eq!(row["batch_size"], 8);
    assert_eq!(r["overrides"][0], "batch_size=8");
    assert!(r.get("official_pytorch_single_thread").is_none(), "no figures quoted from elsewhere");
    // The cpu preset (obs 3, action 1; enc 128, mlp 256, latent 64, 101 bins, 2 Q heads, H = 3),
    // batch B = 8: the TD target (no gradient), the model's step and the policy's step.
    let (b, h) = (8u64, 3u64);
    let mlp = |i: u64, o: u64| i * 256 + 256 * 256 + 256 * o; // two hidden layers of 256
    let (enc1, enc2) = (3 * 128, 128 * 64);
    let (dynamics, reward, pi, q) = (mlp(65, 64), mlp(65, 101), mlp(64, 2), 2 * mlp(65, 101));
    let td = h * b * (enc1 + enc2 + pi + q);
    // Forward, then backward: weights everywhere, inputs except the observations'.
    let grads = |fwd: u64, first_in: u64| 3 * fwd - first_in;
    let model = grads(b * (enc1 + enc2), b * enc1) // z_0 = h(s_0)
        + grads(h * b * dynamics, 0) + grads(h * b * reward, 0) + grads(h * b * q, 0);
    // Policy step on H + 1 detached latents: pi with its weight gradients (its input needs none),
    // Q with detached weights (input gradients only).
    let policy = grads((h + 1) * b * pi, (h + 1) * b * 64 * 256) + 2 * (h + 1) * b * q;
    let want = 2 * (td + model + policy);
    assert_eq!(row["update_gflop"].as_f64().unwrap(), want as f64 / 1e9, "counted {} GFLOP", row["update_gflop"]);
    let share = row["update_fraction_of_matmul_rate"].as_f64().unwrap();
    assert!(share > 0.0 && share < 2.0, "share {share}");
    assert!(row["mppi_action_gflop"].as_f64().unwrap() > 0.0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--official-src` refuses a folder that is not a checkout of the official code, says what to
/// pass, and writes no report.
#[test]
fn bench_official_src_must_be_a_checkout() {
    let dir = tmp("bench-official");
    std::fs::create_dir_all(&dir).unwrap();
    let o = told(&["bench", "tdmpc2", "--preset", "cpu", "--updates", "1", "--actions", "1", "--set", "batch_size=8", "--set", "num_samples=16",
        "--set", "num_elites=4", "--set", "num_pi_trajs=2", "--official-src", dir.to_str().unwrap(), "--out", dir.join("b.json").to_str().unwrap()]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("not a checkout of nicklashansen/tdmpc2") && err.contains("tdmpc2/tdmpc2.py"), "{err}");
    assert!(!dir.join("b.json").exists(), "no report for a failed comparison");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `told bench told-zero --mctx` times mctx over a JAX copy of our search model; the comparison
/// means something only if the copy computes what ours does: its root priors and values on the
/// same latents equal ours to float rounding, and both sides report a rate. Needs the project's
/// Python with jax and mctx (scripts/bootstrap.sh), as the mctx golden tests do.
#[test]
fn bench_mctx_copy_computes_our_model() {
    let dir = tmp("bench-mctx");
    let out = dir.join("b.json");
    let o = told(&["bench", "told-zero", "--no-agent", "--mctx", "--roots", "3", "--simulations", "8", "--searches", "2", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let m = &r["mctx_same_model"];
    let (prior, value) = (m["mctx"]["check"]["prior_max_abs_diff"].as_f64().unwrap(), m["mctx"]["check"]["value_max_abs_diff"].as_f64().unwrap());
    assert!(prior < 1e-5 && value < 1e-4, "the JAX copy is off by {prior} (prior) and {value} (value)");
    for k in ["muzero", "gumbel"] {
        assert!(m["mctx"][k]["sims_per_s"].as_f64().unwrap() > 0.0, "{k}: {m}");
    }
    assert!(m["ours_frozen_sims_per_s"]["gumbel"][0].as_f64().unwrap() > 0.0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without --preset, told-zero (and bare TOLD) train the CPU-sized TOLD-ZERO preset, not
/// TD-MPC2's 5M-parameter default, and the first line says which preset it is (--quiet too).
#[test]
fn told_zero_without_a_preset_uses_the_zero_preset() {
    let out = tmp("default-preset");
    let o = told(&["train", "--algo", "told-zero", "--env", "CartPole-v1", "--steps", "10", "--eval-every", "10", "--eval-episodes", "1", "--quiet", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let first = stderr(&o).lines().next().unwrap_or_default().to_string();
    assert!(first.contains("preset zero"), "{first}");
    let head: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(head["config"]["preset"], "zero");
    assert_eq!(head["config"]["agent"]["gumbel_value_scale"], 0.02);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_sweep_places_runs_on_gpus_as_they_have_room() {
    let dir = tmp("gpu-placement");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("gpus.toml");
    let runs = dir.join("runs");
    std::fs::write(
        &spec,
        format!("name = \"gpus\"\n[run]\nalgos = [\"random\"]\ntasks = [\"CartPole-v1\"]\npreset = \"cpu\"\nseeds = [0, 1, 2, 3, 4]\nsteps = 10\nruns_per_gpu = 2\nout = \"{}\"\n", runs.display()),
    )
    .unwrap();
    let s = spec.to_str().unwrap();
    // two GPUs (given: this machine need not have them), two runs a GPU: the fifth waits
    let o = told(&["sweep", s, "--dry-run", "--device", "cuda", "--gpus", "2", "--jobs", "8"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("8 at a time, on 2 GPUs"), "{err}");
    let given: Vec<&str> = err.lines().filter(|l| l.contains("seed_")).map(|l| l.rsplit_once("--quiet").unwrap().1.trim()).collect();
    assert_eq!(
        given,
        [
            "--device cuda:0 (1/2 of the GPU)",
            "--device cuda:0 (1/2 of the GPU)",
            "--device cuda:1 (1/2 of the GPU)",
            "--device cuda:1 (1/2 of the GPU)",
            "--device cuda:<the first GPU with room, when a run ends>",
        ],
        "{err}"
    );
    // auto: CUDA when present, else the CPU, said so
    let o = told(&["sweep", s, "--dry-run", "--device", "auto"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("no CUDA device here, the runs go on the CPU") || err.contains("GPU"), "{err}");
    if err.contains("on the CPU") {
        assert!(!err.contains("--device cuda"), "{err}");
    }
    let o = told(&["sweep", s, "--dry-run", "--device", "gpu"]);
    assert!(!o.status.success() && stderr(&o).contains("one of cpu, cuda, auto"), "{}", stderr(&o));
    assert!(!runs.exists(), "nothing ran");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `told train --probe` records one probe line per evaluation (every episode, its end and its
/// value error against the true discounted return) and changes none of the run's numbers;
/// `told eval --probe` writes the same record for a checkpoint.
#[test]
fn probe_records_every_evaluation_and_changes_no_number() {
    let dir = tmp("probe");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec!["train", "--algo", "told-zero", "--env", "CartPole-v1", "--seed", "3", "--steps", "600", "--eval-every", "300", "--eval-episodes", "3", "--quiet"];
        args.extend_from_slice(&["--set", "enc_dim=32", "mlp_dim=32", "latent_dim=16", "batch_size=32", "seed_steps=100"]);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        args.extend_from_slice(extra);
        let o = told(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        out
    };
    let plain = run("plain", &[]);
    let probed = run("probed", &["--probe"]);
    // eval.csv without its wall-time column (the eighth).
    let rows = |d: &PathBuf| -> Vec<String> {
        let csv = std::fs::read_to_string(d.join("eval.csv")).unwrap();
        csv.lines().map(|l| l.split(',').enumerate().filter(|&(i, _)| i != 7).map(|(_, f)| f).collect::<Vec<_>>().join(",")).collect()
    };
    assert_eq!(rows(&plain), rows(&probed), "the probe must not change the evaluations");
    assert_eq!(std::fs::read_to_string(plain.join("train.jsonl")).unwrap(), std::fs::read_to_string(probed.join("train.jsonl")).unwrap());
    assert!(!plain.join("probe.jsonl").exists());
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(probed.join("probe.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.iter().map(|l| l["step"].as_u64().unwrap()).collect::<Vec<_>>(), vec![0, 300, 600]);
    let returns: Vec<f64> = std::fs::read_to_string(probed.join("eval.csv")).unwrap().lines().skip(1).map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
    for (l, want) in lines.iter().zip(&returns) {
        let eps = l["episodes"].as_array().unwrap();
        assert_eq!(eps.len(), 3);
        let mean = eps.iter().map(|e| e["return"].as_f64().unwrap()).sum::<f64>() / 3.0;
        assert!((mean - want).abs() < 1e-9, "the probe's episodes are the evaluation's: {mean} vs {want}");
        for e in eps {
            // CartPole gives 1 a step: the return is the length, and an episode shorter than 500 terminated.
            assert_eq!(e["return"].as_f64().unwrap(), e["length"].as_f64().unwrap());
            assert_eq!(e["terminated"].as_bool().unwrap(), e["length"].as_u64().unwrap() < 500);
            assert_eq!(e["final_obs"].as_array().unwrap().len(), 4);
            assert!(e["all"]["root_value_err"].is_number() && e["tail"]["latent_err"].is_number(), "{e}");
        }
    }
    let file = dir.join("eval_probe.jsonl");
    let o = told(&["eval", "--checkpoint", probed.to_str().unwrap(), "--episodes", "2", "--probe", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rec: serde_json::Value = serde_json::from_str(std::fs::read_to_string(&file).unwrap().trim()).unwrap();
    assert_eq!(rec["episodes"].as_array().unwrap().len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

//! A run folder against what interrupts real experiments: kill -9 and SIGINT at random
//! moments, a second writer, a foreign or damaged checkpoint, a `--resume` of another run, a
//! finished run extended. Every check runs the `told` binary on a tiny TD-MPC2 (Pendulum-v1,
//! 200-step episodes, seconds a run).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const TINY: [&str; 10] = [
    "enc_dim=16", "mlp_dim=16", "latent_dim=8", "batch_size=8", "num_samples=16", "num_elites=4", "num_pi_trajs=2", "iterations=1",
    "seed_steps=200", "checkpoint_every=200",
];

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("told-runs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `told train` of the tiny TD-MPC2 into `out`, with `extra` arguments.
fn train_args(out: &Path, seed: u64, steps: u64, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = ["train", "--algo", "tdmpc2", "--env", "Pendulum-v1", "--preset", "1", "--eval-every", "200", "--eval-episodes", "2", "--quiet"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    a.extend(["--seed".into(), seed.to_string(), "--steps".into(), steps.to_string(), "--out".into(), out.display().to_string()]);
    for s in TINY {
        a.extend(["--set".into(), s.into()]);
    }
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

fn told(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_told")).args(args).output().expect("the told binary runs")
}

fn spawn(args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_told")).args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("the told binary starts")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "{}", stderr(&o));
    o
}

fn head(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap()
}

/// eval.csv without its wall-time column (the eighth), and train.jsonl: what a run computed.
fn computed(dir: &Path) -> (Vec<String>, String) {
    let csv = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
    let rows = csv.lines().map(|l| l.split(',').enumerate().filter(|&(i, _)| i != 7).map(|(_, f)| f).collect::<Vec<_>>().join(",")).collect();
    (rows, std::fs::read_to_string(dir.join("train.jsonl")).unwrap())
}

#[allow(unsafe_code)]
fn signal(child: &Child, sig: i32) {
    // SAFETY: kill only sends a signal to our own child process.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

/// The same run killed at random moments with kill -9 (three times) and once with SIGINT,
/// resumed each time, ends with the rows and losses of the run that was never interrupted;
/// SIGINT leaves status `interrupted`, exit status 130 and no lock.
#[test]
fn a_run_killed_at_random_moments_resumes_to_the_uninterrupted_run() {
    let (a, b) = (tmp("straight"), tmp("killed"));
    let t0 = Instant::now();
    ok(told(&train_args(&a, 3, 1000, &[])));
    let full = t0.elapsed().as_secs_f64();
    // Kill points as fractions of the straight run's wall time (fixed draws of a uniform).
    let fractions = [0.37, 0.71, 0.18];
    let mut resume = false;
    for f in fractions {
        let extra: &[&str] = if resume { &["--resume"] } else { &[] };
        let mut child = spawn(&train_args(&b, 3, 1000, extra));
        std::thread::sleep(Duration::from_secs_f64(f * full));
        signal(&child, libc::SIGKILL);
        child.wait().unwrap();
        resume = b.join("run.json").exists();
    }
    // SIGINT: the run finishes its episode, checkpoints, says so and exits with 130.
    let child = spawn(&train_args(&b, 3, 1000, &["--resume"]));
    std::thread::sleep(Duration::from_secs_f64(0.5 * full));
    signal(&child, libc::SIGINT);
    let out = child.wait_with_output().unwrap();
    if out.status.code() == Some(130) {
        assert_eq!(head(&b)["status"], "interrupted", "{}", stderr(&out));
        assert!(stderr(&out).contains("interrupted at env step"), "{}", stderr(&out));
        assert!(!b.join("run.lock").exists(), "the lock is released");
    } else {
        // Finished before the signal came: nothing to check of SIGINT this time.
        assert!(out.status.success(), "{}", stderr(&out));
    }
    ok(told(&train_args(&b, 3, 1000, &["--resume"])));
    assert_eq!(head(&b)["status"], "complete");
    assert_eq!(computed(&a), computed(&b));
    assert!(head(&b)["resumed_at"].as_array().is_some_and(|r| !r.is_empty()));
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn resume_refuses_another_run_and_a_checkpoint_of_another_run() {
    let (a, b) = (tmp("other-a"), tmp("other-b"));
    ok(told(&train_args(&a, 0, 400, &[])));
    ok(told(&train_args(&b, 1, 400, &[])));
    let before = std::fs::read_to_string(a.join("run.json")).unwrap();
    // Another algorithm, env and seed.
    let mut other = train_args(&a, 5, 400, &["--resume"]);
    other[2] = "told".into();
    other[4] = "CartPole-v0".into();
    let o = told(&other);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("holds another run"), "{e}");
    assert!(e.contains("algo: \"told\" (the folder's: \"tdmpc2\")") && e.contains("env: \"CartPole-v0\"") && e.contains("seed: 5"), "{e}");
    // Another config key.
    let o = told(&train_args(&a, 0, 400, &["--resume", "--set", "horizon=5"]));
    assert!(!o.status.success() && stderr(&o).contains("agent.horizon: 5 (the folder's: 3)"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(a.join("run.json")).unwrap(), before, "run.json untouched");
    // A checkpoint copied in from the run of another seed.
    std::fs::remove_dir_all(a.join("checkpoint")).unwrap();
    copy_dir(&b.join("checkpoint"), &a.join("checkpoint"));
    let o = told(&train_args(&a, 0, 600, &["--resume", "--extend"]));
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("belongs to another run") && e.contains("seed: 0 (the folder's: 1)"), "{e}");
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

#[test]
fn a_second_writer_is_refused_and_a_dead_writers_lock_is_stale() {
    let d = tmp("lock");
    let mut first = spawn(&train_args(&d, 0, 3000, &[]));
    let t0 = Instant::now();
    while !d.join("checkpoint").exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = told(&train_args(&d, 0, 3000, &["--resume"]));
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains(&format!("being written by process {}", first.id())) && e.contains("run.lock"), "{e}");
    signal(&first, libc::SIGKILL);
    first.wait().unwrap();
    assert!(d.join("run.lock").exists(), "kill -9 leaves the lock");
    // Its holder is gone: the next writer takes over.
    let mut second = spawn(&train_args(&d, 0, 3000, &["--resume"]));
    std::thread::sleep(Duration::from_millis(1500));
    assert!(second.try_wait().unwrap().is_none(), "the second writer runs");
    signal(&second, libc::SIGKILL);
    second.wait().unwrap();
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_damaged_checkpoint_is_refused_in_one_line_and_the_previous_one_resumes() {
    let d = tmp("damaged");
    ok(told(&train_args(&d, 0, 600, &[])));
    let model = d.join("checkpoint/model.ot");
    let bytes = std::fs::read(&model).unwrap();
    for damage in ["truncated", "flipped"] {
        let bad: Vec<u8> = if damage == "truncated" {
            bytes[..bytes.len() / 2].to_vec()
        } else {
            let mut b = bytes.clone();
            let mid = b.len() / 2;
            for x in &mut b[mid..(mid + 4096).min(bytes.len())] {
                *x ^= 0x5a;
            }
            b
        };
        std::fs::write(&model, bad).unwrap();
        let o = told(&train_args(&d, 0, 800, &["--resume", "--extend"]));
        let e = stderr(&o);
        assert!(!o.status.success(), "{damage}: {e}");
        assert!(e.contains("checkpoint/model.ot is damaged") && e.contains("--previous-checkpoint"), "{damage}: {e}");
        // The run's first line, then the error in one line, no backtrace.
        let lines: Vec<&str> = e.trim().lines().collect();
        assert!(lines.len() == 2 && lines[0].starts_with("tdmpc2 on Pendulum-v1 (seed 0)"), "{damage}: the run's line and one error line: {e}");
    }
    let o = ok(told(&train_args(&d, 0, 800, &["--resume", "--extend", "--previous-checkpoint"])));
    assert!(o.status.success());
    assert_eq!(head(&d)["status"], "complete");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn extending_a_finished_run_continues_it_as_the_longer_run() {
    let (short, long) = (tmp("ext-400"), tmp("ext-600"));
    ok(told(&train_args(&short, 2, 400, &[])));
    ok(told(&train_args(&long, 2, 600, &[])));
    // The same length again: nothing to do.
    let o = ok(told(&train_args(&short, 2, 400, &["--resume"])));
    assert!(String::from_utf8_lossy(&o.stdout).contains("already complete"));
    // Another length needs --extend; fewer steps than done are refused.
    let o = told(&train_args(&short, 2, 600, &["--resume"]));
    assert!(!o.status.success() && stderr(&o).contains("pass --extend"), "{}", stderr(&o));
    let o = told(&train_args(&short, 2, 200, &["--resume", "--extend"]));
    assert!(!o.status.success() && stderr(&o).contains("cannot be resumed to fewer"), "{}", stderr(&o));
    ok(told(&train_args(&short, 2, 600, &["--resume", "--extend"])));
    assert_eq!(computed(&short), computed(&long));
    let h = head(&short);
    assert_eq!(h["history"][0]["steps_from"], 400);
    assert_eq!(h["history"][0]["steps_to"], 600);
    assert_eq!(h["config"]["steps"], 600);
    // A run that ended inside an episode (700: episodes are 200 steps) goes on from its last
    // episode end, recomputing the rest: 700 then 1000 is 1000 straight.
    let (mid, straight) = (tmp("ext-700"), tmp("ext-1000"));
    ok(told(&train_args(&mid, 2, 700, &[])));
    assert!(mid.join("final").exists(), "the final state of a run that ends inside an episode is kept for told eval");
    ok(told(&train_args(&mid, 2, 1000, &["--resume", "--extend"])));
    ok(told(&train_args(&straight, 2, 1000, &[])));
    assert_eq!(computed(&mid), computed(&straight));
    for d in [short, long, mid, straight] {
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn a_folder_without_a_checkpoint_starts_over_with_resume() {
    let (a, b) = (tmp("nockpt-a"), tmp("nockpt-b"));
    ok(told(&train_args(&a, 4, 400, &[])));
    ok(told(&train_args(&b, 4, 400, &[])));
    // As if b had been killed before its first checkpoint: run.json and rows, no checkpoint.
    for c in ["checkpoint", "checkpoint.prev"] {
        let _ = std::fs::remove_dir_all(b.join(c));
    }
    let mut h = head(&b);
    h["status"] = "running".into();
    std::fs::write(b.join("run.json"), h.to_string()).unwrap();
    let o = ok(told(&train_args(&b, 4, 400, &["--resume"]).into_iter().filter(|a| a != "--quiet").collect::<Vec<_>>()));
    assert!(stderr(&o).contains("has no checkpoint yet") && stderr(&o).contains("starting it over"), "{}", stderr(&o));
    assert_eq!(computed(&a), computed(&b));
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

/// `--until S` stops after the evaluation at S with the rows the whole run has up to S (the run's
/// length still decides its schedules), says so in run.json, and refuses a step that is not an
/// evaluation's.
#[test]
fn until_stops_after_an_evaluation_with_the_whole_runs_rows() {
    let (whole, cut) = (tmp("until-whole"), tmp("until-cut"));
    ok(told(&train_args(&whole, 3, 600, &[])));
    ok(told(&train_args(&cut, 3, 600, &["--until", "400"])));
    let (w, _) = computed(&whole);
    let (c, _) = computed(&cut);
    assert_eq!(c.len(), 4, "header and the rows at 0, 200, 400: {c:?}");
    assert_eq!(c[..], w[..4]);
    assert_eq!(head(&cut)["status"], "stopped at 400 (--until)");
    let bad = told(&train_args(&tmp("until-bad"), 3, 600, &["--until", "300"]));
    assert!(!bad.status.success() && stderr(&bad).contains("--until 300 is not an evaluation step"), "{}", stderr(&bad));
    for d in [whole, cut] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// `told sweep --verify` on a spec's runs: an untouched run is reproduced, a run whose committed
/// second row was changed differs from that step, a run never made cannot be checked; the
/// verdicts are written per spec. A changed number is not a failure of the command.
#[test]
fn verify_tells_reproduced_from_changed_and_unchecked_runs() {
    let dir = tmp("verify");
    std::fs::create_dir_all(&dir).unwrap();
    let runs = dir.join("runs");
    let set: Vec<String> = TINY.iter().map(|s| format!("\"{s}\"")).collect();
    let spec_text = |seeds: &str| {
        format!(
            "name = \"tiny\"\n[run]\nalgos = [\"tdmpc2\"]\ntasks = [\"Pendulum-v1\"]\npreset = \"1\"\nseeds = [{seeds}]\nsteps = 400\neval_every = 200\neval_episodes = 2\nset = [{}]\nout = \"{}\"\n",
            set.join(", "),
            runs.display()
        )
    };
    let spec = dir.join("tiny.toml");
    std::fs::write(&spec, spec_text("0, 1")).unwrap();
    let sp = spec.display().to_string();
    ok(told(&["sweep".into(), sp.clone(), "--profile".into(), "full".into(), "--jobs".into(), "2".into()]));
    // The committed second row of seed 1, one digit changed.
    let csv_path = runs.join("default/seed_1/eval.csv");
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let mut f: Vec<String> = lines[2].split(',').map(String::from).collect();
    f[1] = format!("{}", f[1].parse::<f64>().unwrap() + 0.5);
    lines[2] = f.join(",");
    std::fs::write(&csv_path, lines.join("\n") + "\n").unwrap();
    std::fs::write(&spec, spec_text("0, 1, 2")).unwrap();
    let out = dir.join("verdicts");
    let o = ok(told(&["sweep".into(), "--verify".into(), sp, "--profile".into(), "full".into(), "--verify-out".into(), out.display().to_string()]));
    let table = String::from_utf8_lossy(&o.stdout).into_owned();
    let line = |seed: u32| table.lines().find(|l| l.contains(&format!("tiny/default/seed_{seed}"))).unwrap_or_else(|| panic!("seed {seed}: {table}")).to_string();
    assert!(line(0).starts_with("reproduced") && line(0).contains("steps 0, 200 identical"), "{table}");
    assert!(line(1).starts_with("differs from step 200") && line(1).contains("committed"), "{table}");
    assert!(line(2).starts_with("cannot be checked") && line(2).contains("no run.json"), "{table}");
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("tiny.json")).unwrap()).unwrap();
    let status: Vec<&str> = doc["runs"].as_array().unwrap().iter().map(|r| r["status"].as_str().unwrap()).collect();
    assert_eq!(status, ["reproduced", "differs", "cannot be checked"]);
    assert_eq!(doc["runs"][1]["step"], 200);
    assert_eq!(doc["k"], 2);
    std::fs::remove_dir_all(&dir).unwrap();
}

//! `told sweep --verify SPEC...`: does the current build reproduce the committed runs?
//!
//! For every run a spec points at (under its profile; `quick` by default, the committed runs),
//! the first K evaluations are made again with this build, one thread, into a temporary folder
//! (`told train ... --until STEP`, the same run cut short after the K-th evaluation, so the
//! length and all it schedules are the run's own), and compared with the committed `eval.csv`
//! rows exactly: every column but the wall clock. Each run is then *reproduced*, *differs from
//! step S*, or *cannot be checked* (and why: not run, a folder holding another run, an older
//! file format, a rerun that failed). A changed number is reported, not an error: the command
//! fails only when a spec cannot be read. The verdicts go to `<out>/<spec>.json` as well, which
//! the claims report reads.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::{Value, json};
use told_core::results::{EvalRow, read_eval_csv};

use crate::sweep::{Job, Proc, Profile, jobs, pool, read_spec};

/// What `--verify` found for one run.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// The first `rows` evaluations are the same, to the last digit.
    Reproduced { steps: Vec<u64> },
    /// The first evaluation that is not: its step, and what differs.
    Differs { step: u64, what: String },
    /// Why the run could not be checked.
    Cannot(String),
}

impl Verdict {
    fn status(&self) -> &'static str {
        match self {
            Verdict::Reproduced { .. } => "reproduced",
            Verdict::Differs { .. } => "differs",
            Verdict::Cannot(_) => "cannot be checked",
        }
    }
}

/// The first of `committed`'s rows that `rerun` does not repeat exactly (all columns but
/// `wall_s`; `updates` where both rows have it), as a [`Verdict`]; a rerun with fewer rows
/// differs where its rows end.
pub fn compare(committed: &[EvalRow], rerun: &[EvalRow]) -> Verdict {
    for (i, c) in committed.iter().enumerate() {
        let Some(r) = rerun.get(i) else {
            return Verdict::Cannot(format!("the rerun made {} of the {} evaluations to compare", rerun.len(), committed.len()));
        };
        let fields: [(&str, f64, f64); 7] = [
            ("step", c.step as f64, r.step as f64),
            ("seed", c.seed as f64, r.seed as f64),
            ("episodes", c.episodes as f64, r.episodes as f64),
            ("reward", c.reward, r.reward),
            ("reward_std", c.reward_std, r.reward_std),
            ("reward_min", c.reward_min, r.reward_min),
            ("reward_max", c.reward_max, r.reward_max),
        ];
        // Compared as numbers: the same value written by two builds may be spelt differently.
        if let Some((name, was, now)) = fields.iter().find(|(_, a, b)| a.to_bits() != b.to_bits() && !(a.is_nan() && b.is_nan())) {
            return Verdict::Differs { step: c.step, what: format!("{name} {was} committed, {now} now") };
        }
        // Rows written before the updates column existed have none to compare.
        if let (Some(was), Some(now)) = (c.updates, r.updates)
            && was != now
        {
            return Verdict::Differs { step: c.step, what: format!("updates {was} committed, {now} now") };
        }
    }
    Verdict::Reproduced { steps: committed.iter().map(|r| r.step).collect() }
}

/// A build as `git log --oneline` names it: the commit's first 7 digits (and `-dirty`).
fn short(rev: &str) -> String {
    match rev.split_once('-') {
        Some((hash, rest)) if hash.len() > 7 => format!("{}-{rest}", &hash[..7]),
        _ if rev.len() > 7 && rev.chars().all(|c| c.is_ascii_hexdigit()) => rev[..7].to_string(),
        _ => rev.to_string(),
    }
}

/// A run to rerun: its job, its committed rows to compare, and where the rerun stops.
struct Check {
    job: Job,
    build: String,
    incomplete: bool,
    rows: Vec<EvalRow>,
    /// The committed run's `run.json` `machine`.
    machine: Value,
}

/// What a differing verdict adds about the CPU kinds: the committed run's (`machine`, its
/// `run.json`'s) against this machine's (`here`: [`told_core::results::cpu_kind`]). libtorch's
/// kernels round differently on another kind, so a run repeats bit for bit on its own only:
/// "" when the kinds are the same.
pub fn cpu_note(machine: &Value, here: &(Option<String>, Option<String>)) -> String {
    let kind = |id: Option<&str>, simd: Option<&str>| format!("{} ({})", simd.unwrap_or("?"), id.unwrap_or("?"));
    let ours = kind(here.0.as_deref(), here.1.as_deref());
    match (machine["cpu_id"].as_str(), machine["simd"].as_str()) {
        (Some(id), Some(simd)) if here.0.as_deref() == Some(id) && here.1.as_deref() == Some(simd) => String::new(),
        (Some(id), Some(simd)) => format!("; made on another CPU kind, {}, rerun on {ours}: a run repeats bit for bit on its own kind only", kind(Some(id), Some(simd))),
        _ => format!("; its run.json does not record its CPU kind (rerun on {ours}): a run repeats bit for bit on its own kind only"),
    }
}

/// What can be said about a run before anything reruns: `Err` is why it cannot be checked.
fn prepare(job: &Job, k: usize) -> Result<Check, String> {
    if job.lightzero().is_some() {
        return Err("a LightZero run: --verify reruns told train runs only".into());
    }
    let run_json = job.dir.join("run.json");
    let text = std::fs::read_to_string(&run_json).map_err(|_| format!("not run: {} has no run.json", job.dir.display()))?;
    let head: Value = serde_json::from_str(&text).map_err(|e| format!("its run.json cannot be read ({e})"))?;
    job.matches(&head).map_err(|d| format!("the folder holds a run other than the spec's ({d})"))?;
    let rows = read_eval_csv(&job.dir.join("eval.csv")).map_err(|e| format!("its eval.csv cannot be read ({e})"))?;
    if rows.is_empty() {
        return Err("it has no evaluation yet".into());
    }
    Ok(Check {
        job: job.clone(),
        build: head["git_revision"].as_str().unwrap_or("unknown").to_string(),
        incomplete: head["status"] != "complete",
        rows: rows.into_iter().take(k).collect(),
        machine: head["machine"].clone(),
    })
}

/// Options of `told sweep --verify`.
pub struct VerifyOptions<'a> {
    /// Evaluations to compare a run.
    pub evals: usize,
    /// Reruns at a time.
    pub jobs: usize,
    /// Only the first this many checkable runs of each spec.
    pub sample: Option<usize>,
    /// Where each spec's verdicts go (`<out>/<spec>.json`); `None`: nowhere.
    pub out: Option<&'a Path>,
}

/// `told sweep --verify`.
pub fn verify_cmd(specs: &[PathBuf], profile: Profile, opts: &VerifyOptions<'_>) -> anyhow::Result<()> {
    let build = told_core::results::git_revision();
    let here = told_core::results::cpu_kind(&std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default());
    // Every spec's runs; a folder two specs share is rerun once.
    let mut per_spec: Vec<(String, Vec<(Job, Result<Check, String>)>)> = Vec::new();
    for path in specs {
        let spec = read_spec(path)?;
        let mut taken = 0;
        let mut runs = Vec::new();
        for job in jobs(&spec, profile)? {
            let prepared = prepare(&job, opts.evals);
            if opts.sample.is_some_and(|n| taken >= n) {
                continue;
            }
            if prepared.is_ok() || opts.sample.is_none() {
                taken += prepared.is_ok() as usize;
                runs.push((job, prepared));
            }
        }
        per_spec.push((spec.name.clone(), runs));
    }
    let mut todo: BTreeMap<PathBuf, usize> = BTreeMap::new();
    let mut checks: Vec<&Check> = Vec::new();
    for (_, runs) in &per_spec {
        for (job, c) in runs {
            if let Ok(c) = c {
                if !todo.contains_key(&job.dir) {
                    todo.insert(job.dir.clone(), checks.len());
                    checks.push(c);
                }
            }
        }
    }
    let tmp = std::env::temp_dir().join(format!("told-verify-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let procs: Vec<Proc> = checks
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let dir = tmp.join(i.to_string());
            let rerun = Job { dir: dir.clone(), ..c.job.clone() };
            let mut args = rerun.train_args(false);
            let until = c.rows.last().map_or(0, |r| r.step);
            args.extend(["--until".into(), until.to_string(), "--threads".into(), "1".into()]);
            Proc { label: c.job.label.clone(), args, log: tmp.join(format!("{i}.log")), note: "", gpu_share: None }
        })
        .collect();
    eprintln!(
        "==> verifying {} runs against build {}: their first {} evaluations again, one thread, {} at a time",
        checks.len(),
        short(&build),
        opts.evals,
        opts.jobs
    );
    let told = crate::told_exe()?;
    let mut verdicts: Vec<Option<Verdict>> = vec![None; checks.len()];
    pool(&told, &procs, opts.jobs, |i, ok, secs| {
        let rerun = read_eval_csv(&tmp.join(i.to_string()).join("eval.csv")).unwrap_or_default();
        let v = if !ok && rerun.len() < checks[i].rows.len() {
            let log = std::fs::read_to_string(&procs[i].log).unwrap_or_default();
            let last = log.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no output").trim().to_string();
            Verdict::Cannot(format!("the rerun failed: {last}"))
        } else {
            compare(&checks[i].rows, &rerun)
        };
        eprintln!("    {:<18} {} ({secs:.0} s)", v.status(), procs[i].label);
        verdicts[i] = Some(v);
    });
    let _ = std::fs::remove_dir_all(&tmp);

    println!("\n{:<28} {:<60} {:<14} detail", "verdict", "run", "its build");
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for (name, runs) in &per_spec {
        let mut lines = Vec::new();
        for (job, prepared) in runs {
            let (v, run_build, incomplete, cpu) = match prepared {
                Err(why) => (Verdict::Cannot(why.clone()), String::new(), false, String::new()),
                Ok(c) => (verdicts[todo[&job.dir]].clone().unwrap_or(Verdict::Cannot("not rerun".into())), c.build.clone(), c.incomplete, cpu_note(&c.machine, &here)),
            };
            let partial = if incomplete { " (the committed run is not complete)" } else { "" };
            let (head, step, detail) = match &v {
                Verdict::Reproduced { steps } => {
                    ("reproduced".to_string(), Value::Null, format!("evaluations at steps {} identical{partial}", steps.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")))
                }
                Verdict::Differs { step, what } => (format!("differs from step {step}"), json!(step), format!("{what}{partial}{cpu}")),
                Verdict::Cannot(why) => ("cannot be checked".to_string(), Value::Null, why.clone()),
            };
            *counts.entry(v.status()).or_default() += 1;
            println!("{head:<28} {:<60} {:<14} {detail}", job.label, short(&run_build));
            lines.push(json!({"dir": job.dir, "label": job.label, "build": run_build, "status": v.status(), "step": step, "why": detail}));
        }
        if let Some(out) = opts.out {
            std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
            let doc = json!({"spec": name, "profile": profile.name(), "revision": build, "k": opts.evals, "time": told_core::results::now_rfc3339(), "runs": lines});
            told_core::results::write_atomic(&out.join(format!("{name}.json")), serde_json::to_string_pretty(&doc)?.as_bytes())?;
        }
    }
    let said: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    println!("\n==> build {}: {}{}", short(&build), said.join(", "), opts.out.map_or(String::new(), |o| format!("; verdicts in {}/<spec>.json", o.display())));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(step: u64, reward: f64) -> EvalRow {
        EvalRow { step, reward, seed: 0, reward_std: 1.0, reward_min: reward - 1.0, reward_max: reward + 1.0, episodes: 10, wall_s: step as f64, updates: None }
    }

    #[test]
    fn a_differing_run_says_whether_it_was_made_on_another_cpu_kind() {
        let here = (Some("AuthenticAMD family 26 model 2 stepping 1".to_string()), Some("avx512f".to_string()));
        let same = json!({"cpu": "AMD EPYC", "cpu_id": "AuthenticAMD family 26 model 2 stepping 1", "simd": "avx512f"});
        assert_eq!(cpu_note(&same, &here), "");
        let other = json!({"cpu": "AMD EPYC", "cpu_id": "AuthenticAMD family 25 model 1 stepping 1", "simd": "avx2"});
        let note = cpu_note(&other, &here);
        assert!(note.contains("another CPU kind, avx2 (AuthenticAMD family 25 model 1 stepping 1), rerun on avx512f (AuthenticAMD family 26"), "{note}");
        let older = json!({"cpu": "AMD EPYC", "cores": 2});
        assert!(cpu_note(&older, &here).contains("does not record its CPU kind"), "{}", cpu_note(&older, &here));
        // The same generation with other vector instructions (a VM that masks AVX-512) is another kind.
        let masked = json!({"cpu_id": "AuthenticAMD family 26 model 2 stepping 1", "simd": "avx2"});
        assert!(cpu_note(&masked, &here).contains("another CPU kind"));
    }

    #[test]
    fn rows_compare_exactly_but_for_the_wall_clock() {
        let committed = [row(0, 10.0), row(250, 38.3)];
        let mut same = committed.to_vec();
        same[1].wall_s = 999.0;
        assert_eq!(compare(&committed, &same), Verdict::Reproduced { steps: vec![0, 250] });
        let mut off = committed.to_vec();
        off[1].reward_max = f64::from_bits(off[1].reward_max.to_bits() + 1);
        match compare(&committed, &off) {
            Verdict::Differs { step: 250, what } => assert!(what.starts_with("reward_max"), "{what}"),
            v => panic!("one ulp of reward_max must differ at 250: {v:?}"),
        }
        assert!(matches!(compare(&committed, &committed[..1]), Verdict::Cannot(_)));
        // Updates count where both rows have them; an old row without them compares the rest.
        let counted: Vec<EvalRow> = committed.iter().map(|r| r.clone().with_updates(Some(r.step))).collect();
        assert_eq!(compare(&committed, &counted), Verdict::Reproduced { steps: vec![0, 250] });
        let mut fewer = counted.clone();
        fewer[1].updates = Some(249);
        match compare(&counted, &fewer) {
            Verdict::Differs { step: 250, what } => assert!(what.starts_with("updates"), "{what}"),
            v => panic!("a different update count must differ at 250: {v:?}"),
        }
    }
}

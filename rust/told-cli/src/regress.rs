//! `told regress`: the short learning runs of `benchmarks/regression.toml`, each with a return
//! threshold; fails with a table when any is missed. The runs go through the sweep's pool.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde::Deserialize;

use crate::sweep::{self, Job, RunOptions};

/// `benchmarks/regression.toml`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegressionFile {
    /// What the file is for (printed above the table).
    #[serde(default)]
    pub description: String,
    pub check: Vec<Check>,
}

/// One check: a run configuration over some seeds, a statistic of its eval returns, a threshold.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Check {
    pub name: String,
    pub algo: String,
    pub task: String,
    #[serde(default = "default_preset")]
    pub preset: String,
    pub seeds: Vec<u64>,
    pub steps: u64,
    pub eval_every: Option<u64>,
    pub eval_episodes: Option<usize>,
    #[serde(default)]
    pub set: Vec<String>,
    /// `final` (the last evaluation) or `best` (the best evaluation) of each seed, averaged over
    /// seeds; or `lowest` (the lowest evaluation at or after env step `from`) of each seed, and
    /// the lowest over seeds: the check then passes when every seed held the threshold from
    /// `from` on.
    pub metric: Metric,
    /// For `lowest`: the first env step whose evaluation counts (required there, refused
    /// elsewhere).
    pub from: Option<u64>,
    /// The check passes when the metric is at least this.
    pub threshold: f64,
    /// How the threshold was chosen (measured values, margin).
    #[serde(default)]
    pub why: String,
}

fn default_preset() -> String {
    "tdmpc2".into()
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Metric {
    Final,
    Best,
    Lowest,
}

impl Check {
    fn jobs(&self, out: &Path) -> Vec<Job> {
        let slug: String = self.name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
        self.seeds
            .iter()
            .map(|&seed| Job {
                label: format!("regress/{slug}/seed_{seed}"),
                algo: self.algo.clone(),
                task: self.task.clone(),
                seed,
                steps: self.steps,
                preset: self.preset.clone(),
                set: self.set.clone(),
                eval_every: self.eval_every,
                eval_episodes: self.eval_episodes,
                action_repeat: None,
                dir: out.join(&slug).join(format!("seed_{seed}")),
                runs_per_gpu: 1,
                probe: false,
            })
            .collect()
    }
}

impl Check {
    /// The metric of one run's eval rows (none when no evaluation counts).
    pub fn metric_of(&self, rows: &[told_core::results::EvalRow]) -> Option<f64> {
        match self.metric {
            Metric::Final => rows.last().map(|r| r.reward),
            Metric::Best => rows.iter().map(|r| r.reward).reduce(f64::max),
            Metric::Lowest => {
                let from = self.from.unwrap_or(0);
                // A run that stopped before `from` holds nothing.
                if rows.last().is_none_or(|r| r.step < from) {
                    return None;
                }
                rows.iter().filter(|r| r.step >= from).map(|r| r.reward).reduce(f64::min)
            }
        }
    }

    /// The seeds' metrics as one value: their mean, or for `lowest` their minimum.
    pub fn combine(&self, per_seed: &[Option<f64>]) -> Option<f64> {
        if per_seed.is_empty() || per_seed.iter().any(Option::is_none) {
            return None;
        }
        let v = per_seed.iter().flatten().copied();
        Some(if self.metric == Metric::Lowest { v.reduce(f64::min)? } else { v.sum::<f64>() / per_seed.len() as f64 })
    }

    /// A `from` with any metric but `lowest`, or `lowest` without one, is refused.
    fn validate(&self) -> anyhow::Result<()> {
        match (self.metric, self.from) {
            (Metric::Lowest, None) => bail!("metric \"lowest\" needs `from`: the first env step whose evaluation must hold the threshold"),
            (Metric::Final | Metric::Best, Some(_)) => bail!("`from` is read by metric \"lowest\" only; remove it, or set metric = \"lowest\""),
            (Metric::Lowest, Some(f)) if f > self.steps => bail!("`from` ({f}) is after the run's last step ({})", self.steps),
            _ => Ok(()),
        }
    }
}

/// One row of the result table.
pub struct Verdict {
    pub name: String,
    pub per_seed: Vec<Option<f64>>,
    pub value: Option<f64>,
    pub threshold: f64,
    pub metric: Metric,
    /// The first env step a `lowest` metric reads.
    pub from: Option<u64>,
    /// Why a seed has no value: (seed, cause), printed under the table.
    pub causes: Vec<(u64, String)>,
}

impl Verdict {
    pub fn pass(&self) -> bool {
        self.value.is_some_and(|v| v >= self.threshold)
    }
}

/// Why a run left no metric: its folder holds another run, its run.json's status (`failed: ...`),
/// or else the last line of its log (`error: ...` when there is one).
pub fn failure_cause(job: &Job) -> String {
    if let Err(e) = sweep::state(job) {
        return format!("{e:#}");
    }
    let status = std::fs::read_to_string(job.dir.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|h| h["status"].as_str().map(str::to_string));
    if let Some(st) = status.as_deref().filter(|st| *st != "running" && *st != "complete") {
        return st.to_string();
    }
    let log = sweep::log_path(job);
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().flat_map(|l| l.rsplit('\r').next()).map(str::trim).filter(|l| !l.is_empty()).collect();
    let last = lines.iter().rev().find(|l| l.starts_with("error:")).or(lines.last());
    match (last, status.as_deref()) {
        (Some(l), _) => format!("{} (the end of {})", short(l), log.display()),
        (None, Some("complete")) => format!("complete, but {} has no evaluation", job.dir.join("eval.csv").display()),
        (None, Some(st)) => format!("{st}, and {} is empty", log.display()),
        (None, None) => format!("it did not run: no run.json and no log in {}", job.dir.display()),
    }
}

/// At most 300 characters of a log line.
fn short(line: &str) -> String {
    if line.chars().count() <= 300 { line.to_string() } else { format!("{}...", line.chars().take(297).collect::<String>()) }
}

/// The table `told regress` prints, with the cause of each missing value under it.
pub fn table(verdicts: &[Verdict]) -> String {
    let f = |v: Option<f64>| v.map_or("missing".to_string(), |v| format!("{v:.1}"));
    let mut s = String::from("| check | metric | per seed | mean | threshold | result |\n|---|---|---|---|---|---|\n");
    for v in verdicts {
        let seeds: Vec<String> = v.per_seed.iter().map(|x| f(*x)).collect();
        let metric = match v.from {
            Some(from) => format!("{:?} from {from}", v.metric),
            None => format!("{:?}", v.metric),
        };
        s += &format!(
            "| {} | {metric} | {} | {} | {:.1} | {} |\n",
            v.name,
            seeds.join(" / "),
            f(v.value),
            v.threshold,
            if v.pass() { "pass" } else { "FAIL" }
        );
    }
    for v in verdicts {
        for (seed, cause) in &v.causes {
            s += &format!("\n{} seed {seed} missing: {cause}", v.name);
        }
    }
    if verdicts.iter().any(|v| !v.causes.is_empty()) {
        s += "\n";
    }
    s
}

/// `told regress`.
pub fn regress_cmd(spec: &Path, out: Option<PathBuf>, jobs: usize, only: &[String]) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(spec).with_context(|| format!("reading {}", spec.display()))?;
    let file: RegressionFile = toml::from_str(&text).with_context(|| format!("{} is not a valid regression file", spec.display()))?;
    let checks: Vec<&Check> = file.check.iter().filter(|c| only.is_empty() || only.iter().any(|o| c.name.contains(o.as_str()))).collect();
    if checks.is_empty() {
        bail!("no check of {} matches {only:?}", spec.display());
    }
    // A fresh folder unless one is given (then complete runs are reused, as in a sweep); a
    // fresh one is removed when every check passes, and kept to look into when one fails.
    let temporary = out.is_none();
    let out = match out {
        Some(o) => o,
        None => {
            let d = std::env::temp_dir().join(format!("told-regress-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            d
        }
    };
    // What `told train` would refuse fails here, before any run starts.
    for c in &checks {
        c.validate()
            .and_then(|()| sweep::check_algo_and_task(&c.algo, &c.task))
            .and_then(|()| crate::run_config(&c.preset, c.eval_every, c.eval_episodes, &c.set, c.steps).map(drop))
            .with_context(|| format!("{}: check '{}'", spec.display(), c.name))?;
    }
    let all: Vec<Job> = checks.iter().flat_map(|c| c.jobs(&out)).collect();
    let t0 = std::time::Instant::now();
    let outcomes = sweep::execute(&all, &RunOptions { jobs, ray: None, rerun: None, dry_run: false, placement: sweep::Placement::Cpu, device: "cpu" })?;
    let run_failures = sweep::report(&outcomes).err();
    let mut verdicts = Vec::new();
    for c in &checks {
        let jobs = c.jobs(&out);
        let per_seed: Vec<Option<f64>> =
            jobs.iter().map(|j| told_core::results::read_eval_csv(&j.dir.join("eval.csv")).ok().and_then(|rows| c.metric_of(&rows))).collect();
        let value = c.combine(&per_seed);
        let causes = jobs.iter().zip(&per_seed).filter(|(_, v)| v.is_none()).map(|(j, _)| (j.seed, failure_cause(j))).collect();
        verdicts.push(Verdict { name: c.name.clone(), per_seed, value, threshold: c.threshold, metric: c.metric, from: c.from, causes });
    }
    println!("\nRegression checks ({}, runs in {}, {:.0} s). {}\n", spec.display(), out.display(), t0.elapsed().as_secs_f64(), file.description.trim());
    print!("{}", table(&verdicts));
    let failed: Vec<&str> = verdicts.iter().filter(|v| !v.pass()).map(|v| v.name.as_str()).collect();
    for c in checks.iter().filter(|c| failed.contains(&c.name.as_str())) {
        println!("\n{} missed {:.1}; the threshold was chosen so: {}", c.name, c.threshold, c.why.trim());
    }
    if let Some(e) = run_failures {
        bail!("{e}; checks missed: {failed:?}");
    }
    if !failed.is_empty() {
        bail!("{} of {} regression checks missed their threshold: {}", failed.len(), verdicts.len(), failed.join(", "));
    }
    println!("\nall {} regression checks passed", verdicts.len());
    if temporary {
        let _ = std::fs::remove_dir_all(&out);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use told_core::results::EvalRow;

    fn check(metric: &str, more: &str) -> Check {
        toml::from_str(&format!("name = \"c\"\nalgo = \"random\"\ntask = \"CartPole-v0\"\nseeds = [0]\nsteps = 4\nmetric = \"{metric}\"\nthreshold = 0\n{more}")).unwrap()
    }

    #[test]
    fn metrics_and_table() {
        let rows: Vec<EvalRow> = [1.0, 5.0, 3.0, 4.0].iter().enumerate().map(|(i, &r)| EvalRow::from_returns(i as u64, 0, &[r], 0.0)).collect();
        assert_eq!(check("final", "").metric_of(&rows), Some(4.0));
        assert_eq!(check("best", "").metric_of(&rows), Some(5.0));
        assert_eq!(check("best", "").metric_of(&[]), None);
        // The lowest evaluation from step 1 on (the 1.0 at step 0 does not count), and none for
        // a run that stopped before its `from`.
        let lowest = check("lowest", "from = 1");
        assert_eq!(lowest.metric_of(&rows), Some(3.0));
        assert_eq!(lowest.metric_of(&rows[..1]), None);
        assert_eq!(check("lowest", "from = 3").metric_of(&rows), Some(4.0));
        // Seeds combine as their mean, and for `lowest` as their minimum: every seed must hold.
        assert_eq!(check("final", "").combine(&[Some(2.0), Some(4.0)]), Some(3.0));
        assert_eq!(lowest.combine(&[Some(196.0), Some(200.0)]), Some(196.0));
        assert_eq!(lowest.combine(&[Some(196.0), None]), None);
        let v = [
            Verdict { name: "a".into(), per_seed: vec![Some(2.0), Some(4.0)], value: Some(3.0), threshold: 2.5, metric: Metric::Best, from: None, causes: vec![] },
            Verdict { name: "b".into(), per_seed: vec![None], value: None, threshold: 0.0, metric: Metric::Final, from: None, causes: vec![] },
            Verdict { name: "h".into(), per_seed: vec![Some(196.0), Some(200.0)], value: Some(196.0), threshold: 195.0, metric: Metric::Lowest, from: Some(4000), causes: vec![] },
        ];
        let t = table(&v);
        assert!(t.contains("| a | Best | 2.0 / 4.0 | 3.0 | 2.5 | pass |"), "{t}");
        assert!(t.contains("| b | Final | missing | missing | 0.0 | FAIL |"), "{t}");
        assert!(t.contains("| h | Lowest from 4000 | 196.0 / 200.0 | 196.0 | 195.0 | pass |"), "{t}");
    }

    #[test]
    fn from_goes_with_the_lowest_metric_only() {
        assert!(check("lowest", "from = 2").validate().is_ok());
        assert!(check("lowest", "").validate().unwrap_err().to_string().contains("needs `from`"));
        assert!(check("final", "from = 2").validate().unwrap_err().to_string().contains("read by metric \"lowest\" only"));
        assert!(check("lowest", "from = 5").validate().unwrap_err().to_string().contains("after the run's last step"));
    }

    #[test]
    fn a_failed_run_shows_its_cause_under_the_table() {
        let dir = std::env::temp_dir().join(format!("told-regress-cause-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let check: Check = toml::from_str(
            "name = \"c\"\nalgo = \"random\"\ntask = \"Pendulum-v1\"\nseeds = [0, 1, 2]\nsteps = 10\nmetric = \"final\"\nthreshold = 0\n",
        )
        .unwrap();
        let jobs = check.jobs(&dir);
        // Seed 0: run.json says how it failed. Seed 1: it died before run.json; its log says why.
        let agent = serde_json::to_value(crate::run_config("tdmpc2", None, None, &[], 10).unwrap()).unwrap();
        let head = serde_json::json!({"status": "failed: the value loss is NaN at env step 7", "config": {"algo": "random", "env": "Pendulum-v1", "seed": 0, "steps": 10, "preset": "tdmpc2", "agent": agent}});
        std::fs::create_dir_all(&jobs[0].dir).unwrap();
        std::fs::write(jobs[0].dir.join("run.json"), head.to_string()).unwrap();
        std::fs::create_dir_all(&jobs[1].dir).unwrap();
        std::fs::write(sweep::log_path(&jobs[1]), "starting\nerror: tdmpc2 needs a continuous (Box) action space\n\n").unwrap();
        let causes: Vec<(u64, String)> = jobs.iter().map(|j| (j.seed, failure_cause(j))).collect();
        let v = [Verdict { name: "c".into(), per_seed: vec![None; 3], value: None, threshold: 0.0, metric: Metric::Final, from: None, causes }];
        let t = table(&v);
        assert!(t.contains("| c | Final | missing / missing / missing | missing | 0.0 | FAIL |"), "{t}");
        assert!(t.contains("c seed 0 missing: failed: the value loss is NaN at env step 7"), "{t}");
        assert!(t.contains("c seed 1 missing: error: tdmpc2 needs a continuous (Box) action space (the end of"), "{t}");
        assert!(t.contains("c seed 2 missing: it did not run"), "{t}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_committed_regression_file_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benchmarks/regression.toml");
        let file: RegressionFile = toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let names: Vec<(&str, &str)> = file.check.iter().map(|c| (c.algo.as_str(), c.task.as_str())).collect();
        assert!(names.contains(&("told-zero", "CartPole-v1")) && names.contains(&("tdmpc2", "Pendulum-v1")), "{names:?}");
        for c in &file.check {
            assert!(!c.why.is_empty(), "{}: say how the threshold was chosen", c.name);
            c.validate().unwrap();
            sweep::check_algo_and_task(&c.algo, &c.task).unwrap();
            crate::run_config(&c.preset, c.eval_every, c.eval_episodes, &c.set, c.steps).unwrap();
            for j in c.jobs(Path::new("/tmp")) {
                j.train_args(false);
            }
        }
    }
}

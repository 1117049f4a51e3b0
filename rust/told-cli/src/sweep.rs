//! `told sweep SPEC.toml...`: every (algorithm, task, setting, seed) of experiment specs
//! (`benchmarks/*.toml`, described in `benchmarks/README.md`), one `told train` process a run, on
//! a local pool sized to the machine or on a Ray cluster.
//!
//! A run whose folder holds a complete `run.json` matching the job (algo, env, seed, steps,
//! preset, eval cadence and every key the spec sets) is skipped; an interrupted one is resumed
//! from its checkpoint (`told train --resume`), or started again when it has none yet; a
//! complete run that does not match is an error naming the difference (delete the folder, or
//! point the spec's `out` elsewhere).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use serde::Deserialize;
use serde_json::{Value, json};
use told_core::config::Config;

use crate::stream::Target;

/// Run parameters: the spec's `[run]` table (the paper's settings, `--profile full`), with the
/// `[quick]` table's keys on top for `--profile quick` (the committed CPU-sized runs), and the
/// `[fresh]` table's on top of those for `--profile fresh` (the from-scratch reproduction of
/// `run_ablations.sh --quick`: its own `out`, default `runs/fresh/<spec>`, outside results/).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Algorithms (`told train --algo`).
    pub algos: Option<Vec<String>>,
    /// Env ids.
    pub tasks: Option<Vec<String>>,
    /// Config preset.
    pub preset: Option<String>,
    /// Run seeds.
    pub seeds: Option<Vec<u64>>,
    /// Env steps a run.
    pub steps: Option<u64>,
    /// Evaluate every this many env steps.
    pub eval_every: Option<u64>,
    /// Episodes an evaluation.
    pub eval_episodes: Option<usize>,
    /// Config overrides for every run (each setting's come after).
    pub set: Option<Vec<String>>,
    /// dm_control action repeat.
    pub action_repeat: Option<usize>,
    /// Where the runs go: `<out>/<variant>/seed_<N>` (default `results/<profile>/<name>`).
    pub out: Option<String>,
    /// What a reader of the figure must know about this profile (e.g. "10k steps, not 100k").
    pub note: Option<String>,
    /// Runs that share one GPU under `told sweep --device cuda|auto` (default 1): each run takes
    /// 1/N of a GPU, locally and as Ray's fractional `num_gpus`.
    pub runs_per_gpu: Option<usize>,
    /// Train every run with `--probe` (probe.jsonl: what the search and the model saw at each
    /// evaluation step; told-zero and told). It changes none of the runs' numbers.
    pub probe: Option<bool>,
}

impl Params {
    fn over(&self, top: &Params) -> Params {
        Params {
            algos: top.algos.clone().or_else(|| self.algos.clone()),
            tasks: top.tasks.clone().or_else(|| self.tasks.clone()),
            preset: top.preset.clone().or_else(|| self.preset.clone()),
            seeds: top.seeds.clone().or_else(|| self.seeds.clone()),
            steps: top.steps.or(self.steps),
            eval_every: top.eval_every.or(self.eval_every),
            eval_episodes: top.eval_episodes.or(self.eval_episodes),
            set: top.set.clone().or_else(|| self.set.clone()),
            action_repeat: top.action_repeat.or(self.action_repeat),
            out: top.out.clone().or_else(|| self.out.clone()),
            note: top.note.clone().or_else(|| self.note.clone()),
            runs_per_gpu: top.runs_per_gpu.or(self.runs_per_gpu),
            probe: top.probe.or(self.probe),
        }
    }
}

/// One ablation setting: a name (the variant's folder) and its config overrides.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setting {
    pub name: String,
    #[serde(default)]
    pub set: Vec<String>,
    /// A label for plots (default: the name; `told sweep --status` reports it as `variant_label`).
    pub label: Option<String>,
    /// Config overrides of this setting under `--profile quick` only (after `set`).
    #[serde(default)]
    pub quick_set: Vec<String>,
    /// `false`: not run under `--profile quick` (to keep it CPU-sized; its folder name stays
    /// the same, and the report says which claims could not be checked), nor under fresh.
    #[serde(default = "yes")]
    pub quick: bool,
    /// `false`: not run under `--profile fresh` (the reproduction's time budget).
    #[serde(default = "yes")]
    pub fresh: bool,
}

fn yes() -> bool {
    true
}

/// An experiment spec file. `figure`, `title`, `description`, `plot` and `claims` are read by
/// `told_harness.plots` (figures and the report); they are declared here so that a
/// misspelt key is refused.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
pub struct Spec {
    pub name: String,
    pub figure: Option<String>,
    pub title: Option<String>,
    #[serde(default)]
    pub description: String,
    pub run: Params,
    pub quick: Option<Params>,
    pub fresh: Option<Params>,
    /// The seeds the spec's settings were chosen on, and what was chosen: verdicts on them are
    /// not findings (the report marks them).
    pub tuning: Option<Tuning>,
    #[serde(default)]
    pub settings: Vec<Setting>,
    pub plot: Option<toml::Value>,
    #[serde(default)]
    pub claims: Vec<toml::Value>,
}

/// A spec's `[tuning]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
pub struct Tuning {
    /// The seeds any of the spec's settings were chosen on (empty: none was tuned).
    pub seeds: Vec<u64>,
    /// What was chosen on them.
    #[serde(default)]
    pub what: String,
}

/// `full` (the spec's `[run]`), `quick` (`[run]` with `[quick]` on top: the committed runs) or
/// `fresh` (`quick` with `[fresh]` on top: a reproduction from scratch, outside results/).
#[derive(Copy, Clone, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Profile {
    Quick,
    Fresh,
    Full,
}

impl Profile {
    pub fn name(self) -> &'static str {
        match self {
            Profile::Quick => "quick",
            Profile::Fresh => "fresh",
            Profile::Full => "full",
        }
    }
}

/// Reads and checks a spec file: every run of both profiles must be one `told train` accepts
/// (algorithm, env id, preset, `set` keys and values), so that a bad spec fails here, under
/// `--dry-run` too, and not inside a run's log.
pub fn read_spec(path: &Path) -> anyhow::Result<Spec> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let spec: Spec = toml::from_str(&text).with_context(|| format!("{} is not a valid experiment spec (see benchmarks/README.md)", path.display()))?;
    for profile in [Profile::Full, Profile::Quick, Profile::Fresh] {
        jobs(&spec, profile).with_context(|| format!("{} (--profile {})", path.display(), profile.name()))?;
    }
    Ok(spec)
}

/// The `--algo` names `told train` accepts.
/// A spec's algo `lightzero:<algo>`: LightZero's own algorithm, run by `told lightzero`.
pub const LIGHTZERO: &str = "lightzero:";
/// The LightZero algorithms `lightzero:<algo>` takes.
pub const LIGHTZERO_ALGOS: [&str; 4] = ["muzero", "efficientzero", "gumbel_muzero", "sampled_efficientzero"];

fn algo_names() -> Vec<&'static str> {
    use clap::ValueEnum;
    crate::Algo::value_variants().iter().map(|a| a.name()).collect()
}

/// Refuses an algorithm or env id that `told train` would refuse: the error names the bad
/// value, the close ones ("did you mean") and where the valid ones are.
pub fn check_algo_and_task(algo: &str, task: &str) -> anyhow::Result<()> {
    if let Some(lz) = algo.strip_prefix(LIGHTZERO) {
        if !LIGHTZERO_ALGOS.contains(&lz) {
            bail!("unknown LightZero algo '{algo}'; the LightZero algos are {}", LIGHTZERO_ALGOS.map(|a| format!("{LIGHTZERO}{a}")).join(", "));
        }
        crate::sez_task(task)?;
        return Ok(());
    }
    let names = algo_names();
    if !names.contains(&algo) {
        let close: Vec<String> = told_envs::closest(algo, names.iter().copied(), |n| 1.max(n.len() / 3)).iter().map(|n| format!("'{n}'")).collect();
        let hint = if close.is_empty() { String::new() } else { format!(" (did you mean {}?)", close.join(" or ")) };
        bail!("unknown algo '{algo}'{hint}; the algos are {}", names.join(", "));
    }
    // Named ids, and any gym:<ID> or dmc:<domain>-<task> (those are checked when their backend starts).
    let named = told_envs::registry().iter().any(|e| e.id == task);
    if !named && !task.starts_with("gym:") && !task.starts_with("dmc:") {
        // Not a native id: `make` refuses it at once, with the close ids, without starting Python.
        if let Err(e) = told_envs::make(task, &told_envs::EnvOptions::default()) {
            bail!("{e}");
        }
    }
    Ok(())
}

/// One run of a sweep.
#[derive(Clone, Debug)]
pub struct Job {
    /// `<spec>/<variant>/seed_<N>`, for messages.
    pub label: String,
    pub algo: String,
    pub task: String,
    pub seed: u64,
    pub steps: u64,
    pub preset: String,
    pub set: Vec<String>,
    pub eval_every: Option<u64>,
    pub eval_episodes: Option<usize>,
    pub action_repeat: Option<usize>,
    pub dir: PathBuf,
    /// Runs sharing one GPU when the sweep runs on GPUs (the spec's `runs_per_gpu`).
    pub runs_per_gpu: usize,
    /// `told train --probe`.
    pub probe: bool,
}

impl Job {
    /// LightZero's own algorithm (`lightzero:<algo>`), run by `told lightzero`.
    pub fn lightzero(&self) -> Option<&str> {
        self.algo.strip_prefix(LIGHTZERO)
    }

    /// The `told train` arguments of this run (`told lightzero`'s for a LightZero job: no
    /// preset, action repeat or probe; `--set` changes the zoo config).
    pub fn train_args(&self, resume: bool) -> Vec<String> {
        let lightzero = self.lightzero();
        let (command, algo) = match lightzero {
            Some(lz) => ("lightzero", lz.to_string()),
            None => ("train", self.algo.clone()),
        };
        let mut a: Vec<String> = vec![command.into(), "--algo".into(), algo, "--env".into(), self.task.clone()];
        a.extend(["--seed".into(), self.seed.to_string(), "--steps".into(), self.steps.to_string()]);
        if lightzero.is_none() {
            a.extend(["--preset".into(), self.preset.clone()]);
        }
        if let Some(n) = self.eval_every {
            a.extend(["--eval-every".into(), n.to_string()]);
        }
        if let Some(n) = self.eval_episodes {
            a.extend(["--eval-episodes".into(), n.to_string()]);
        }
        if let Some(n) = self.action_repeat.filter(|_| lightzero.is_none()) {
            a.extend(["--action-repeat".into(), n.to_string()]);
        }
        for s in &self.set {
            a.extend(["--set".into(), s.clone()]);
        }
        a.extend(["--out".into(), self.dir.display().to_string(), "--quiet".into()]);
        if self.probe && lightzero.is_none() {
            a.push("--probe".into());
        }
        if resume {
            a.push("--resume".into());
        }
        a
    }

    /// Whether the folder's `run.json` describes this job; `Err` names the first difference.
    pub fn matches(&self, head: &Value) -> Result<(), String> {
        let c = &head["config"];
        let same = |what: &str, have: &Value, want: Value| if *have == want { Ok(()) } else { Err(format!("{what} is {have}, the spec says {want}")) };
        if self.lightzero().is_some() {
            // lightzero_adapter.sez's run.json: the algorithm, env, seed, protocol and zoo changes.
            same("algo", &head["algo"], json!(self.algo))?;
            same("env", &head["env"], json!(self.task))?;
            same("seed", &head["seed"], json!(self.seed))?;
            same("steps", &head["protocol"]["max_env_step"], json!(self.steps))?;
            if let Some(n) = self.eval_every {
                same("eval_every", &head["protocol"]["eval_every"], json!(n))?;
            }
            if let Some(n) = self.eval_episodes {
                same("eval_episodes", &head["protocol"]["eval_episodes"], json!(n))?;
            }
            for s in &self.set {
                let (path, raw) = s.split_once('=').unwrap_or((s, ""));
                let want = serde_json::from_str::<Value>(raw).unwrap_or_else(|_| json!(raw));
                same(&format!("zoo change {path}"), &head["changes"][path]["here"], want)?;
            }
            return Ok(());
        }
        same("algo", &c["algo"], json!(self.algo))?;
        same("env", &c["env"], json!(self.task))?;
        same("seed", &c["seed"], json!(self.seed))?;
        same("steps", &c["steps"], json!(self.steps))?;
        same("preset", &c["preset"], json!(self.preset))?;
        let want = self.resolved_config().map_err(|e| e.to_string())?;
        // Every config key, so that a run made before a preset changed is not taken for a run of
        // the new one. A key an older run.json lacks was added since, with a default that keeps
        // the old behaviour: the run had the default. Bookkeeping keys are not compared.
        let Some(have) = c["agent"].as_object() else { return Err("its config has no agent table".into()) };
        let mut default = Config::default();
        default.resolve_run(self.steps);
        let default = serde_json::to_value(default).map_err(|e| e.to_string())?;
        for (k, w) in want.as_object().into_iter().flatten() {
            if IGNORED_KEYS.contains(&k.as_str()) {
                continue;
            }
            match have.get(k) {
                Some(v) => same(&format!("config key {k}"), v, w.clone())?,
                None => same(&format!("config key {k} (absent: the default)"), &default[k], w.clone())?,
            }
        }
        Ok(())
    }

    fn resolved_config(&self) -> anyhow::Result<Value> {
        Ok(serde_json::to_value(crate::run_config(&self.preset, self.eval_every, self.eval_episodes, &self.set, self.steps)?)?)
    }
}

/// Config keys that do not change what a run learns: a run that differs only in these is reused.
const IGNORED_KEYS: [&str; 2] = ["checkpoint_every", "log_every"];

/// The folder name of a task or algo (`dmc:dog-run` -> `dmc_dog-run`, `lightzero:muzero` ->
/// `lightzero_muzero`).
pub fn task_dir(task: &str) -> String {
    task.replace(':', "_")
}

/// Every job of `spec` under `profile`, in a stable order.
pub fn jobs(spec: &Spec, profile: Profile) -> anyhow::Result<Vec<Job>> {
    Ok(named_jobs(spec, profile)?.into_iter().filter(|(_, n)| !n.skipped).map(|(j, _)| j).collect())
}

/// Where a job sits in its spec: the names `told sweep --status` reports and the plots use.
#[derive(Clone, Debug)]
pub struct Naming {
    /// The variant folder under the spec's `out`.
    pub variant: String,
    /// The setting's name (`default` for a spec without settings).
    pub setting: String,
    /// The variant's name in plots: the setting's `label`, else the algo or the setting's name.
    pub variant_label: String,
    /// The setting has `quick = false` and the profile is quick: listed, not run.
    pub skipped: bool,
}

/// Every job of `spec` under `profile` with its [`Naming`], the skipped settings' included.
pub fn named_jobs(spec: &Spec, profile: Profile) -> anyhow::Result<Vec<(Job, Naming)>> {
    let quick = || spec.quick.as_ref().map_or_else(|| spec.run.clone(), |q| spec.run.over(q));
    let p = match profile {
        Profile::Full => spec.run.clone(),
        Profile::Quick => quick(),
        Profile::Fresh => {
            // The committed runs' folder and note are theirs, not the reproduction's.
            let base = Params { out: None, note: None, ..quick() };
            spec.fresh.as_ref().map_or_else(|| base.clone(), |f| base.over(f))
        }
    };
    let need = |what: &str| format!("spec {}: [run] needs `{what}`", spec.name);
    let algos = p.algos.clone().context(need("algos"))?;
    let tasks = p.tasks.clone().context(need("tasks"))?;
    let seeds = p.seeds.clone().context(need("seeds"))?;
    let steps = p.steps.context(need("steps"))?;
    // No preset: what `told train` uses for the algorithm.
    let preset_of = |algo: &str| p.preset.clone().unwrap_or_else(|| crate::default_preset(algo).into());
    for algo in &algos {
        if !algo.starts_with(LIGHTZERO) {
            Config::preset(&preset_of(algo)).with_context(|| format!("spec {}", spec.name))?;
        }
        for task in &tasks {
            check_algo_and_task(algo, task).with_context(|| format!("spec {}", spec.name))?;
        }
    }
    let out = PathBuf::from(p.out.clone().unwrap_or_else(|| match profile {
        Profile::Fresh => format!("runs/fresh/{}", spec.name),
        _ => format!("results/{}/{}", profile.name(), spec.name),
    }));
    let default = [Setting { name: "default".into(), set: vec![], label: None, quick_set: vec![], quick: true, fresh: true }];
    let settings: &[Setting] = if spec.settings.is_empty() { &default } else { &spec.settings };
    let mut names = std::collections::BTreeSet::new();
    let mut out_jobs = Vec::new();
    for algo in &algos {
        for task in &tasks {
            for s in settings {
                let mut parts = Vec::new();
                if algos.len() > 1 {
                    parts.push(task_dir(algo));
                }
                if tasks.len() > 1 {
                    parts.push(task_dir(task));
                }
                if settings.len() > 1 || parts.is_empty() {
                    parts.push(s.name.clone());
                }
                let variant = parts.join("_");
                if !names.insert(variant.clone()) {
                    bail!("spec {}: two settings make the variant folder '{variant}'", spec.name);
                }
                let skipped = match profile {
                    Profile::Full => false,
                    Profile::Quick => !s.quick,
                    Profile::Fresh => !s.quick || !s.fresh,
                };
                let variant_label = match s.label.as_deref().filter(|l| !l.is_empty()) {
                    _ if s.name == "default" && algos.len() == 1 => algo.clone(),
                    Some(l) => l.to_string(),
                    None if algos.len() > 1 && settings.len() == 1 => algo.clone(),
                    None => s.name.clone(),
                };
                let naming = Naming { variant: variant.clone(), setting: s.name.clone(), variant_label, skipped };
                let mut set = p.set.clone().unwrap_or_default();
                set.extend(s.set.iter().cloned());
                if profile != Profile::Full && !skipped {
                    set.extend(s.quick_set.iter().cloned());
                }
                if skipped {
                    // Listed with the profile's own settings only: a full-profile setting's overrides
                    // need not hold on the quick profile's runs.
                    set = p.set.clone().unwrap_or_default();
                }
                for &seed in &seeds {
                    let job = Job {
                        label: format!("{}/{variant}/seed_{seed}", spec.name),
                        algo: algo.clone(),
                        task: task.clone(),
                        seed,
                        steps,
                        preset: if algo.starts_with(LIGHTZERO) { "lightzero".into() } else { preset_of(algo) },
                        set: set.clone(),
                        eval_every: p.eval_every,
                        eval_episodes: p.eval_episodes,
                        action_repeat: p.action_repeat,
                        dir: out.join(&variant).join(format!("seed_{seed}")),
                        runs_per_gpu: runs_per_gpu(&p)?,
                        probe: p.probe.unwrap_or(false),
                    };
                    if !skipped && job.lightzero().is_none() {
                        job.resolved_config().with_context(|| format!("spec {}: run {}", spec.name, job.label))?;
                    }
                    out_jobs.push((job, naming.clone()));
                }
            }
        }
    }
    Ok(out_jobs)
}

fn runs_per_gpu(p: &Params) -> anyhow::Result<usize> {
    match p.runs_per_gpu {
        Some(0) => bail!("runs_per_gpu = 0: a GPU holds at least one run (1, the default: one run a GPU)"),
        Some(n) => Ok(n),
        None => Ok(1),
    }
}

/// Where a sweep's runs compute: `told sweep --device`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// Every run on the CPU (`told train`'s default device).
    Cpu,
    /// Runs on these many GPUs, `--device cuda:<i>` each, `runs_per_gpu` of a spec to a GPU.
    Gpus(usize),
}

impl Placement {
    /// `--device cpu | cuda | auto` with `--gpus N` (else the GPUs libtorch sees: `available`).
    pub fn resolve(device: &str, gpus: Option<usize>, available: usize) -> anyhow::Result<Placement> {
        let n = gpus.unwrap_or(available);
        match device {
            "cpu" => Ok(Placement::Cpu),
            "cuda" if n == 0 => bail!("--device cuda: no CUDA device here (libtorch sees none); use --device cpu, or auto to take CUDA only when present"),
            "cuda" => Ok(Placement::Gpus(n)),
            "auto" => Ok(if n > 0 { Placement::Gpus(n) } else { Placement::Cpu }),
            other => bail!("--device {other:?}: one of cpu, cuda, auto (a run's own device, cuda:N, is told train's --device)"),
        }
    }

    /// What the sweep says about it.
    pub fn describe(&self) -> String {
        match self {
            Placement::Cpu => "on the CPU".into(),
            Placement::Gpus(n) => format!("on {n} GPU{}", if *n == 1 { "" } else { "s" }),
        }
    }
}

/// The GPU a run taking `share` of one goes to: the first whose load leaves room, or None (it
/// waits for a run to end). `load[g]`: the shares of the runs on GPU g.
pub fn place(load: &[f64], share: f64) -> Option<usize> {
    load.iter().position(|l| l + share <= 1.0 + 1e-9)
}

/// What a job is given when each run starts in order and none has ended yet: `cuda:<g>` while
/// the GPUs have room, None for the runs that wait (the first wave of the local pool, and what
/// `--dry-run` shows).
pub fn first_wave(jobs: &[&Job], gpus: usize, parallel: usize) -> Vec<Option<usize>> {
    let mut load = vec![0.0; gpus];
    let mut out = Vec::new();
    let mut waiting = false;
    for (k, job) in jobs.iter().enumerate() {
        let share = 1.0 / job.runs_per_gpu as f64;
        let g = if waiting || k >= parallel { None } else { place(&load, share) };
        match g {
            Some(g) => load[g] += share,
            None => waiting = true, // the pool keeps the order: a run that waits holds back those after it
        }
        out.push(g);
    }
    out
}

/// What a job's folder says should happen.
#[derive(Debug, PartialEq, Eq)]
pub enum State {
    /// Complete and matching: skip.
    Done,
    /// Interrupted with a checkpoint: resume.
    Resume,
    /// Nothing usable there: start (the folder is cleared first).
    Fresh,
    /// Another live process holds the folder's `run.lock` (a second sweep, a `told train` or a
    /// LightZero run started by hand): left alone, never cleared; the message names the holder.
    Busy(String),
}

/// Reads a job's folder.
pub fn state(job: &Job) -> anyhow::Result<State> {
    if let Some(who) = told_core::lock::held(&job.dir) {
        return Ok(State::Busy(who));
    }
    let run_json = job.dir.join("run.json");
    if !run_json.exists() {
        return Ok(State::Fresh);
    }
    let head: Value = serde_json::from_str(&std::fs::read_to_string(&run_json)?).with_context(|| format!("reading {}", run_json.display()))?;
    if let Err(diff) = job.matches(&head) {
        bail!("{} holds a different run ({diff}); delete it to rerun, or set the spec's `out` elsewhere", job.dir.display());
    }
    if head["status"] == "complete" {
        Ok(State::Done)
    } else if job.lightzero().is_some() {
        // A LightZero run goes on from the state it saved at its last evaluation.
        Ok(if job.dir.join(crate::LIGHTZERO_STATE).exists() { State::Resume } else { State::Fresh })
    } else if job.dir.join("checkpoint").join("loop.json").exists() || told_core::checkpoint::find(&job.dir, told_core::checkpoint::Which::Latest).is_some() {
        // Resumed, never restarted: `told train --resume` checks the checkpoint (and refuses
        // a damaged one, or one of another run) and goes on from it.
        Ok(State::Resume)
    } else {
        Ok(State::Fresh)
    }
}

/// How a job went.
#[derive(Debug)]
pub struct Outcome {
    pub job: Job,
    pub ok: bool,
    pub log: PathBuf,
}

/// Options of one sweep execution.
pub struct RunOptions<'a> {
    /// Parallel runs on the local pool.
    pub jobs: usize,
    /// `Some(address)`: run on Ray instead (`local` starts a local Ray instance).
    pub ray: Option<&'a str>,
    /// Stream every run to rerun as well.
    pub rerun: Option<&'a Target>,
    /// List the jobs and their state; run nothing.
    pub dry_run: bool,
    /// CPU or GPUs (`--device`).
    pub placement: Placement,
    /// `--device` as given (the Ray driver resolves `auto` against the cluster's GPUs).
    pub device: &'a str,
}

/// Runs every job not yet complete; returns the outcomes of those it ran (skipped ones are
/// reported, not returned). Fails only for a spec or folder problem before anything runs.
pub fn execute(all: &[Job], opts: &RunOptions<'_>) -> anyhow::Result<Vec<Outcome>> {
    let mut todo = Vec::new();
    let (mut done, mut resume) = (0, 0);
    // A folder that holds a different run is reported and left alone; the other runs go on.
    let mut conflicts = Vec::new();
    // A folder another process is writing now: reported, never cleared or run.
    let mut busy = Vec::new();
    for job in all {
        let st = match state(job) {
            Ok(st) => st,
            Err(e) => {
                eprintln!("    NOT RUN {}: {e:#}", job.label);
                conflicts.push(Outcome { job: job.clone(), ok: false, log: job.dir.join("run.json") });
                continue;
            }
        };
        match st {
            State::Done => done += 1,
            State::Resume => {
                resume += 1;
                todo.push((job.clone(), true));
            }
            State::Fresh => todo.push((job.clone(), false)),
            State::Busy(who) => {
                eprintln!("    NOT RUN {}: {who}; left alone", job.label);
                busy.push(Outcome { job: job.clone(), ok: false, log: job.dir.join("run.lock") });
            }
        }
    }
    let at = match opts.ray {
        Some(a) => format!("on Ray ({a}), --device {}", opts.device),
        None => format!("{} at a time, {}", opts.jobs, opts.placement.describe()),
    };
    let mut blocked = if conflicts.is_empty() { String::new() } else { format!(", {} blocked by a different run", conflicts.len()) };
    if !busy.is_empty() {
        blocked += &format!(", {} being written by another process", busy.len());
    }
    conflicts.extend(busy);
    eprintln!("==> {} runs: {done} complete, {resume} to resume, {} to start{blocked}; {at}", all.len(), todo.len() - resume);
    if opts.dry_run {
        let wave = match (opts.ray, opts.placement) {
            (None, Placement::Gpus(n)) => first_wave(&todo.iter().map(|(j, _)| j).collect::<Vec<_>>(), n, opts.jobs.max(1)),
            _ => vec![None; todo.len()],
        };
        for ((job, r), g) in todo.iter().zip(wave) {
            let device = match (opts.ray, opts.placement, g) {
                (None, Placement::Gpus(_), Some(g)) => format!(" --device cuda:{g} (1/{} of the GPU)", job.runs_per_gpu),
                (None, Placement::Gpus(_), None) => " --device cuda:<the first GPU with room, when a run ends>".into(),
                (Some(_), _, _) if opts.device != "cpu" => format!(" (on Ray: --device cuda with num_gpus {})", 1.0 / job.runs_per_gpu as f64),
                _ => String::new(),
            };
            eprintln!("    {} {}: told {}{device}", if *r { "resume" } else { "start " }, job.label, job.train_args(*r).join(" "));
        }
        return Ok(conflicts);
    }
    if todo.is_empty() {
        return Ok(conflicts);
    }
    for (job, r) in &todo {
        if !*r && job.dir.exists() {
            std::fs::remove_dir_all(&job.dir).with_context(|| format!("clearing {}", job.dir.display()))?;
        }
        std::fs::create_dir_all(&job.dir).with_context(|| format!("creating {}", job.dir.display()))?;
    }
    let told = crate::told_exe()?;
    let gpus = match opts.placement {
        Placement::Gpus(n) => n,
        Placement::Cpu => 0,
    };
    let mut outcomes = match opts.ray {
        None => run_local(&told, &todo, opts.jobs.max(1), gpus, opts.rerun),
        Some(addr) => run_ray(&told, &todo, addr, opts.device, opts.rerun)?,
    };
    outcomes.extend(conflicts);
    Ok(outcomes)
}

fn argv(job: &Job, resume: bool, rerun: Option<&Target>) -> Vec<String> {
    let mut a = job.train_args(resume);
    if let Some(t) = rerun.filter(|_| job.lightzero().is_none()) {
        let t = match t {
            // One recording file a run, beside its other files.
            Target::Save(_) => Target::Save(job.dir.join("run.rrd")),
            Target::Connect(a) => Target::Connect(a.clone()),
        };
        a.extend(t.train_args());
    }
    a
}

/// The log of a job's `told train` process (its stdout and stderr).
pub fn log_path(job: &Job) -> PathBuf {
    job.dir.join("sweep.log")
}

fn finished(job: &Job) -> bool {
    std::fs::read_to_string(job.dir.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .is_some_and(|h| h["status"] == "complete")
}

fn run_local(told: &Path, todo: &[(Job, bool)], parallel: usize, gpus: usize, rerun: Option<&Target>) -> Vec<Outcome> {
    let procs: Vec<Proc> = todo
        .iter()
        .map(|(job, resume)| Proc {
            label: job.label.clone(),
            args: argv(job, *resume, rerun),
            log: log_path(job),
            note: if *resume { " (resuming)" } else { "" },
            gpu_share: (gpus > 0).then(|| 1.0 / job.runs_per_gpu as f64),
        })
        .collect();
    let total = todo.len();
    let mut outcomes = Vec::new();
    pool_on(told, &procs, parallel, gpus, |i, exited_ok, secs| {
        let job = &todo[i].0;
        let ok = exited_ok && finished(job);
        outcomes.push(Outcome { job: job.clone(), ok, log: log_path(job) });
        let what = if ok { "done  " } else { "FAILED" };
        eprintln!("[{}/{total}] {what} {} ({secs:.0} s){}", outcomes.len(), job.label, if ok { String::new() } else { format!(", see {}", log_path(job).display()) });
    });
    outcomes
}

/// One process of a [`pool`]: `told` with `args`, its stdout and stderr appended to `log`.
pub struct Proc {
    pub label: String,
    pub args: Vec<String>,
    pub log: PathBuf,
    /// Said after the label when it starts.
    pub note: &'static str,
    /// The share of one GPU it takes (`--device cuda:<g>` is added), or None: the CPU.
    pub gpu_share: Option<f64>,
}

/// Runs the processes on the CPU, `parallel` at a time, in order; `ended(index, exited with 0,
/// seconds)` as each one ends (a process that cannot start ends at once, unsuccessfully).
pub fn pool(told: &Path, procs: &[Proc], parallel: usize, ended: impl FnMut(usize, bool, f64)) {
    pool_on(told, procs, parallel, 0, ended)
}

/// [`pool`] with `gpus` GPUs: a process with a `gpu_share` starts, in order, when a GPU has
/// room for it ([`place`]) and runs with `--device cuda:<that GPU>`.
pub fn pool_on(told: &Path, procs: &[Proc], parallel: usize, gpus: usize, mut ended: impl FnMut(usize, bool, f64)) {
    let mut queue = procs.iter().enumerate().peekable();
    let mut running: Vec<(Child, usize, Instant, Option<(usize, f64)>)> = Vec::new();
    let mut load = vec![0.0; gpus];
    loop {
        while running.len() < parallel.max(1) {
            let Some(&(i, p)) = queue.peek() else { break };
            let gpu = match p.gpu_share {
                Some(share) if gpus > 0 => match place(&load, share) {
                    Some(g) => Some((g, share)),
                    None => break, // waits for a GPU with room, and so do the runs after it
                },
                _ => None,
            };
            queue.next();
            let mut args = p.args.clone();
            if let Some((g, _)) = gpu {
                args.extend(["--device".to_string(), format!("cuda:{g}")]);
            }
            let spawned = std::fs::OpenOptions::new().create(true).append(true).open(&p.log).and_then(|f| {
                let err = f.try_clone()?;
                Command::new(told).args(&args).stdin(Stdio::null()).stdout(f).stderr(err).spawn()
            });
            match spawned {
                Ok(child) => {
                    let on = gpu.map(|(g, _)| format!(" on cuda:{g}")).unwrap_or_default();
                    eprintln!("    start {}{}{on}", p.label, p.note);
                    if let Some((g, share)) = gpu {
                        load[g] += share;
                    }
                    running.push((child, i, Instant::now(), gpu));
                }
                Err(e) => {
                    eprintln!("    FAILED to start {}: {e}", p.label);
                    ended(i, false, 0.0);
                }
            }
        }
        if running.is_empty() {
            if queue.peek().is_none() {
                break;
            }
            // nothing running and the next run does not fit an empty GPU: cannot happen with shares <= 1
            let (i, p) = queue.next().expect("peeked");
            eprintln!("    FAILED to start {}: it needs more than one GPU", p.label);
            ended(i, false, 0.0);
            continue;
        }
        std::thread::sleep(Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            match running[k].0.try_wait() {
                Ok(None) => k += 1,
                status => {
                    let (_, i, t0, gpu) = running.swap_remove(k);
                    if let Some((g, share)) = gpu {
                        load[g] -= share;
                    }
                    ended(i, matches!(status, Ok(Some(s)) if s.success()), t0.elapsed().as_secs_f64());
                }
            }
        }
    }
}

/// The Ray driver: one task (1 CPU) a run, each running `told train` in the submitting
/// directory (the cluster's nodes must see it and the binary at the same paths).
const RAY_DRIVER: &str = include_str!("ray_driver.py");

/// The Ray driver's request: each job's argv, log and GPU share (the fraction of a GPU its
/// task asks for when the sweep runs on GPUs; the driver resolves `device` against the cluster).
pub fn ray_request(told: &Path, todo: &[(Job, bool)], address: &str, device: &str, cwd: &Path, rerun: Option<&Target>) -> Value {
    let abs = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { cwd.join(p) };
    let jobs: Vec<Value> = todo
        .iter()
        .map(|(job, resume)| {
            let mut a = vec![told.display().to_string()];
            a.extend(argv(job, *resume, rerun));
            json!({"label": job.label, "argv": a, "log": abs(&log_path(job)), "gpu_share": 1.0 / job.runs_per_gpu as f64})
        })
        .collect();
    json!({"address": address, "cwd": cwd, "device": device, "jobs": jobs})
}

/// SIGINT, SIGTERM and SIGHUP the sweep received while the Ray driver ran.
static SIGNALS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The signals a sweep on Ray hands to its driver instead of ending.
const FORWARDED: [libc::c_int; 3] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP];

/// Counts [`FORWARDED`] signals in [`SIGNALS`] instead of ending the sweep (its Ray driver is
/// told); returns the dispositions they had, for [`restore_signals`].
#[allow(unsafe_code)]
fn install_forwarding_handler() -> [libc::sighandler_t; 3] {
    extern "C" fn on_signal(_: libc::c_int) {
        SIGNALS.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    }
    let handler = on_signal as extern "C" fn(libc::c_int);
    // SAFETY: the handler only touches an atomic, which is async-signal-safe.
    FORWARDED.map(|sig| unsafe { libc::signal(sig, handler as libc::sighandler_t) })
}

/// The dispositions [`install_forwarding_handler`] replaced, once the Ray driver has exited.
#[allow(unsafe_code)]
fn restore_signals(before: [libc::sighandler_t; 3]) {
    for (sig, old) in FORWARDED.into_iter().zip(before) {
        // SAFETY: putting back a disposition libc::signal returned.
        unsafe { libc::signal(sig, old) };
    }
}

#[allow(unsafe_code)]
fn forward_sigterm(child: &Child) {
    // SAFETY: kill(2) on the pid of a child not yet reaped (try_wait has not returned it).
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
}

/// Waits for the Ray driver, forwarding each counted signal to it as SIGTERM.
fn wait_forwarding(child: &mut Child) -> std::io::Result<std::process::ExitStatus> {
    let mut forwarded = 0;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(status);
        }
        while forwarded < SIGNALS.load(std::sync::atomic::Ordering::SeqCst) {
            forward_sigterm(child);
            forwarded += 1;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn run_ray(told: &Path, todo: &[(Job, bool)], address: &str, device: &str, rerun: Option<&Target>) -> anyhow::Result<Vec<Outcome>> {
    let cwd = std::env::current_dir()?;
    let request = ray_request(told, todo, address, device, &cwd, rerun);
    let req_path = std::env::temp_dir().join(format!("told-ray-{}.json", std::process::id()));
    std::fs::write(&req_path, serde_json::to_vec(&request)?)?;
    let py = told_envs::pyscript::project_python();
    let t0 = Instant::now();
    // A process group of its own: a signal to the sweep's group (Ctrl-C, `kill -- -PGID`) would
    // otherwise reach a local Ray instance's processes too and end the runs before they checkpoint.
    // The sweep forwards SIGINT, SIGTERM and SIGHUP to the driver instead, which stops the runs as
    // `told train` stops on SIGTERM (ray_driver.py); the driver stops them too if the sweep dies.
    // (Counted from before the driver starts, so that no signal in between ends the sweep alone;
    // no stdin, which a process outside the terminal's foreground group must not read.)
    use std::os::unix::process::CommandExt;
    let before = install_forwarding_handler();
    let waited = Command::new(&py)
        .arg("-c")
        .arg(RAY_DRIVER)
        .arg(&req_path)
        .stdin(Stdio::null())
        .process_group(0)
        .spawn()
        .with_context(|| format!("cannot start `{}` for the Ray driver; Ray needs the project's Python environment (scripts/bootstrap.sh)", py.display()))
        .and_then(|mut child| wait_forwarding(&mut child).context("waiting for the Ray driver"));
    restore_signals(before);
    let _ = std::fs::remove_file(&req_path);
    let status = waited?;
    if SIGNALS.load(std::sync::atomic::Ordering::SeqCst) > 0 {
        let left = todo.iter().filter(|(j, _)| !finished(j)).count();
        let how = match status.code() {
            Some(130) => "the started ones checkpointed where they were",
            Some(131) => "stopped at once, the started ones resume from their last periodic checkpoints",
            _ => "the Ray driver ended without stopping them in order, so they resume from their last periodic checkpoints",
        };
        bail!("stopped: {left} of {} runs not finished; {how}; the same told sweep command resumes them", todo.len());
    }
    if !status.success() && todo.iter().all(|(j, _)| !finished(j)) {
        bail!("the Ray driver failed ({status}) before any run finished; see its message above");
    }
    eprintln!("==> Ray runs finished in {:.0} s", t0.elapsed().as_secs_f64());
    Ok(todo.iter().map(|(job, _)| Outcome { job: job.clone(), ok: finished(job), log: log_path(job) }).collect())
}

/// Prints the failures (if any) and turns them into the command's error.
pub fn report(outcomes: &[Outcome]) -> anyhow::Result<()> {
    let failed: Vec<&Outcome> = outcomes.iter().filter(|o| !o.ok).collect();
    if failed.is_empty() {
        return Ok(());
    }
    for o in &failed {
        eprintln!("    failed: {} (log: {})", o.job.label, o.log.display());
    }
    bail!("{} of {} runs failed", failed.len(), outcomes.len())
}

/// One `told sweep --status` line: `{"label", "dir", "state", "why"}`.
pub fn status_of(job: &Job) -> Value {
    let (st, why) = match state(job) {
        Ok(State::Done) => ("complete", String::new()),
        Ok(State::Resume) => ("resume", String::new()),
        Ok(State::Fresh) => ("start", String::new()),
        Ok(State::Busy(who)) => ("running", who),
        Err(e) => ("different", format!("{e:#}")),
    };
    json!({"label": job.label, "dir": job.dir, "state": st, "why": why})
}

/// `told sweep --status`: one JSON line a run, in the sweep's order: [`status_of`]'s `label`,
/// `dir`, `state` and `why`, and `spec` (its name), `variant` (the run's folder under the spec's
/// `out`, as [`jobs`] names it), `setting`, `variant_label` (the variant's name in plots: the
/// setting's `label`, else the algo or the setting's name) and `seed`. Under `--profile quick`
/// the runs of the settings with `quick = false` are listed too, with state `skipped`.
/// `told_harness.runs` reads it: the plots take every variant name from here.
pub fn status_cmd(specs: &[PathBuf], profile: Profile) -> anyhow::Result<()> {
    for path in specs {
        for line in status_lines(&read_spec(path)?, profile)? {
            println!("{line}");
        }
    }
    Ok(())
}

/// The `told sweep --status` lines of one spec (see [`status_cmd`]).
fn status_lines(spec: &Spec, profile: Profile) -> anyhow::Result<Vec<Value>> {
    let mut lines = Vec::new();
    for (job, n) in named_jobs(spec, profile)? {
        let mut line = if n.skipped {
            let key = if profile == Profile::Fresh && spec.settings.iter().any(|s| s.name == n.setting && s.quick) { "fresh" } else { "quick" };
            let why = format!("not run under --profile {}: its setting '{}' has {key} = false", profile.name(), n.setting);
            json!({"label": job.label, "dir": job.dir, "state": "skipped", "why": why})
        } else {
            status_of(&job)
        };
        let obj = line.as_object_mut().expect("a status line is a JSON object");
        obj.insert("spec".into(), json!(spec.name));
        obj.insert("variant".into(), json!(n.variant));
        obj.insert("setting".into(), json!(n.setting));
        obj.insert("variant_label".into(), json!(n.variant_label));
        obj.insert("seed".into(), json!(job.seed));
        lines.push(line);
    }
    Ok(lines)
}

/// `told sweep`.
pub fn sweep_cmd(specs: &[PathBuf], profile: Profile, opts: &RunOptions<'_>) -> anyhow::Result<()> {
    let mut all = Vec::new();
    let mut dirs: BTreeMap<PathBuf, Job> = BTreeMap::new();
    for path in specs {
        let spec = read_spec(path)?;
        for job in jobs(&spec, profile)? {
            // Specs may share runs (the same folder and command): run those once.
            match dirs.get(&job.dir) {
                Some(other) if other.train_args(false) == job.train_args(false) => continue,
                Some(other) => bail!("runs {} and {} would both write {} with different settings", other.label, job.label, job.dir.display()),
                None => {
                    dirs.insert(job.dir.clone(), job.clone());
                }
            }
            all.push(job);
        }
    }
    let t0 = Instant::now();
    let outcomes = execute(&all, opts)?;
    if !opts.dry_run {
        eprintln!("==> sweep finished in {:.0} s", t0.elapsed().as_secs_f64());
    }
    report(&outcomes)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
name = "demo"
figure = "4a"
[run]
algos = ["tdmpc2"]
tasks = ["Pendulum-v1"]
preset = "cpu"
seeds = [0, 1, 2, 3, 4]
steps = 100000
eval_every = 2000
set = ["horizon=3"]
[quick]
seeds = [0, 1]
steps = 3000
out = "results/x"
[[settings]]
name = "mppi"
set = ["mpc=true"]
[[settings]]
name = "no_mppi"
set = ["mpc=false"]
quick_set = ["utd=2"]
[[settings]]
name = "slow"
set = ["horizon=10"]
quick = false
[plot]
anything = "goes"
"#;

    #[test]
    fn a_lightzero_algo_runs_told_lightzero_and_is_matched_on_the_sez_run_json() {
        let text = r#"
name = "lz"
[run]
algos = ["lightzero:muzero"]
tasks = ["CartPole-v1"]
seeds = [100, 101]
steps = 3000
eval_every = 2000
set = ["policy.num_simulations=8"]
"#;
        let spec: Spec = toml::from_str(text).unwrap();
        let full = jobs(&spec, Profile::Full).unwrap();
        let job = &full[0];
        let a = job.train_args(true);
        assert_eq!(a[..5], ["lightzero", "--algo", "muzero", "--env", "CartPole-v1"].map(String::from));
        assert!(a.windows(2).any(|w| w == ["--set", "policy.num_simulations=8"]) && a.last().unwrap() == "--resume", "{a:?}");
        // what lightzero_adapter.sez writes
        let head = json!({"algo": "lightzero:muzero", "env": "CartPole-v1", "seed": job.seed, "status": "complete",
            "protocol": {"max_env_step": job.steps, "eval_every": 2000, "eval_episodes": 10},
            "changes": {"policy.num_simulations": {"zoo": 25, "here": 8}}});
        job.matches(&head).unwrap();
        let mut other = head.clone();
        other["changes"]["policy.num_simulations"]["here"] = json!(25);
        assert!(job.matches(&other).unwrap_err().contains("zoo change policy.num_simulations"));
        other = head.clone();
        other["protocol"]["max_env_step"] = json!(1);
        assert!(job.matches(&other).unwrap_err().contains("steps"));
        // An interrupted LightZero run resumes from the state it saved at an evaluation, and
        // starts over without one (told train's checkpoint does not count for it).
        let dir = std::env::temp_dir().join(format!("told-sweep-lz-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let job = Job { dir: dir.clone(), ..job.clone() };
        let mut running = head.clone();
        running["status"] = json!("running");
        std::fs::create_dir_all(dir.join("checkpoint")).unwrap();
        std::fs::write(dir.join("checkpoint/loop.json"), "{}").unwrap();
        std::fs::write(dir.join("run.json"), running.to_string()).unwrap();
        assert_eq!(state(&job).unwrap(), State::Fresh);
        std::fs::create_dir_all(dir.join("lightzero")).unwrap();
        std::fs::write(dir.join(crate::LIGHTZERO_STATE), "state").unwrap();
        assert_eq!(state(&job).unwrap(), State::Resume);
        std::fs::write(dir.join("run.json"), head.to_string()).unwrap();
        assert_eq!(state(&job).unwrap(), State::Done);
        std::fs::remove_dir_all(&dir).unwrap();
        // a LightZero algo or task that is not wired is refused with the valid ones
        assert!(format!("{:#}", check_algo_and_task("lightzero:alphazero", "CartPole-v1").unwrap_err()).contains("lightzero:gumbel_muzero"));
        assert!(format!("{:#}", check_algo_and_task("lightzero:muzero", "Acrobot-v1").unwrap_err()).contains("CartPole-v1"));
    }

    #[test]
    fn a_profiles_probe_key_trains_its_runs_with_probe() {
        let spec: Spec = toml::from_str(&SPEC.replace("steps = 3000", "steps = 3000\nprobe = true")).unwrap();
        let quick = jobs(&spec, Profile::Quick).unwrap();
        assert!(quick.iter().all(|j| j.probe && j.train_args(false).contains(&"--probe".to_string())));
        // the full profile has no probe key: its runs are trained without
        let full = jobs(&spec, Profile::Full).unwrap();
        assert!(full.iter().all(|j| !j.probe && !j.train_args(true).contains(&"--probe".to_string())));
    }

    #[test]
    fn runs_are_placed_on_the_first_gpu_with_room_in_order() {
        // two GPUs, half a GPU a run: two runs each, then the fifth waits
        assert_eq!(place(&[0.0, 0.0], 0.5), Some(0));
        assert_eq!(place(&[1.0, 0.5], 0.5), Some(1));
        assert_eq!(place(&[1.0, 1.0], 0.5), None);
        // a third of a GPU: three fit exactly (no float rounding keeps the third out)
        assert_eq!(place(&[2.0 / 3.0], 1.0 / 3.0), Some(0));
        let spec: Spec = toml::from_str(&SPEC.replace("steps = 3000", "steps = 3000\nruns_per_gpu = 2")).unwrap();
        let quick = jobs(&spec, Profile::Quick).unwrap();
        assert!(quick.iter().all(|j| j.runs_per_gpu == 2));
        let mut five: Vec<&Job> = quick.iter().collect();
        five.push(&quick[0]);
        assert_eq!(first_wave(&five, 2, 8), vec![Some(0), Some(0), Some(1), Some(1), None]);
        // the pool's own limit comes first: three at a time
        assert_eq!(first_wave(&five, 2, 3), vec![Some(0), Some(0), Some(1), None, None]);
        // one run a GPU (the default) on the full profile
        let full = jobs(&spec, Profile::Full).unwrap();
        assert_eq!(first_wave(&full.iter().take(3).collect::<Vec<_>>(), 2, 8), vec![Some(0), Some(1), None]);
        let bad: Spec = toml::from_str(&SPEC.replace("steps = 3000", "steps = 3000\nruns_per_gpu = 0")).unwrap();
        assert!(format!("{:#}", jobs(&bad, Profile::Quick).unwrap_err()).contains("runs_per_gpu = 0"));
    }

    #[test]
    fn the_device_choice_resolves_against_the_gpus_present() {
        assert_eq!(Placement::resolve("cpu", None, 4).unwrap(), Placement::Cpu);
        assert_eq!(Placement::resolve("auto", None, 0).unwrap(), Placement::Cpu);
        assert_eq!(Placement::resolve("auto", None, 2).unwrap(), Placement::Gpus(2));
        assert_eq!(Placement::resolve("cuda", Some(3), 0).unwrap(), Placement::Gpus(3));
        assert!(Placement::resolve("cuda", None, 0).unwrap_err().to_string().contains("no CUDA device"));
        assert!(Placement::resolve("gpu", None, 1).unwrap_err().to_string().contains("one of cpu, cuda, auto"));
    }

    #[test]
    fn ray_tasks_ask_for_a_fraction_of_a_gpu() {
        let spec: Spec = toml::from_str(&SPEC.replace("steps = 3000", "steps = 3000\nruns_per_gpu = 4")).unwrap();
        let todo: Vec<(Job, bool)> = jobs(&spec, Profile::Quick).unwrap().into_iter().map(|j| (j, false)).collect();
        let req = ray_request(Path::new("/bin/told"), &todo, "local", "auto", Path::new("/w"), None);
        assert_eq!(req["device"], "auto");
        assert_eq!(req["jobs"].as_array().unwrap().len(), 4);
        assert!(req["jobs"].as_array().unwrap().iter().all(|j| j["gpu_share"] == 0.25));
        assert_eq!(req["jobs"][0]["argv"][0], "/bin/told");
        assert_eq!(req["jobs"][0]["log"], "/w/results/x/mppi/seed_0/sweep.log");
    }

    #[test]
    fn jobs_cover_settings_and_seeds_per_profile() {
        let spec: Spec = toml::from_str(SPEC).unwrap();
        let full = jobs(&spec, Profile::Full).unwrap();
        assert_eq!(full.len(), 15);
        assert_eq!(full[14].dir, PathBuf::from("results/full/demo/slow/seed_4"));
        assert_eq!(full[0].dir, PathBuf::from("results/full/demo/mppi/seed_0"));
        assert_eq!((full[0].steps, full[0].eval_every), (100000, Some(2000)));
        let quick = jobs(&spec, Profile::Quick).unwrap();
        assert_eq!(quick.len(), 4, "the slow setting is not run under quick");
        assert_eq!(quick[3].dir, PathBuf::from("results/x/no_mppi/seed_1"));
        assert_eq!(quick[3].set, ["horizon=3", "mpc=false", "utd=2"]);
        assert_eq!(full[9].set, ["horizon=3", "mpc=false"]);
        // fresh: quick's settings with [fresh] on top, its own folder outside results/.
        let mut spec = spec;
        spec.fresh = Some(Params { seeds: Some(vec![100]), steps: Some(500), ..Params::default() });
        let fresh = jobs(&spec, Profile::Fresh).unwrap();
        assert_eq!(fresh.len(), 2, "one seed of the two quick settings");
        assert_eq!(fresh[1].dir, PathBuf::from("runs/fresh/demo/no_mppi/seed_100"));
        assert_eq!((fresh[1].steps, fresh[1].preset.as_str()), (500, "cpu"));
        assert_eq!(fresh[1].set, quick[3].set);
        let args = quick[0].train_args(true).join(" ");
        assert!(args.contains("--set horizon=3 --set mpc=true") && args.ends_with("--quiet --resume"), "{args}");
    }

    #[test]
    fn every_committed_spec_makes_its_jobs() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benchmarks");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if path.extension().is_none_or(|e| e != "toml") || name == "regression.toml" {
                continue;
            }
            let spec = read_spec(&path).unwrap();
            assert!(spec.fresh.is_some() && spec.tuning.is_some(), "{name}: every figure's spec says how --quick reproduces it and which seeds tuned it");
            for profile in [Profile::Quick, Profile::Fresh, Profile::Full] {
                assert!(!jobs(&spec, profile).unwrap_or_else(|e| panic!("{name}: {e:#}")).is_empty(), "{name}");
            }
            n += 1;
        }
        assert!(n >= 12, "the figure specs and the beyond-the-paper specs, found {n}");
    }

    #[test]
    fn bad_specs_are_refused_clearly() {
        let err = toml::from_str::<Spec>("name = \"x\"\n[run]\nalgoz = [1]\n").unwrap_err().to_string();
        assert!(err.contains("algoz"), "{err}");
        let spec: Spec = toml::from_str("name = \"x\"\n[run]\nalgos = [\"tdmpc2\"]\ntasks = [\"Pendulum-v1\"]\nseeds = [0]\nsteps = 10\nset = [\"nope=1\"]\n").unwrap();
        let err = format!("{:#}", jobs(&spec, Profile::Full).unwrap_err());
        assert!(err.contains("nope"), "{err}");
    }

    #[test]
    fn bad_algos_env_ids_presets_and_keys_fail_when_the_spec_is_read() {
        let dir = std::env::temp_dir().join(format!("told-sweep-check-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let read = |name: &str, text: String| {
            let path = dir.join(name);
            std::fs::write(&path, text).unwrap();
            let e = format!("{:#}", read_spec(&path).unwrap_err());
            assert!(e.contains(path.to_str().unwrap()) && e.contains("spec demo"), "{e}");
            e
        };
        let e = read("algo.toml", SPEC.replace("algos = [\"tdmpc2\"]", "algos = [\"tdmpc3\"]"));
        assert!(e.contains("unknown algo 'tdmpc3' (did you mean 'tdmpc2'?); the algos are random, tdmpc2, told, told-zero"), "{e}");
        let e = read("env.toml", SPEC.replace("Pendulum-v1", "Pendulum-v2"));
        assert!(e.contains("unknown env id 'Pendulum-v2' (did you mean Pendulum-v1") && e.contains("told envs"), "{e}");
        // Only the quick profile's task is wrong: reading the spec still fails, naming the profile.
        let e = read("quick.toml", SPEC.replace("seeds = [0, 1]\n", "seeds = [0, 1]\ntasks = [\"CartPol-v0\"]\n"));
        assert!(e.contains("--profile quick") && e.contains("unknown env id 'CartPol-v0'"), "{e}");
        let e = read("preset.toml", SPEC.replace("preset = \"cpu\"", "preset = \"cpuu\""));
        assert!(e.contains("unknown preset 'cpuu'; the presets are"), "{e}");
        let e = read("key.toml", SPEC.replace("quick_set = [\"utd=2\"]", "quick_set = [\"utdd=2\"]"));
        assert!(e.contains("unknown config key 'utdd' (did you mean 'utd'?)"), "{e}");
        // gym: and dmc: ids are not checked before their backend starts.
        let path = dir.join("ok.toml");
        std::fs::write(&path, SPEC.replace("Pendulum-v1", "dmc:cheetah-run")).unwrap();
        read_spec(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn folder_state_skip_resume_fresh_and_mismatch() {
        let dir = std::env::temp_dir().join(format!("told-sweep-state-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let spec: Spec = toml::from_str(&SPEC.replace("results/x", dir.to_str().unwrap())).unwrap();
        let job = jobs(&spec, Profile::Quick).unwrap().remove(0);
        assert_eq!(state(&job).unwrap(), State::Fresh);
        std::fs::create_dir_all(job.dir.join("checkpoint")).unwrap();
        let agent = serde_json::to_value(job.resolved_config().unwrap()).unwrap();
        let mut head = json!({"status": "running", "config": {"algo": "tdmpc2", "env": "Pendulum-v1", "seed": 0, "steps": 3000, "preset": "cpu", "agent": agent}});
        std::fs::write(job.dir.join("run.json"), head.to_string()).unwrap();
        assert_eq!(state(&job).unwrap(), State::Fresh, "no checkpoint yet");
        assert_eq!(status_of(&job)["state"], "start");
        std::fs::write(job.dir.join("checkpoint/loop.json"), "{}").unwrap();
        assert_eq!(state(&job).unwrap(), State::Resume);
        // A crash between a save's two renames leaves only checkpoint.prev: still resumed.
        std::fs::rename(job.dir.join("checkpoint"), job.dir.join("checkpoint.prev")).unwrap();
        std::fs::write(job.dir.join("checkpoint.prev/checksums.json"), "{}").unwrap();
        assert_eq!(state(&job).unwrap(), State::Resume);
        std::fs::rename(job.dir.join("checkpoint.prev"), job.dir.join("checkpoint")).unwrap();
        head["status"] = json!("complete");
        std::fs::write(job.dir.join("run.json"), head.to_string()).unwrap();
        assert_eq!(state(&job).unwrap(), State::Done);
        // Bookkeeping keys may differ, and a key an older run.json lacks is not compared.
        let write = |agent: &Value| {
            let mut h = head.clone();
            h["config"]["agent"] = agent.clone();
            std::fs::write(job.dir.join("run.json"), h.to_string()).unwrap();
        };
        let mut older = agent.clone();
        older["checkpoint_every"] = json!(1);
        older.as_object_mut().unwrap().remove("lr");
        write(&older);
        assert_eq!(state(&job).unwrap(), State::Done, "lr is the default's");
        assert_eq!(status_of(&job)["state"], "complete");
        older.as_object_mut().unwrap().remove("batch_size");
        write(&older);
        let err = state(&job).unwrap_err().to_string();
        assert!(err.contains("config key batch_size (absent: the default) is 256, the spec says 64"), "{err}");
        let st = status_of(&job);
        assert_eq!(st["state"], "different");
        assert!(st["why"].as_str().unwrap().contains("batch_size"), "{st}");
        // A key the spec sets, and a preset key it does not (the preset changed since the run).
        for (key, value) in [("horizon", json!(5)), ("lr", json!(1.0))] {
            let mut changed = agent.clone();
            changed[key] = value;
            write(&changed);
            let err = state(&job).unwrap_err().to_string();
            assert!(err.contains(&format!("config key {key}")) && err.contains("delete it"), "{err}");
        }
        // Such a folder is reported as a failed run; it does not stop the sweep's other runs.
        let other = Job { dir: dir.join("other"), ..job.clone() };
        let out = execute(&[job.clone(), other], &RunOptions { jobs: 1, ray: None, rerun: None, dry_run: true, placement: Placement::Cpu, device: "cpu" }).unwrap();
        assert_eq!(out.len(), 1);
        assert!(!out[0].ok && out[0].job.dir == job.dir);
        // A folder a live process holds (here: this test's own lock) is left alone: reported,
        // never cleared, though it has no checkpoint (a fresh run is started by clearing).
        head["status"] = json!("running");
        std::fs::write(job.dir.join("run.json"), head.to_string()).unwrap();
        std::fs::remove_dir_all(job.dir.join("checkpoint")).unwrap();
        {
            let _held = told_core::lock::RunLock::acquire(&job.dir).unwrap();
            assert!(matches!(state(&job).unwrap(), State::Busy(ref w) if w.contains(&format!("process {}", std::process::id()))));
            let st = status_of(&job);
            assert_eq!(st["state"], "running", "{st}");
            let out = execute(&[job.clone()], &RunOptions { jobs: 1, ray: None, rerun: None, dry_run: false, placement: Placement::Cpu, device: "cpu" }).unwrap();
            assert!(out.len() == 1 && !out[0].ok, "reported as not run");
            assert!(job.dir.join("run.json").exists(), "the live run's folder is not cleared");
        }
        assert_eq!(state(&job).unwrap(), State::Fresh, "the lock released: started over as before");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! The result format every run writes: one folder a run holding
//! - `run.json`: the header (resolved config, git revision, seed, machine, start and end time,
//!   status; the training loop adds `time_s`, its wall time by phase), rewritten atomically
//!   whenever it changes;
//! - `eval.csv`: one row per evaluation, `step,reward,seed` first (TD-MPC2's published format),
//!   then `reward_std,reward_min,reward_max,episodes,wall_s,updates` (`wall_s`: seconds of
//!   training wall time at the row, going on across resumes from the last row kept; `updates`:
//!   the gradient updates made before the evaluation, empty where the writer does not know
//!   them; files written before the column existed have eight columns and are read as such,
//!   and a resume rewrites them with the ninth, empty, before appending);
//! - `train.jsonl`: one JSON object per line of training metrics.
//!
//! Rows are flushed as they are written, so a crash loses nothing already reported, and
//! `run.json` is never half-written (write to a temporary file, then rename).
//!
//! Optionally the same records also go, as JSON lines, to a live stream
//! ([`RunWriter::stream_to`]; `told train --rerun` feeds it to a rerun recording):
//! `{"kind": "header", "header": {...}}` once, then `{"kind": "eval", "row": {...}}` and
//! `{"kind": "train", "metrics": {...}}` as they are written, and `{"kind": "status", ...}` at
//! the end. The files stay the record; a stream that fails is dropped with a warning.

use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

/// The columns of `eval.csv`, in order.
pub const EVAL_COLUMNS: &[&str] = &["step", "reward", "seed", "reward_std", "reward_min", "reward_max", "episodes", "wall_s", "updates"];

/// The columns of `eval.csv` before `updates` was added (still read).
const EVAL_COLUMNS_V1: usize = 8;

/// One evaluation: the returns of its episodes at an environment step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    pub step: u64,
    pub reward: f64,
    pub seed: u64,
    pub reward_std: f64,
    pub reward_min: f64,
    pub reward_max: f64,
    pub episodes: usize,
    pub wall_s: f64,
    /// Gradient updates made before this evaluation, where the writer knows them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub updates: Option<u64>,
}

impl EvalRow {
    /// Summarises episode returns (mean, population std, min, max).
    pub fn from_returns(step: u64, seed: u64, returns: &[f64], wall_s: f64) -> Self {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
        EvalRow {
            step,
            reward: mean,
            seed,
            reward_std: var.sqrt(),
            reward_min: returns.iter().copied().fold(f64::INFINITY, f64::min),
            reward_max: returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            episodes: returns.len(),
            wall_s,
            updates: None,
        }
    }

    /// The same row with the count of gradient updates made before it.
    pub fn with_updates(mut self, updates: Option<u64>) -> Self {
        self.updates = updates;
        self
    }

    fn csv_line(&self) -> String {
        let updates = self.updates.map(|u| u.to_string()).unwrap_or_default();
        format!(
            "{},{},{},{},{},{},{},{:.3},{updates}\n",
            self.step, self.reward, self.seed, self.reward_std, self.reward_min, self.reward_max, self.episodes, self.wall_s
        )
    }
}

/// Errors of the result files.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {msg}")]
    Format { path: PathBuf, msg: String },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ResultsError + '_ {
    move |source| ResultsError::Io { path: path.to_path_buf(), source }
}

/// Writes `contents` to `path` atomically: a temporary file in the same folder, fsync, rename.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), ResultsError> {
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    {
        let mut f = File::create(&tmp).map_err(io_err(&tmp))?;
        f.write_all(contents).map_err(io_err(&tmp))?;
        f.sync_all().map_err(io_err(&tmp))?;
    }
    fs::rename(&tmp, path).map_err(io_err(path))
}

/// A run folder being written.
pub struct RunWriter {
    dir: PathBuf,
    header: Value,
    eval: File,
    train: File,
    stream: Option<Box<dyn Write + Send>>,
}

impl RunWriter {
    /// Creates (or, with `resume`, reopens) the run folder `dir` and writes its header.
    ///
    /// `header` holds at least `config` and `seed`; the writer adds `git_revision`, `machine`,
    /// `start_time`, `status = "running"`, `command`. A fresh run refuses a folder that
    /// already holds a run, naming `--resume` and `--out`.
    pub fn create(dir: &Path, mut header: Value, resume: bool) -> Result<Self, ResultsError> {
        let run_json = dir.join("run.json");
        if run_json.exists() && !resume {
            return Err(ResultsError::Format {
                path: dir.to_path_buf(),
                msg: "already holds a run; pass --resume to continue it, or choose another --out".into(),
            });
        }
        fs::create_dir_all(dir).map_err(io_err(dir))?;
        let obj = header.as_object_mut().expect("the run header is a JSON object");
        if resume && run_json.exists() {
            let old: Value = read_json(&run_json)?;
            obj.insert("start_time".into(), old.get("start_time").cloned().unwrap_or(Value::Null));
            let resumes = old.get("resumed_at").and_then(Value::as_array).cloned().unwrap_or_default();
            let mut resumes = resumes;
            resumes.push(json!(now_rfc3339()));
            obj.insert("resumed_at".into(), Value::Array(resumes));
        } else {
            obj.insert("start_time".into(), json!(now_rfc3339()));
        }
        obj.insert("end_time".into(), Value::Null);
        obj.insert("status".into(), json!("running"));
        obj.insert("git_revision".into(), json!(git_revision()));
        obj.insert("machine".into(), machine_info());
        obj.insert("command".into(), json!(std::env::args().collect::<Vec<_>>()));

        let eval_path = dir.join("eval.csv");
        let fresh_csv = !resume || !eval_path.exists();
        if !fresh_csv {
            upgrade_eval_csv(&eval_path)?;
        }
        let mut eval = OpenOptions::new().create(true).append(true).open(&eval_path).map_err(io_err(&eval_path))?;
        if fresh_csv {
            eval.set_len(0).map_err(io_err(&eval_path))?;
            writeln!(eval, "{}", EVAL_COLUMNS.join(",")).map_err(io_err(&eval_path))?;
        }
        let train_path = dir.join("train.jsonl");
        let train = OpenOptions::new().create(true).append(true).open(&train_path).map_err(io_err(&train_path))?;
        if !resume {
            train.set_len(0).map_err(io_err(&train_path))?;
        }
        let w = RunWriter { dir: dir.to_path_buf(), header, eval, train, stream: None };
        w.write_header()?;
        Ok(w)
    }

    /// Sends every record from now on also to `stream` as JSON lines (see the module docs),
    /// starting with the header.
    pub fn stream_to(&mut self, stream: Box<dyn Write + Send>) {
        self.stream = Some(stream);
        let header = json!({"kind": "header", "header": self.header});
        self.send(&header);
    }

    /// Ends the live stream (the reader sees end of input); a no-op without one.
    pub fn close_stream(&mut self) {
        if let Some(mut s) = self.stream.take() {
            let _ = s.flush();
        }
    }

    fn send(&mut self, record: &Value) {
        let Some(s) = self.stream.as_mut() else { return };
        let mut line = serde_json::to_string(record).expect("JSON values serialise");
        line.push('\n');
        if let Err(e) = s.write_all(line.as_bytes()).and_then(|()| s.flush()) {
            eprintln!("warning: the live stream of {} failed ({e}); the run goes on writing its files", self.dir.display());
            self.stream = None;
        }
    }

    /// The run folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Sets a top-level header field and rewrites `run.json`.
    pub fn set(&mut self, key: &str, value: Value) -> Result<(), ResultsError> {
        self.header.as_object_mut().expect("object").insert(key.into(), value);
        self.write_header()
    }

    fn write_header(&self) -> Result<(), ResultsError> {
        let text = serde_json::to_string_pretty(&self.header).expect("JSON values serialise");
        write_atomic(&self.dir.join("run.json"), text.as_bytes())
    }

    /// Appends one evaluation row to `eval.csv` and flushes it.
    pub fn eval(&mut self, row: &EvalRow) -> Result<(), ResultsError> {
        let path = self.dir.join("eval.csv");
        self.eval.write_all(row.csv_line().as_bytes()).map_err(io_err(&path))?;
        self.eval.flush().map_err(io_err(&path))?;
        self.send(&json!({"kind": "eval", "row": row}));
        Ok(())
    }

    /// Appends one JSON object to `train.jsonl` and flushes it.
    pub fn train(&mut self, metrics: &Value) -> Result<(), ResultsError> {
        let path = self.dir.join("train.jsonl");
        let mut line = serde_json::to_string(metrics).expect("JSON values serialise");
        line.push('\n');
        self.train.write_all(line.as_bytes()).map_err(io_err(&path))?;
        self.train.flush().map_err(io_err(&path))?;
        self.send(&json!({"kind": "train", "metrics": metrics}));
        Ok(())
    }

    /// Marks the run finished (`status` = "complete" or "failed: ..."), with its end time.
    pub fn finish(&mut self, status: &str) -> Result<(), ResultsError> {
        let obj = self.header.as_object_mut().expect("object");
        obj.insert("status".into(), json!(status));
        obj.insert("end_time".into(), json!(now_rfc3339()));
        self.write_header()?;
        self.send(&json!({"kind": "status", "status": status}));
        Ok(())
    }
}

/// Appends one JSON object as a line to `path` (created if missing); a line the machine did
/// not finish writing is dropped when the run resumes.
pub fn append_line(path: &Path, value: &Value) -> Result<(), ResultsError> {
    let mut line = serde_json::to_string(value).expect("JSON values serialise");
    line.push('\n');
    let mut f = fs::OpenOptions::new().create(true).append(true).open(path).map_err(io_err(path))?;
    f.write_all(line.as_bytes()).map_err(io_err(path))?;
    f.flush().map_err(io_err(path))
}

fn read_json(path: &Path) -> Result<Value, ResultsError> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    serde_json::from_str(&text).map_err(|e| ResultsError::Format { path: path.to_path_buf(), msg: e.to_string() })
}

/// The run folder's probe records (`told train --probe`), one line per evaluation.
pub const PROBE_FILE: &str = "probe.jsonl";

/// Trims a run folder back to env step `step` for a resume: the rows of `eval.csv` and the lines
/// of `train.jsonl` and `probe.jsonl` written after it (the resume computes them again), and a
/// last line the machine did not finish writing. Missing files stay missing.
pub fn truncate_run_after(dir: &Path, step: u64) -> Result<(), ResultsError> {
    keep_eval_rows_until(&dir.join("eval.csv"), step)?;
    for name in ["train.jsonl", PROBE_FILE] {
        keep_jsonl_until(&dir.join(name), step)?;
    }
    Ok(())
}

/// `text` up to its last newline: a last line without one was cut short by a crash.
fn complete_lines(text: &str) -> &str {
    if text.ends_with('\n') { text } else { text.rsplit_once('\n').map_or("", |(a, _)| a) }
}

/// Keeps the rows of an `eval.csv` at env steps up to `step`, the header, and no line cut short.
fn keep_eval_rows_until(path: &Path, step: u64) -> Result<(), ResultsError> {
    if !path.exists() {
        return Ok(());
    }
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    let mut lines = complete_lines(&text).lines();
    let mut out = format!("{}\n", lines.next().unwrap_or_default());
    for line in lines.filter(|l| !l.trim().is_empty()) {
        let at: Option<u64> = line.split(',').next().and_then(|s| s.parse().ok());
        if at.is_some_and(|s| s <= step) {
            out.push_str(line);
            out.push('\n');
        }
    }
    write_atomic(path, out.as_bytes())
}

/// Keeps the lines of a JSON-lines file whose `step` is at most `step`, and those without one,
/// and no line cut short.
fn keep_jsonl_until(path: &Path, step: u64) -> Result<(), ResultsError> {
    if !path.exists() {
        return Ok(());
    }
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    let kept: String = complete_lines(&text)
        .lines()
        .filter(|l| serde_json::from_str::<Value>(l).ok().and_then(|v| v["step"].as_u64()).is_none_or(|s| s <= step))
        .map(|l| format!("{l}\n"))
        .collect();
    write_atomic(path, kept.as_bytes())
}

/// Rewrites an `eval.csv` of the eight columns before `updates` with the ninth, empty, so that
/// a resumed run appends rows of the same width as its header; a no-op on a current file.
fn upgrade_eval_csv(path: &Path) -> Result<(), ResultsError> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header.split(',').count() != EVAL_COLUMNS_V1 {
        return Ok(());
    }
    let mut out = format!("{}\n", EVAL_COLUMNS.join(","));
    for line in lines.filter(|l| !l.trim().is_empty()) {
        out.push_str(line);
        out.push_str(",\n");
    }
    write_atomic(path, out.as_bytes())
}

/// Reads a run folder's `eval.csv` back (for checks and resumes).
pub fn read_eval_csv(path: &Path) -> Result<Vec<EvalRow>, ResultsError> {
    let f = File::open(path).map_err(io_err(path))?;
    let mut rows = Vec::new();
    let mut lines = BufReader::new(f).lines();
    let header = lines.next().transpose().map_err(io_err(path))?.unwrap_or_default();
    let cols: Vec<&str> = header.split(',').collect();
    if cols.len() < 3 || cols[..3] != ["step", "reward", "seed"] {
        return Err(ResultsError::Format { path: path.to_path_buf(), msg: format!("expected the columns step,reward,seed first, found '{header}'") });
    }
    let width = cols.len();
    if width != EVAL_COLUMNS.len() && width != EVAL_COLUMNS_V1 {
        return Err(ResultsError::Format {
            path: path.to_path_buf(),
            msg: format!("expected the columns {} (or the first eight of them), found '{header}'", EVAL_COLUMNS.join(",")),
        });
    }
    for (i, line) in lines.enumerate() {
        let line = line.map_err(io_err(path))?;
        if line.trim().is_empty() {
            continue;
        }
        let bad = |msg: &str| ResultsError::Format { path: path.to_path_buf(), msg: format!("line {}: {msg}: '{line}'", i + 2) };
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != width {
            return Err(bad("wrong number of fields"));
        }
        let num = |k: usize| f[k].parse::<f64>().map_err(|_| bad("not a number"));
        rows.push(EvalRow {
            step: f[0].parse().map_err(|_| bad("bad step"))?,
            reward: num(1)?,
            seed: f[2].parse().map_err(|_| bad("bad seed"))?,
            reward_std: num(3)?,
            reward_min: num(4)?,
            reward_max: num(5)?,
            episodes: f[6].parse().map_err(|_| bad("bad episodes"))?,
            wall_s: num(7)?,
            updates: match f.get(8).map(|u| u.trim()) {
                None | Some("") => None,
                Some(u) => Some(u.parse().map_err(|_| bad("bad updates"))?),
            },
        });
    }
    Ok(rows)
}

/// The git revision the running binary was built from (with `-dirty` when its tree had
/// uncommitted changes), or, for a build outside a git checkout, the current directory's
/// revision, or "unknown".
pub fn git_revision() -> String {
    match option_env!("TOLD_BUILD_REVISION") {
        Some(rev) if rev != "unknown" && !rev.is_empty() => rev.to_string(),
        _ => cwd_git_revision(),
    }
}

/// The git revision of the current directory's repository (with `-dirty` when it has
/// uncommitted changes), or "unknown".
pub fn cwd_git_revision() -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match run(&["rev-parse", "HEAD"]) {
        Some(rev) if !rev.is_empty() => {
            let dirty = run(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{rev}-dirty") } else { rev }
        }
        _ => "unknown".into(),
    }
}

/// `/proc/cpuinfo`'s value of `key` for the first CPU.
fn cpuinfo_field(cpuinfo: &str, key: &str) -> Option<String> {
    cpuinfo.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        (k.trim() == key).then(|| v.trim().to_string())
    })
}

/// The CPU kind, as far as float results go: `cpu_id` (vendor, family, model, stepping, which
/// name the CPU generation where a VM hides the model name) and `simd`, the widest vector
/// instructions it has (avx512f, avx2, avx, sse4_2 or none), which decide the kernels libtorch
/// runs. Runs on two kinds round differently, so a run is bit-for-bit repeatable on its own
/// kind only. Read from `/proc/cpuinfo` text; `None` where it does not say.
pub fn cpu_kind(cpuinfo: &str) -> (Option<String>, Option<String>) {
    let field = |k: &str| cpuinfo_field(cpuinfo, k);
    let id = match (field("vendor_id"), field("cpu family"), field("model"), field("stepping")) {
        (Some(v), Some(f), Some(m), Some(s)) => Some(format!("{v} family {f} model {m} stepping {s}")),
        _ => None,
    };
    let simd = field("flags").map(|flags| {
        let have: Vec<&str> = flags.split_whitespace().collect();
        ["avx512f", "avx2", "avx", "sse4_2"].into_iter().find(|f| have.contains(f)).unwrap_or("none").to_string()
    });
    (id, simd)
}

/// What machine ran this: host, OS, CPU model and kind ([`cpu_kind`]), cores, memory, libtorch
/// threads.
pub fn machine_info() -> Value {
    let read = |p: &str| fs::read_to_string(p).unwrap_or_default();
    let cpuinfo = read("/proc/cpuinfo");
    let cpu = cpuinfo_field(&cpuinfo, "model name");
    let (cpu_id, simd) = cpu_kind(&cpuinfo);
    let mem_kb = read("/proc/meminfo").lines().find_map(|l| l.strip_prefix("MemTotal:").and_then(|r| r.trim().split(' ').next()?.parse::<u64>().ok()));
    json!({
        "hostname": read("/proc/sys/kernel/hostname").trim(),
        "os": std::env::consts::OS,
        "arch": std::env::consts::ARCH,
        "cpu": cpu,
        "cpu_id": cpu_id,
        "simd": simd,
        "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "memory_gib": mem_kb.map(|k| (k as f64 / 1048576.0 * 10.0).round() / 10.0),
        "torch_threads": tch::get_num_threads(),
        "cuda_available": tch::Cuda::is_available(),
    })
}

/// Peak resident memory of this process in MiB (Linux `VmHWM`), if known.
pub fn peak_rss_mib() -> Option<f64> {
    let status = fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status.lines().find_map(|l| l.strip_prefix("VmHWM:"))?.trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb / 1024.0)
}

/// The current UTC time as RFC 3339 (`2026-12-13T06:53:25Z`).
pub fn now_rfc3339() -> String {
    let secs = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    rfc3339(secs)
}

fn rfc3339(secs: u64) -> String {
    let days = (secs / 86400) as i64;
    let rem = secs % 86400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_known_dates() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339(1_796_972_005), "2026-12-11T06:53:25Z");
    }

    #[test]
    fn the_cpu_kind_names_the_generation_and_the_widest_vector_instructions() {
        let zen5 = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 26\nmodel\t\t: 2\nmodel name\t: AMD EPYC\nstepping\t: 1\nflags\t\t: fpu sse4_2 avx avx2 avx512f avx512bw\n\nprocessor\t: 1\nmodel\t\t: 9\n";
        assert_eq!(cpu_kind(zen5), (Some("AuthenticAMD family 26 model 2 stepping 1".into()), Some("avx512f".into())));
        assert_eq!(cpuinfo_field(zen5, "model name").as_deref(), Some("AMD EPYC"), "'model' is not 'model name'");
        let avx2 = zen5.replace(" avx512f avx512bw", "").replace("model\t\t: 2", "model\t\t: 1").replace("26", "25");
        assert_eq!(cpu_kind(&avx2), (Some("AuthenticAMD family 25 model 1 stepping 1".into()), Some("avx2".into())));
        assert_eq!(cpu_kind("processor\t: 0\n"), (None, None));
    }

    #[test]
    fn eval_row_statistics() {
        let r = EvalRow::from_returns(100, 3, &[1.0, 3.0], 0.5);
        assert_eq!((r.reward, r.reward_std, r.reward_min, r.reward_max, r.episodes), (2.0, 1.0, 1.0, 3.0, 2));
    }

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("told-results-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn truncate_run_after_keeps_rows_up_to_the_step_and_no_line_cut_short() {
        let dir = tmpdir("trunc");
        fs::create_dir_all(&dir).unwrap();
        let header = EVAL_COLUMNS.join(",");
        fs::write(dir.join("eval.csv"), format!("{header}\n0,1,7\n500,2,7\n1000,3,7\n600,4")).unwrap();
        fs::write(dir.join("train.jsonl"), "{\"step\":100}\n{\"note\":\"no step\"}\n{\"step\":600}\n{\"step\":1200}\n{\"step\":13").unwrap();
        fs::write(dir.join("probe.jsonl"), "{\"step\":500}\n{\"step\":1000}\n").unwrap();
        truncate_run_after(&dir, 600).unwrap();
        assert_eq!(fs::read_to_string(dir.join("eval.csv")).unwrap(), format!("{header}\n0,1,7\n500,2,7\n"));
        assert_eq!(fs::read_to_string(dir.join("train.jsonl")).unwrap(), "{\"step\":100}\n{\"note\":\"no step\"}\n{\"step\":600}\n");
        assert_eq!(fs::read_to_string(dir.join("probe.jsonl")).unwrap(), "{\"step\":500}\n");
        // A folder without the row files is left as it is.
        let empty = tmpdir("trunc-empty");
        fs::create_dir_all(&empty).unwrap();
        truncate_run_after(&empty, 600).unwrap();
        assert_eq!(fs::read_dir(&empty).unwrap().count(), 0);
        // One that is there but cannot be read fails the resume rather than being skipped.
        fs::create_dir_all(empty.join("train.jsonl")).unwrap();
        assert!(truncate_run_after(&empty, 600).is_err());
        let _ = fs::remove_dir_all(&dir);
        let _ = fs::remove_dir_all(&empty);
    }

    #[test]
    fn run_folder_round_trip_and_resume() {
        let dir = tmpdir("rt");
        let mut w = RunWriter::create(&dir, json!({"config": {"a": 1}, "seed": 7}), false).unwrap();
        w.eval(&EvalRow::from_returns(0, 7, &[-5.0, -7.0], 1.0)).unwrap();
        w.train(&json!({"step": 1, "loss": 0.5})).unwrap();
        drop(w);
        let head: Value = read_json(&dir.join("run.json")).unwrap();
        assert_eq!(head["status"], "running");
        assert_eq!(head["seed"], 7);
        // A second fresh run into the same folder is refused; a resume appends.
        let err = RunWriter::create(&dir, json!({"seed": 7}), false).err().unwrap().to_string();
        assert!(err.contains("--resume"), "{err}");
        let mut w = RunWriter::create(&dir, json!({"config": {"a": 1}, "seed": 7}), true).unwrap();
        w.eval(&EvalRow::from_returns(100, 7, &[-1.0], 2.0)).unwrap();
        w.finish("complete").unwrap();
        let rows = read_eval_csv(&dir.join("eval.csv")).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!((rows[0].step, rows[0].reward, rows[1].step), (0, -6.0, 100));
        let head: Value = read_json(&dir.join("run.json")).unwrap();
        assert_eq!(head["status"], "complete");
        assert_eq!(head["resumed_at"].as_array().unwrap().len(), 1);
        assert!(head["end_time"].is_string());
        let train = fs::read_to_string(dir.join("train.jsonl")).unwrap();
        assert_eq!(train.lines().count(), 1);
        fs::remove_dir_all(&dir).unwrap();
    }

    /// A `Write` into a shared buffer, to read back what the stream received.
    #[derive(Clone, Default)]
    struct Shared(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn stream_gets_every_record_as_json_lines() {
        let dir = tmpdir("stream");
        let buf = Shared::default();
        let mut w = RunWriter::create(&dir, json!({"config": {}, "seed": 1}), false).unwrap();
        w.stream_to(Box::new(buf.clone()));
        w.eval(&EvalRow::from_returns(10, 1, &[2.0], 0.1)).unwrap();
        w.train(&json!({"step": 11, "loss": 0.25})).unwrap();
        w.finish("complete").unwrap();
        w.close_stream();
        let text = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        let recs: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        let kinds: Vec<&str> = recs.iter().map(|r| r["kind"].as_str().unwrap()).collect();
        assert_eq!(kinds, ["header", "eval", "train", "status"]);
        assert_eq!((recs[0]["header"]["seed"].as_u64(), recs[1]["row"]["step"].as_u64()), (Some(1), Some(10)));
        assert_eq!(recs[2]["metrics"]["loss"], 0.25);
        assert_eq!(recs[3]["status"], "complete");
        // The files are unchanged by the stream.
        assert_eq!(read_eval_csv(&dir.join("eval.csv")).unwrap().len(), 1);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn eval_csv_with_wrong_columns_is_rejected() {
        let dir = tmpdir("bad");
        fs::create_dir_all(&dir).unwrap();
        fs::write(dir.join("eval.csv"), "reward,step\n1,2\n").unwrap();
        let err = read_eval_csv(&dir.join("eval.csv")).err().unwrap().to_string();
        assert!(err.contains("step,reward,seed"), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn eight_column_files_are_read_and_a_resume_widens_them() {
        let dir = tmpdir("v1");
        fs::create_dir_all(&dir).unwrap();
        let old = "step,reward,seed,reward_std,reward_min,reward_max,episodes,wall_s\n0,-6,7,1,-7,-5,2,1.000\n";
        fs::write(dir.join("eval.csv"), old).unwrap();
        fs::write(dir.join("run.json"), r#"{"seed": 7}"#).unwrap();
        let rows = read_eval_csv(&dir.join("eval.csv")).unwrap();
        assert_eq!((rows.len(), rows[0].reward, rows[0].updates), (1, -6.0, None));
        let mut w = RunWriter::create(&dir, json!({"config": {}, "seed": 7}), true).unwrap();
        w.eval(&EvalRow::from_returns(100, 7, &[-1.0], 2.0).with_updates(Some(25))).unwrap();
        drop(w);
        let text = fs::read_to_string(dir.join("eval.csv")).unwrap();
        let widths: Vec<usize> = text.lines().map(|l| l.split(',').count()).collect();
        assert_eq!(widths, [9, 9, 9], "{text}");
        let rows = read_eval_csv(&dir.join("eval.csv")).unwrap();
        assert_eq!((rows[0].updates, rows[1].step, rows[1].updates), (None, 100, Some(25)));
        // A row of another width than its header is refused.
        fs::write(dir.join("eval.csv"), format!("{}\n0,1,2\n", EVAL_COLUMNS.join(","))).unwrap();
        assert!(read_eval_csv(&dir.join("eval.csv")).err().unwrap().to_string().contains("wrong number of fields"));
        fs::remove_dir_all(&dir).unwrap();
    }
}

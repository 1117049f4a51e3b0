//! `RunWriter`: told-core's run-folder writer (`told_core::results::RunWriter`, the one
//! `told train` writes with) for the runs driven from Python (`lightzero_adapter.sez`,
//! `lightzero_adapter.train`), so that the format is written in one place.

use std::path::PathBuf;
use std::time::Instant;

use pyo3::exceptions::{PyFileExistsError, PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde_json::{Map, Number, Value, json};
use told_core::lock::RunLock;
use told_core::results::{self, EvalRow, ResultsError};

fn to_py(e: ResultsError) -> PyErr {
    match e {
        ResultsError::Io { .. } => PyOSError::new_err(e.to_string()),
        ResultsError::Format { .. } => PyValueError::new_err(e.to_string()),
    }
}

/// A Python value as JSON: dicts (keys as `str`), lists, tuples, strings, numbers, booleans and
/// None as themselves; a non-finite float as the string `inf`, `-inf` or `nan` (JSON has no
/// such number); anything else as its `repr`.
fn to_json(obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if obj.is_instance_of::<PyInt>() {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(json!(i));
        }
        if let Ok(u) = obj.extract::<u64>() {
            return Ok(json!(u));
        }
        return Ok(Value::String(obj.str()?.to_string()));
    }
    if let Ok(f) = obj.cast::<PyFloat>() {
        return Ok(float(f.value()));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.to_str()?.to_string()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut m = Map::new();
        for (k, v) in d.iter() {
            let key = match k.cast::<PyString>() {
                Ok(s) => s.to_str()?.to_string(),
                Err(_) => k.str()?.to_string(),
            };
            m.insert(key, to_json(&v)?);
        }
        return Ok(Value::Object(m));
    }
    if let Ok(l) = obj.cast::<PyList>() {
        return l.iter().map(|v| to_json(&v)).collect::<PyResult<Vec<_>>>().map(Value::Array);
    }
    if let Ok(t) = obj.cast::<PyTuple>() {
        return t.iter().map(|v| to_json(&v)).collect::<PyResult<Vec<_>>>().map(Value::Array);
    }
    Ok(Value::String(obj.repr()?.to_string()))
}

fn float(x: f64) -> Value {
    match Number::from_f64(x) {
        Some(n) => Value::Number(n),
        None if x.is_nan() => json!("nan"),
        None => json!(if x > 0.0 { "inf" } else { "-inf" }),
    }
}

/// JSON as Python values (`json.loads` of its text).
fn to_py_value<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

fn row_dict<'py>(py: Python<'py>, row: &EvalRow) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("step", row.step)?;
    d.set_item("reward", row.reward)?;
    d.set_item("seed", row.seed)?;
    d.set_item("reward_std", row.reward_std)?;
    d.set_item("reward_min", row.reward_min)?;
    d.set_item("reward_max", row.reward_max)?;
    d.set_item("episodes", row.episodes)?;
    d.set_item("wall_s", row.wall_s)?;
    d.set_item("updates", row.updates)?;
    Ok(d)
}

/// A run folder being written, in told's result format (rust/told-core/src/results.rs):
/// `run.json` (the header, rewritten atomically at each change), `eval.csv` (a row an
/// evaluation) and `train.jsonl` (a JSON object a line of training metrics), each row flushed
/// as it is written.
///
/// `header` holds what `run.json` says besides the writer's own fields (`start_time`,
/// `end_time`, `status`, `git_revision`, `machine`, `command`), and at least `seed` (a
/// non-negative integer: the `seed` column). The writer holds the folder's `run.lock` until
/// `finish`; a folder that already holds a run is refused (FileExistsError) unless
/// `overwrite` (its run.json, eval.csv and train.jsonl are replaced), or `resume_at` (the
/// env step of the state a run goes on from: its eval.csv rows and train.jsonl lines after
/// that step are dropped,
/// run.json keeps its start time and gains `resumed_at`, and new rows are appended).
#[pyclass(module = "lightzero_adapter._native", unsendable)]
pub struct RunWriter {
    writer: Option<results::RunWriter>,
    lock: Option<RunLock>,
    dir: PathBuf,
    seed: u64,
    start: Instant,
}

impl RunWriter {
    fn open(&mut self) -> PyResult<&mut results::RunWriter> {
        let dir = self.dir.display().to_string();
        self.writer.as_mut().ok_or_else(|| PyRuntimeError::new_err(format!("{dir}: the run is finished; it takes no more records")))
    }

    fn elapsed(&self) -> f64 {
        (self.start.elapsed().as_secs_f64() * 1000.0).round() / 1000.0
    }
}

#[pymethods]
impl RunWriter {
    #[new]
    #[pyo3(signature = (dir, header, overwrite = false, resume_at = None))]
    fn new(dir: PathBuf, header: &Bound<'_, PyDict>, overwrite: bool, resume_at: Option<u64>) -> PyResult<Self> {
        let header = to_json(header.as_any())?;
        let seed = header.get("seed").and_then(Value::as_u64).ok_or_else(|| {
            PyValueError::new_err(format!("the run header needs `seed`, a non-negative integer (got {})", header.get("seed").unwrap_or(&Value::Null)))
        })?;
        let lock = RunLock::acquire(&dir).map_err(|e| PyFileExistsError::new_err(e.to_string()))?;
        if let Some(step) = resume_at {
            // The rows after the state resumed from are computed again.
            if !dir.join("run.json").exists() {
                return Err(PyFileNotFoundError::new_err(format!("{} holds no run to resume (no run.json)", dir.display())));
            }
            results::truncate_run_after(&dir, step).map_err(to_py)?;
            let writer = results::RunWriter::create(&dir, header, true).map_err(to_py)?;
            return Ok(RunWriter { writer: Some(writer), lock: Some(lock), dir, seed, start: Instant::now() });
        }
        if dir.join("run.json").exists() {
            if !overwrite {
                return Err(PyFileExistsError::new_err(format!(
                    "{} already holds a run (run.json); pass --overwrite or choose another --out",
                    dir.display()
                )));
            }
            std::fs::remove_file(dir.join("run.json")).map_err(|e| PyOSError::new_err(format!("{}: {e}", dir.join("run.json").display())))?;
        }
        let writer = results::RunWriter::create(&dir, header, false).map_err(to_py)?;
        Ok(RunWriter { writer: Some(writer), lock: Some(lock), dir, seed, start: Instant::now() })
    }

    /// The run folder.
    #[getter]
    fn dir(&self) -> PathBuf {
        self.dir.clone()
    }

    /// Sets one top-level field of `run.json` (rewritten at once).
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let value = to_json(value)?;
        self.open()?.set(key, value).map_err(to_py)
    }

    /// Appends the row of one evaluation at env step `step` (its episodes' returns) to
    /// `eval.csv` and returns it; `wall_s` defaults to the seconds since the writer was made;
    /// `updates`: the gradient updates made before it (the column is left empty without).
    #[pyo3(signature = (step, returns, wall_s = None, updates = None))]
    fn eval<'py>(&mut self, py: Python<'py>, step: u64, returns: Vec<f64>, wall_s: Option<f64>, updates: Option<u64>) -> PyResult<Bound<'py, PyDict>> {
        if returns.is_empty() {
            return Err(PyValueError::new_err(format!("the evaluation at env step {step} has no episode returns")));
        }
        let row = EvalRow::from_returns(step, self.seed, &returns, wall_s.unwrap_or_else(|| self.elapsed())).with_updates(updates);
        self.open()?.eval(&row).map_err(to_py)?;
        row_dict(py, &row)
    }

    /// Appends one record of training metrics (a dict) to `train.jsonl`.
    fn train(&mut self, metrics: &Bound<'_, PyDict>) -> PyResult<()> {
        let metrics = to_json(metrics.as_any())?;
        self.open()?.train(&metrics).map_err(to_py)
    }

    /// The rows of `eval.csv` so far, read back from the file.
    #[getter]
    fn rows<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let rows = results::read_eval_csv(&self.dir.join("eval.csv")).map_err(to_py)?;
        rows.iter().map(|r| row_dict(py, r)).collect()
    }

    /// `run.json` as it is now.
    #[getter]
    fn header<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let path = self.dir.join("run.json");
        let text = std::fs::read_to_string(&path).map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
        let v: Value = serde_json::from_str(&text).map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
        to_py_value(py, &v)
    }

    /// Ends the run: `status` ("complete", or "failed: ..."), its end time, `wall_s` (seconds
    /// since the writer was made) and `peak_rss_mib` go to `run.json`, and the lock is released.
    #[pyo3(signature = (status = "complete"))]
    fn finish(&mut self, status: &str) -> PyResult<()> {
        let wall_s = self.elapsed();
        let w = self.open()?;
        w.set("wall_s", json!(wall_s)).map_err(to_py)?;
        w.set("peak_rss_mib", json!(results::peak_rss_mib())).map_err(to_py)?;
        w.finish(status).map_err(to_py)?;
        self.writer = None;
        self.lock = None;
        Ok(())
    }

    fn __repr__(&self) -> String {
        format!("RunWriter({:?}{})", self.dir.display().to_string(), if self.writer.is_some() { "" } else { ", finished" })
    }
}

//! Running the project's Python on a script that reads one JSON request on stdin and writes one
//! JSON answer on stdout: the gymnasium side of `told bench envs`, the Python that `told sweep
//! --ray` and `--rerun` start, and the reference computations the tests compare against
//! (gymnasium, PyTorch, mctx). The scripts themselves live outside the crates (tests/,
//! rust/told-cli/src/ray_driver.py).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The project's Python: `$TOLD_PYTHON` (an interpreter; the `told` console script of a pip
/// install sets it to its own), else `$TOLD_VENV/bin/python`, else `$VIRTUAL_ENV/bin/python`,
/// else `python3`.
pub fn project_python() -> PathBuf {
    if let Some(p) = std::env::var_os("TOLD_PYTHON").filter(|v| !v.is_empty()) {
        return PathBuf::from(p);
    }
    for var in ["TOLD_VENV", "VIRTUAL_ENV"] {
        if let Some(v) = std::env::var_os(var).filter(|v| !v.is_empty()) {
            return Path::new(&v).join("bin").join("python");
        }
    }
    PathBuf::from("python3")
}

/// Runs `py flags script` with `req` on stdin and parses its stdout as JSON. `what` names the
/// script in errors; `hint` (how to get a working environment) ends every error message.
pub fn run_json(py: &Path, flags: &[&str], script: &Path, req: &serde_json::Value, what: &str, hint: &str) -> Result<serde_json::Value, String> {
    let mut child = Command::new(py)
        .args(flags)
        .arg(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start Python `{}` ({e}); {hint}", py.display()))?;
    let body = serde_json::to_vec(req).map_err(|e| e.to_string())?;
    let mut stdin = child.stdin.take().ok_or("no stdin")?;
    // Write from a thread so that a large answer cannot deadlock against a large request.
    let writer = std::thread::spawn(move || stdin.write_all(&body));
    let out = child.wait_with_output().map_err(|e| format!("{what}: {e}"))?;
    let _ = writer.join();
    if !out.status.success() {
        return Err(format!(
            "the {what} `{} {}` failed ({}):\n{}\n{hint}",
            py.display(),
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    serde_json::from_slice(&out.stdout)
        .map_err(|e| format!("the {what}'s answer is not JSON ({e}); stderr:\n{}", String::from_utf8_lossy(&out.stderr)))
}

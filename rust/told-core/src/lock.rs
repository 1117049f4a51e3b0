//! One writer per run folder: `run.lock` names the process that holds it (pid, host, start
//! time). A second `told train` on the same folder is refused with the holder named; a lock
//! left by a process that died (same host, that pid no longer a running process) is stale and
//! taken over. The lock goes when its holder drops it (the process ends normally or by
//! SIGINT/SIGTERM, which `told train` handles); after kill -9 or a crash it stays until the
//! next writer finds it stale.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::{Error, Result};

/// A held run-folder lock; released on drop.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
}

fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map(|s| s.trim().to_string()).unwrap_or_else(|_| std::env::var("HOSTNAME").unwrap_or_default())
}

/// Whether `pid` is a live process on this machine (Linux: `/proc/PID`, a zombie counting as gone).
fn alive(pid: u64) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command name in parentheses: "Z" is a zombie.
        Ok(stat) => stat.rsplit_once(')').is_none_or(|(_, rest)| !rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

impl RunLock {
    /// Takes the lock of the run folder `dir` (created if missing).
    pub fn acquire(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| Error::Config(format!("{}: {e}", dir.display())))?;
        let path = dir.join("run.lock");
        let me = json!({"pid": std::process::id(), "host": host(), "since": crate::results::now_rfc3339()});
        for _ in 0..3 {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    f.write_all(me.to_string().as_bytes()).and_then(|()| f.sync_all()).map_err(|e| Error::Config(format!("{}: {e}", path.display())))?;
                    return Ok(RunLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    if let Some(who) = live_holder(dir, &path) {
                        return Err(Error::Config(format!("{who}; wait for it to finish, or if that process is gone, delete {}", path.display())));
                    }
                    let _ = std::fs::remove_file(&path);
                }
                Err(e) => return Err(Error::Config(format!("{}: {e}", path.display()))),
            }
        }
        Err(Error::Config(format!("{}: could not take the lock (another writer keeps taking it)", path.display())))
    }
}

/// The lock's holder when it is a live process (or another host's, or the lock is being
/// written now), as "DIR is being written by process PID on HOST since T (run.lock)"; None
/// when the lock is stale.
fn live_holder(dir: &Path, path: &Path) -> Option<String> {
    let holder: Value = std::fs::read_to_string(path).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or(Value::Null);
    let (pid, h) = (holder["pid"].as_u64(), holder["host"].as_str().unwrap_or(""));
    let stale = match pid {
        Some(pid) => h == host() && !alive(pid),
        // Unreadable: half-written by a holder that died at once, or being written now.
        None => std::fs::metadata(path).and_then(|m| m.modified()).is_ok_and(|t| t.elapsed().is_ok_and(|d| d.as_secs() > 10)),
    };
    (!stale).then(|| {
        format!(
            "{} is being written by process {} on {} since {} (run.lock)",
            dir.display(),
            pid.map_or("?".into(), |p| p.to_string()),
            if h.is_empty() { "?" } else { h },
            holder["since"].as_str().unwrap_or("?"),
        )
    })
}

/// Whether a live writer holds `dir` (see [`RunLock::acquire`]): its description, else None
/// (no lock, or a stale one). For callers that must not touch a folder another process is
/// writing, such as `told sweep` before it clears a run folder to start over.
pub fn held(dir: &Path) -> Option<String> {
    let path = dir.join("run.lock");
    if !path.exists() {
        return None;
    }
    live_holder(dir, &path)
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_refused_naming_the_holder_and_a_dead_holder_is_stale() {
        let d = std::env::temp_dir().join(format!("told-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let held = RunLock::acquire(&d).unwrap();
        let e = RunLock::acquire(&d).unwrap_err().to_string();
        assert!(e.contains(&format!("process {}", std::process::id())) && e.contains("run.lock"), "{e}");
        drop(held);
        assert!(!d.join("run.lock").exists(), "released on drop");
        // A lock of a process that is gone: taken over.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        std::fs::write(d.join("run.lock"), json!({"pid": dead, "host": host(), "since": "then"}).to_string()).unwrap();
        let _l = RunLock::acquire(&d).unwrap();
        // Another host's lock is never stale from here.
        drop(_l);
        std::fs::write(d.join("run.lock"), json!({"pid": dead, "host": "elsewhere", "since": "then"}).to_string()).unwrap();
        assert!(RunLock::acquire(&d).unwrap_err().to_string().contains("on elsewhere"));
        assert!(super::held(&d).is_some_and(|w| w.contains("on elsewhere")), "held() sees the same holder");
        std::fs::write(d.join("run.lock"), json!({"pid": dead, "host": host(), "since": "then"}).to_string()).unwrap();
        assert_eq!(super::held(&d), None, "a stale lock is not held");
        std::fs::remove_file(d.join("run.lock")).unwrap();
        assert_eq!(super::held(&d), None);
    }
}

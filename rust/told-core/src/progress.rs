//! A progress line for long runs: env steps, steps per second, the last eval return.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Prints progress to stderr: redrawn in place on a terminal (at most 4 times a second),
/// one line every 30 s otherwise (logs), and nothing when quiet.
pub struct Progress {
    label: String,
    total: u64,
    start: Instant,
    last_draw: Option<Instant>,
    tty: bool,
    quiet: bool,
    pub last_eval: Option<f64>,
}

impl Progress {
    pub fn new(label: impl Into<String>, total: u64, quiet: bool) -> Self {
        Progress { label: label.into(), total, start: Instant::now(), last_draw: None, tty: std::io::stderr().is_terminal(), quiet, last_eval: None }
    }

    /// Reports that `done` env steps are complete; draws when due (or when `force`).
    pub fn update(&mut self, done: u64, force: bool) {
        if self.quiet {
            return;
        }
        let every = if self.tty { Duration::from_millis(250) } else { Duration::from_secs(30) };
        if !force && self.last_draw.is_some_and(|t| t.elapsed() < every) {
            return;
        }
        self.last_draw = Some(Instant::now());
        let secs = self.start.elapsed().as_secs_f64();
        let rate = done as f64 / secs.max(1e-9);
        let eta = if rate > 0.0 { (self.total.saturating_sub(done)) as f64 / rate } else { f64::NAN };
        let eval = self.last_eval.map_or("-".to_string(), |r| format!("{r:.1}"));
        let line = format!(
            "[{}] {done}/{} env steps ({:.0}%)  {rate:.0} steps/s  eval {eval}  elapsed {secs:.0}s  eta {eta:.0}s",
            self.label,
            self.total,
            100.0 * done as f64 / self.total.max(1) as f64
        );
        let mut err = std::io::stderr();
        if self.tty {
            let _ = write!(err, "\r\x1b[2K{line}");
        } else {
            let _ = writeln!(err, "{line}");
        }
        let _ = err.flush();
    }

    /// Ends the progress line.
    pub fn finish(&mut self, done: u64) {
        self.update(done, true);
        if self.tty && !self.quiet {
            eprintln!();
        }
    }
}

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
    /// Where the steps-per-second count starts: step 0 at construction, or the loop's first
    /// step from [`Progress::begin`] (a resumed run's steps before it took no time here).
    rate_from: (u64, Instant),
    pub last_eval: Option<f64>,
}

/// Below this many seconds of counted steps the rate and the ETA are not shown (`-`) until the
/// last line: the first steps' rate (the seed phase, no updates yet) says little about the rest.
const MIN_RATE_SECS: f64 = 5.0;

impl Progress {
    pub fn new(label: impl Into<String>, total: u64, quiet: bool) -> Self {
        let start = Instant::now();
        Progress { label: label.into(), total, start, last_draw: None, tty: std::io::stderr().is_terminal(), quiet, rate_from: (0, start), last_eval: None }
    }

    /// Starts the steps-per-second count at `done` env steps (0, or where a resumed run goes on).
    pub fn begin(&mut self, done: u64) {
        self.rate_from = (done, Instant::now());
    }

    /// The progress line at `done` steps, `elapsed` s after the start, with `counted` steps done
    /// in `counted_secs` s since [`Progress::begin`].
    fn line(&self, done: u64, elapsed: f64, counted: u64, counted_secs: f64) -> String {
        // The last line (all steps done) always has its rate.
        let (rate, eta) = if counted > 0 && counted_secs > 0.0 && (counted_secs >= MIN_RATE_SECS || done >= self.total) {
            let rate = counted as f64 / counted_secs;
            (format!("{rate:.0}"), format!("{:.0}s", self.total.saturating_sub(done) as f64 / rate))
        } else {
            ("-".to_string(), "-".to_string())
        };
        let eval = self.last_eval.map_or("-".to_string(), |r| format!("{r:.1}"));
        format!(
            "[{}] {done}/{} env steps ({:.0}%)  {rate} steps/s  eval {eval}  elapsed {elapsed:.0}s  eta {eta}",
            self.label,
            self.total,
            100.0 * done as f64 / self.total.max(1) as f64
        )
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
        let (from, at) = self.rate_from;
        let line = self.line(done, self.start.elapsed().as_secs_f64(), done.saturating_sub(from), at.elapsed().as_secs_f64());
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_counts_only_this_process_steps_and_waits_for_a_few_seconds() {
        let mut p = Progress::new("run", 2000, true);
        p.last_eval = Some(12.34);
        // Resumed at 1,000 steps: 100 more in 10 s is 10 steps/s, 900 to go is 90 s.
        let line = p.line(1100, 12.0, 100, 10.0);
        assert_eq!(line, "[run] 1100/2000 env steps (55%)  10 steps/s  eval 12.3  elapsed 12s  eta 90s");
        // Too early to tell: neither a rate nor an ETA.
        let early = p.line(1001, 1.0, 1, 0.5);
        assert!(early.contains("  - steps/s") && early.ends_with("eta -"), "{early}");
        assert!(Progress::new("run", 10, true).line(0, 9.0, 0, 9.0).ends_with("eta -"));
        // The last line has its rate however short the run.
        assert!(p.line(2000, 3.0, 100, 2.0).contains("  50 steps/s") && p.line(2000, 3.0, 100, 2.0).ends_with("eta 0s"));
    }
}

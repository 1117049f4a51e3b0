//! Every random draw of the TD-MPC2 update and of the MPPI planner goes through this module,
//! so a test can see each one and hand the very same draws to a reference implementation
//! (`tests/tdmpc2_reference.py`, checked by `tests/tdmpc2_reference.rs`).
//!
//! The draws come from libtorch's generator as before; [`record`] runs a closure with a tape
//! switched on for the current thread, and every draw made meanwhile is copied onto it with a
//! tag that says what it is:
//!
//! | tag | what | shape |
//! |---|---|---|
//! | `pi` | the policy's Gaussian noise eps (`WorldModel::pi`, continuous) | the mean's |
//! | `q_heads` | the two Q heads chosen for `Q(min|avg)` (`WorldModel::q`) | `[2]` Int64 |
//! | `dropout` | a Q net's dropout mask, 0 or `1 / (1 - p)` (`layers::dropout`) | `[heads, rows, mlp_dim]` |
//! | `mppi.noise` | an MPPI iteration's `N(0, 1)` draws | `[H, E, N - P, A]` |
//! | `mppi.gumbel` | the `Exp(1)` draws of the elite choice (Gumbel-max) | `[E, K]` |
//! | `mppi.action_noise` | the exploration noise of a training plan | `[E, A]` |
//!
//! The tape also carries, for the same checks, results that nothing returns ([`note`]):
//! `td_target` (`[H, B, 1]`, the update's TD targets), and per MPPI plan `mppi.pi_actions`
//! (`[H, E, P, A]`) and per iteration `mppi.value` (`[E, N]`), `mppi.elite_idx` and
//! `mppi.score` (`[E, K]`, best first), `mppi.mean` and `mppi.std` (`[H, E, A]`).
//!
//! Off the tape (the default) a draw or a note costs one thread-local check.

use std::cell::RefCell;

use tch::{Device, Kind, Tensor};

/// The draws recorded by [`record`], in the order they were made.
pub type Tape = Vec<(&'static str, Tensor)>;

thread_local! {
    static TAPE: RefCell<Option<Tape>> = const { RefCell::new(None) };
}

/// Runs `f` with the tape on and returns its result and every draw it made. Not re-entrant:
/// a nested call records into its own tape and the outer one misses those draws.
pub fn record<T>(f: impl FnOnce() -> T) -> (T, Tape) {
    let outer = TAPE.with(|t| t.replace(Some(Vec::new())));
    let out = f();
    let tape = TAPE.with(|t| t.replace(outer)).unwrap_or_default();
    (out, tape)
}

/// Puts a copy of `x` on the tape, if one is recording.
pub fn note(tag: &'static str, x: &Tensor) {
    TAPE.with(|t| {
        if let Some(tape) = t.borrow_mut().as_mut() {
            tape.push((tag, x.detach().to_device(Device::Cpu).copy()));
        }
    });
}

/// Whether a tape is recording (so callers can skip building what only the tape needs).
pub fn recording() -> bool {
    TAPE.with(|t| t.borrow().is_some())
}

/// `N(0, 1)` draws of `shape`.
pub fn randn(tag: &'static str, shape: &[i64], opts: (Kind, Device)) -> Tensor {
    let x = Tensor::randn(shape, opts);
    note(tag, &x);
    x
}

/// `N(0, 1)` draws shaped like `like`.
pub fn randn_like(tag: &'static str, like: &Tensor) -> Tensor {
    let x = like.randn_like();
    note(tag, &x);
    x
}

/// `Exp(1)` draws of `shape`.
pub fn exponential(tag: &'static str, shape: &[i64], opts: (Kind, Device)) -> Tensor {
    let mut x = Tensor::empty(shape, opts);
    let _ = x.exponential_(1.0);
    note(tag, &x);
    x
}

/// The first `k` of a random permutation of `0..n` (Int64, on `device`).
pub fn choose(tag: &'static str, n: i64, k: i64, device: Device) -> Tensor {
    let idx = Tensor::randperm(n, (Kind::Int64, device)).narrow(0, 0, k);
    note(tag, &idx);
    idx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tape_holds_what_was_drawn_and_only_while_recording() {
        let opts = (Kind::Float, Device::Cpu);
        let (x, tape) = record(|| {
            let a = randn("a", &[3], opts);
            let b = choose("b", 5, 2, Device::Cpu);
            (a, b)
        });
        assert_eq!(tape.iter().map(|(t, _)| *t).collect::<Vec<_>>(), ["a", "b"]);
        assert!(tape[0].1.equal(&x.0) && tape[1].1.equal(&x.1));
        // The tape is a copy: changing the draw afterwards leaves it as drawn.
        let mut a = x.0;
        let _ = a.fill_(7.0);
        assert!(!tape[0].1.equal(&a));
        assert!(!recording());
        let _ = randn("c", &[2], opts);
        let ((), tape) = record(|| ());
        assert!(tape.is_empty(), "draws outside record are not kept");
    }
}

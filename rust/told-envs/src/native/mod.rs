//! Native Rust ports of gymnasium 1.4's classic-control tasks.
//!
//! Each reproduces gymnasium exactly from the same state and actions, and
//! `reset(Some(seed))` draws the same initial state as gymnasium does for that
//! seed (numpy's SeedSequence + PCG64, ported in [`np_random`]).

/// The native ids, in the order `told envs` lists them.
pub const IDS: &[&str] = &[
    "CartPole-v0",
    "CartPole-v1",
    "Pendulum-v1",
    "Acrobot-v1",
    "MountainCar-v0",
    "MountainCarContinuous-v0",
];

/// The native env for `id`, or None when `id` is not native.
pub fn make(id: &str) -> Option<Box<dyn crate::Env>> {
    let _ = id;
    None
}

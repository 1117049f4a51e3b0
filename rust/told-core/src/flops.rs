//! Counting the matmul arithmetic the model runs, for the benchmarks' physical-limit figures.
//!
//! Every dense layer adds, as it runs, `2 rows in out` floating-point operations per member
//! (a multiply and an add per weight per row) for its forward pass, and, when autograd records
//! it, what the backward pass of that layer will cost: another `2 rows in out` for the weight's
//! gradient when the weight requires one, and another for the input's gradient when the input
//! requires one (so a layer of detached weights, as in TD-MPC2's policy loss through the Q
//! ensemble, counts one matmul for its backward, and an encoder's first layer none for its
//! input). The count is of matmuls only: LayerNorm, Mish, SimNorm, softmax, the two-hot
//! decoding and the optimiser are left out, so a rate computed from it compares with the
//! rate of a plain matmul (the machine's limit for this work) and understates the work done.
//! Both the libtorch layers ([`crate::layers::Mlp`]) and the plain-Rust inference path
//! ([`crate::inference`]) count. The counter is per thread and counts only inside [`counted`]:
//! elsewhere (training, acting) a layer asks one thread-local flag and does nothing more.

use std::cell::Cell;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
    /// How many [`counted`] calls are running on this thread.
    static ACTIVE: Cell<u32> = const { Cell::new(0) };
}

/// Whether this thread is counting (inside [`counted`]).
#[inline]
pub fn active() -> bool {
    ACTIVE.with(Cell::get) > 0
}

/// Adds `n` floating-point operations to this thread's count (when [`active`]).
#[inline]
pub fn add(n: u64) {
    if active() {
        COUNT.with(|c| c.set(c.get().wrapping_add(n)));
    }
}

/// Runs `f` and returns its result with the operations counted on this thread while it ran.
pub fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
    /// Ends the counting even when `f` unwinds.
    struct Active;
    impl Drop for Active {
        fn drop(&mut self) {
            ACTIVE.with(|a| a.set(a.get() - 1));
        }
    }
    ACTIVE.with(|a| a.set(a.get() + 1));
    let _active = Active;
    let before = COUNT.with(Cell::get);
    let out = f();
    (out, COUNT.with(Cell::get).wrapping_sub(before))
}

/// The operations of one dense layer `rows x inp -> rows x out` over `members` ensemble
/// members, forward and (as described in the module's documentation) the backward autograd
/// will run: `weight_grad` and `input_grad` say which gradients it needs.
pub fn dense(rows: u64, inp: u64, out: u64, members: u64, weight_grad: bool, input_grad: bool) -> u64 {
    let one = 2 * rows * inp * out * members;
    one * (1 + weight_grad as u64 + input_grad as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::world_model::{QParams, WorldModel};
    use tch::{Device, Kind, Tensor};

    #[test]
    fn a_layer_counts_forward_and_the_backward_autograd_needs() {
        assert_eq!(dense(3, 4, 5, 1, false, false), 120);
        assert_eq!(dense(3, 4, 5, 2, true, false), 480);
        assert_eq!(dense(3, 4, 5, 1, true, true), 360);
    }

    /// The world model's networks count exactly what their shapes say: the encoder of the
    /// cpu preset (obs -> 128 -> 64) on 10 rows without a gradient, then with one, and the Q
    /// ensemble (2 members, 65 -> 256 -> 256 -> 101) with detached
    /// weights and an input that requires a gradient.
    #[test]
    fn the_model_counts_its_layer_shapes() {
        let cfg = Config::preset("cpu").unwrap();
        let m = WorldModel::new(&cfg, 3, 1, false, Device::Cpu);
        let obs = Tensor::randn([10, 3], (Kind::Float, Device::Cpu));
        let (_, fwd) = counted(|| tch::no_grad(|| m.encode(&obs)));
        let before = COUNT.with(Cell::get);
        let _ = m.encode(&obs);
        assert_eq!(COUNT.with(Cell::get), before, "nothing is counted outside `counted`");
        assert_eq!(fwd, 2 * 10 * (3 * 128 + 128 * 64));
        // With gradients: the first layer's weight gradient (not its input's: observations
        // need none), the second layer's weight and input gradients.
        let (_, with_grad) = counted(|| m.encode(&obs));
        assert_eq!(with_grad, 2 * (2 * 10 * 3 * 128) + 3 * (2 * 10 * 128 * 64));
        let z = Tensor::randn([10, 64], (Kind::Float, Device::Cpu)).set_requires_grad(true);
        let a = Tensor::zeros([10, 1], (Kind::Float, Device::Cpu));
        let (_, q) = counted(|| m.q_all(&z, &a, QParams::Detached, false));
        assert_eq!(q, 2 * 2 * 2 * 10 * (65 * 256 + 256 * 256 + 256 * 101), "forward and the input's gradient, two members");
    }
}

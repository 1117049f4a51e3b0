//! Inference without libtorch's per-op cost: the CPU path of the tree search.
//!
//! - [`frozen`]: [`FrozenModel`], a plain-Rust copy of the world model's search heads
//!   (dynamics, reward, policy, Q, termination), made from the libtorch model.
//! - [`kernels`]: fused, vectorised Mish kernels, used by the frozen copy and by the libtorch
//!   layers' forward on the CPU.
//!
//! [`SearchModel`] is the one interface the search actor sees: the libtorch world model (any
//! device) or its frozen CPU copy. The learner owns the copy and drops it whenever the
//! parameters change (an update, a load, [`crate::agent::Learner::model_mut`]), so a search
//! always runs on the current parameters; nothing else has to be told.

pub mod frozen;
pub mod kernels;

pub use frozen::FrozenModel;

use rand::RngCore;
use tch::{Kind, Tensor};

use crate::planner::mcts::{self, SearchConfig, SearchOutput};
use crate::world_model::WorldModel;

/// A model the tree search runs on.
pub trait SearchModel {
    /// One batched search from the root latents `z` `[B, latent]` (see [`mcts::search`]);
    /// `rng`: noise while collecting, `None` in evaluation; `gumbel`: the Gumbel search's root
    /// noise `[B, A]` row-major, used as given instead of drawing it.
    fn search(&self, z: &Tensor, cfg: &SearchConfig, rng: Option<&mut dyn RngCore>, gumbel: Option<&[f64]>) -> SearchOutput;
}

impl SearchModel for WorldModel {
    fn search(&self, z: &Tensor, cfg: &SearchConfig, rng: Option<&mut dyn RngCore>, gumbel: Option<&[f64]>) -> SearchOutput {
        let b = z.size()[0];
        let g = gumbel.map(|g| Tensor::from_slice(g).view([b, -1]));
        tch::no_grad(|| mcts::search(self, z, cfg, rng, g.as_ref()))
    }
}

impl SearchModel for FrozenModel {
    fn search(&self, z: &Tensor, cfg: &SearchConfig, rng: Option<&mut dyn RngCore>, gumbel: Option<&[f64]>) -> SearchOutput {
        let zf = Vec::<f32>::try_from(z.to_kind(Kind::Float).contiguous().view([-1])).expect("float latents");
        mcts::search_frozen(self, &zf, cfg, rng, gumbel)
    }
}

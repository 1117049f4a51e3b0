//! The replay buffer: whole episodes as they are played, sampled as slices of `horizon + 1`
//! consecutive observations that lie within one episode (TD-MPC2's `SliceSampler`).
//!
//! Storage. Each observation is stored once, as f32, row after row in one contiguous ring
//! (`VecDeque<f32>`, a single allocation): `o_0, o_1, ..., o_T` of each episode, episodes back to
//! back. Per transition `t` (`o_t -> o_{t+1}`) there is an action row (`action_dim` floats;
//! discrete agents store one-hot), a reward, and an optional auxiliary row of fixed width
//! `aux_dim` (0 by default; e.g. a tree search's policy over `n_actions`). Whether an episode
//! terminated is kept once per episode: only its last transition can be terminal. So a transition
//! costs `(obs_dim + action_dim + 1 + aux_dim) * 4` bytes, plus one observation row and a few
//! bytes per episode (1M dog-run steps, obs 223 and action 38: about 1.05 GB).
//!
//! Episodes. [`ReplayBuffer::start_episode`] opens an episode with its first observation; then
//! [`ReplayBuffer::push`] adds one transition per step. A push with `terminated = true` closes the
//! episode; opening the next episode while one is open ends that one as truncated (its last
//! transition bootstraps). The open episode is sampleable at once: any slice within its stored
//! part is valid.
//!
//! Capacity is in transitions. Before a push would exceed it, the oldest whole episodes are
//! dropped (FIFO). When a single episode is longer than the capacity (it is then the only one
//! held), its own oldest transitions are dropped instead, so it keeps its newest `capacity`
//! transitions and the observations they need; the transition count never exceeds the capacity.
//!
//! Sampling draws slice starts uniformly over all valid starts of all episodes (a start `s` in an
//! episode of `T` stored transitions is valid when `s + horizon <= T`), with replacement, in
//! O(batch * log(episodes)) through prefix sums of the valid-start counts, kept up to date as
//! episodes grow and are dropped (rebuilt in O(episodes) when the horizon changes).
//!
//! Checkpoints. [`ReplayBuffer::save`] / [`ReplayBuffer::load`] use a compact little-endian
//! binary format (see [`ReplayBuffer::save`]); everything that affects sampling and later pushes
//! round-trips, so a resumed run samples exactly the batches an uninterrupted one would from the
//! same RNG state.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use rand::Rng;

/// The first bytes of a saved buffer.
const MAGIC: &[u8; 8] = b"TOLDRBUF";
/// The version of the saved format.
const VERSION: u32 = 1;
/// Floats converted per chunk when saving or loading.
const CHUNK: usize = 1 << 16;

/// The failures of the replay buffer. Each message names the problem and the fix.
#[derive(Debug, thiserror::Error)]
pub enum BufferError {
    #[error("replay buffer: {0}")]
    Invalid(String),
    #[error("replay buffer {call}: {what} has {got} values, but this buffer stores {expected} ({dim}); pass rows of {expected} floats or make the buffer with that {dim}")]
    Width { call: &'static str, what: &'static str, dim: &'static str, expected: usize, got: usize },
    #[error("replay buffer {call}: {what} is not finite ({value}); the environment or agent produced it, fix it at the source")]
    NonFinite { call: &'static str, what: String, value: f32 },
    #[error("replay buffer push: no episode is open; call start_episode(obs0) first")]
    NoEpisode,
    #[error("replay buffer push: the episode has terminated; call start_episode(obs0) to begin the next one")]
    EpisodeEnded,
    #[error("replay buffer sample: no slice of horizon {horizon} fits, it needs an episode of at least {horizon} transitions and the longest stored has {longest} ({episodes} episodes); collect more steps before sampling or lower the horizon")]
    NoValidSlice { horizon: usize, longest: usize, episodes: usize },
    #[error("replay buffer {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("replay buffer {path}: {msg}")]
    Format { path: PathBuf, msg: String },
}

pub type Result<T, E = BufferError> = std::result::Result<T, E>;

/// A batch of slices, time-major, as flat row-major arrays (B = `batch`, H = `horizon`):
///
/// | field | shape | element `[t, b, k]` at |
/// |---|---|---|
/// | `obs` | `[H+1, B, obs_dim]` | `(t * B + b) * obs_dim + k` |
/// | `action` | `[H, B, action_dim]` | `(t * B + b) * action_dim + k` |
/// | `reward` | `[H, B]` | `t * B + b` |
/// | `terminated` | `[H, B]` | `t * B + b` |
/// | `aux` | `[H, B, aux_dim]` | `(t * B + b) * aux_dim + k` |
///
/// Index `t` of `action`, `reward`, `terminated` and `aux` belongs to the transition
/// `obs[t] -> obs[t + 1]`. `terminated` is 1.0 only on the last transition of an episode that
/// terminated; a truncated end (time limit) is 0.0, so it bootstraps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    pub batch: usize,
    pub horizon: usize,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub aux_dim: usize,
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: Vec<f32>,
    pub terminated: Vec<f32>,
    pub aux: Vec<f32>,
    /// n-step targets (filled only when sampled with [`NStep`]): per transition `t` (0..H) the
    /// discounted reward sum `sum_{k<m} gamma^k r_{t+k}` over the `m = min(n, steps left in the
    /// episode)` steps available, `[H * B]`.
    pub nstep_reward: Vec<f32>,
    /// The observation the n-step target bootstraps from, `obs_{t+m}`, `[H * B * obs_dim]`.
    pub boot_obs: Vec<f32>,
    /// The bootstrap's weight `gamma^m`, or 0.0 when the episode terminated within the m steps, `[H * B]`.
    pub boot_discount: Vec<f32>,
}

/// Asks [`ReplayBuffer::sample_nstep_into`] for n-step TD targets' ingredients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NStep {
    /// n >= 1 (1: the one-step target of TD-MPC2).
    pub steps: usize,
    /// The discount gamma.
    pub discount: f64,
}

impl Batch {
    /// Sizes every field for `batch` slices of `horizon` (the n-step fields only `with_nstep`),
    /// zeroed, reusing the allocations.
    fn reset(&mut self, batch: usize, horizon: usize, obs_dim: usize, action_dim: usize, aux_dim: usize, with_nstep: bool) {
        (self.batch, self.horizon, self.obs_dim, self.action_dim, self.aux_dim) = (batch, horizon, obs_dim, action_dim, aux_dim);
        let (h, d) = (horizon, obs_dim);
        let nh = if with_nstep { h * batch } else { 0 };
        for (v, n) in [
            (&mut self.nstep_reward, nh),
            (&mut self.boot_obs, nh * d),
            (&mut self.boot_discount, nh),
            (&mut self.obs, (h + 1) * batch * d),
            (&mut self.action, h * batch * action_dim),
            (&mut self.reward, h * batch),
            (&mut self.terminated, h * batch),
            (&mut self.aux, h * batch * aux_dim),
        ] {
            v.clear();
            v.resize(n, 0.0);
        }
    }

    /// The observation at slice step `t` (0..=H) of slice `b`.
    pub fn obs_at(&self, t: usize, b: usize) -> &[f32] {
        let i = (t * self.batch + b) * self.obs_dim;
        &self.obs[i..i + self.obs_dim]
    }

    /// The action of transition `t` (0..H) of slice `b`.
    pub fn action_at(&self, t: usize, b: usize) -> &[f32] {
        let i = (t * self.batch + b) * self.action_dim;
        &self.action[i..i + self.action_dim]
    }

    /// The auxiliary row of transition `t` (0..H) of slice `b`.
    pub fn aux_at(&self, t: usize, b: usize) -> &[f32] {
        let i = (t * self.batch + b) * self.aux_dim;
        &self.aux[i..i + self.aux_dim]
    }

    /// The reward of transition `t` (0..H) of slice `b`.
    pub fn reward_at(&self, t: usize, b: usize) -> f32 {
        self.reward[t * self.batch + b]
    }

    /// The terminated flag (0.0 or 1.0) of transition `t` (0..H) of slice `b`.
    pub fn terminated_at(&self, t: usize, b: usize) -> f32 {
        self.terminated[t * self.batch + b]
    }
}

/// One stored episode. Positions are absolute (counted since the buffer was made or loaded), so
/// they stay valid when older data is dropped from the front.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Episode {
    /// Absolute row of its first stored observation.
    obs_row: u64,
    /// Absolute index of its first stored transition.
    trans: u64,
    /// Stored transitions (it has `len + 1` stored observations).
    len: usize,
    /// It ended by termination (its last transition is terminal).
    terminated: bool,
}

/// Prefix sums of valid-start counts for one horizon: `cum[i] - base` is the number of valid
/// starts in episodes `0..=i`. Absolute values, so dropping the front episode is `base = pop`.
#[derive(Clone, Debug)]
struct StartIndex {
    horizon: usize,
    base: u64,
    cum: VecDeque<u64>,
}

fn starts(len: usize, horizon: usize) -> u64 {
    if len >= horizon { (len - horizon + 1) as u64 } else { 0 }
}

/// The replay buffer of whole episodes. See the [module docs](self).
#[derive(Clone)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    action_dim: usize,
    aux_dim: usize,
    obs: VecDeque<f32>,
    action: VecDeque<f32>,
    reward: VecDeque<f32>,
    aux: VecDeque<f32>,
    episodes: VecDeque<Episode>,
    /// The last episode is still being played.
    open: bool,
    /// Transitions stored (sum of the episodes' `len`).
    transitions: usize,
    /// Observation rows dropped from the front so far.
    rows_dropped: u64,
    /// Transitions dropped from the front so far.
    trans_dropped: u64,
    index: Option<StartIndex>,
}

impl std::fmt::Debug for ReplayBuffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplayBuffer")
            .field("capacity", &self.capacity)
            .field("obs_dim", &self.obs_dim)
            .field("action_dim", &self.action_dim)
            .field("aux_dim", &self.aux_dim)
            .field("transitions", &self.transitions)
            .field("episodes", &self.episodes.len())
            .field("open", &self.open)
            .finish()
    }
}

/// Grows a ring for `extra` more floats: doubling while under `soft_max` floats (what the buffer
/// holds when full), never past it unless needed, so a full buffer is not over-allocated.
fn reserve(v: &mut VecDeque<f32>, extra: usize, soft_max: usize) {
    let need = v.len() + extra;
    if need <= v.capacity() {
        return;
    }
    let target = if need <= soft_max { (v.capacity() * 2).clamp(need, soft_max) } else { need + need / 16 };
    v.reserve_exact(target - v.len());
}

/// Copies `dst.len()` floats starting at logical index `start` of a ring.
fn copy_out(src: &VecDeque<f32>, start: usize, dst: &mut [f32]) {
    let (a, b) = src.as_slices();
    let n = dst.len();
    if start + n <= a.len() {
        dst.copy_from_slice(&a[start..start + n]);
    } else if start >= a.len() {
        let s = start - a.len();
        dst.copy_from_slice(&b[s..s + n]);
    } else {
        let k = a.len() - start;
        dst[..k].copy_from_slice(&a[start..]);
        dst[k..].copy_from_slice(&b[..n - k]);
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BufferError + '_ {
    move |source| BufferError::Io { path: path.to_path_buf(), source }
}

fn check_width(call: &'static str, what: &'static str, dim: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got { Ok(()) } else { Err(BufferError::Width { call, what, dim, expected, got }) }
}

fn check_finite(call: &'static str, what: &str, xs: &[f32]) -> Result<()> {
    match xs.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(BufferError::NonFinite { call, what: format!("{what}[{i}]"), value: xs[i] }),
    }
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` transitions with no auxiliary data.
    pub fn new(obs_dim: usize, action_dim: usize, capacity: usize) -> Result<Self> {
        Self::with_aux(obs_dim, action_dim, 0, capacity)
    }

    /// An empty buffer of `capacity` transitions that stores an auxiliary row of `aux_dim` floats
    /// per transition (given with [`push_with_aux`](Self::push_with_aux)).
    pub fn with_aux(obs_dim: usize, action_dim: usize, aux_dim: usize, capacity: usize) -> Result<Self> {
        if capacity == 0 {
            return Err(BufferError::Invalid("the capacity is 0 transitions; give at least 1 (buffer_size)".into()));
        }
        if obs_dim == 0 || action_dim == 0 {
            return Err(BufferError::Invalid(format!(
                "obs_dim {obs_dim} and action_dim {action_dim} must both be at least 1"
            )));
        }
        Ok(ReplayBuffer {
            capacity,
            obs_dim,
            action_dim,
            aux_dim,
            obs: VecDeque::new(),
            action: VecDeque::new(),
            reward: VecDeque::new(),
            aux: VecDeque::new(),
            episodes: VecDeque::new(),
            open: false,
            transitions: 0,
            rows_dropped: 0,
            trans_dropped: 0,
            index: None,
        })
    }

    /// Capacity in transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    pub fn aux_dim(&self) -> usize {
        self.aux_dim
    }

    /// Transitions stored, the open episode's included.
    pub fn len(&self) -> usize {
        self.transitions
    }

    /// No transition is stored.
    pub fn is_empty(&self) -> bool {
        self.transitions == 0
    }

    /// Episodes stored, the open one included (also when it has no transition yet).
    pub fn num_episodes(&self) -> usize {
        self.episodes.len()
    }

    /// An episode is open: [`push`](Self::push) adds to it.
    pub fn is_open(&self) -> bool {
        self.open
    }

    /// The stored transitions of each episode, oldest first.
    pub fn episode_lengths(&self) -> impl Iterator<Item = usize> + '_ {
        self.episodes.iter().map(|e| e.len)
    }

    /// The most transitions stored of any episode (0 when empty).
    pub fn longest_episode(&self) -> usize {
        self.episodes.iter().map(|e| e.len).max().unwrap_or(0)
    }

    /// Bytes of the stored data: every float (observations, actions, rewards, aux) and the
    /// per-episode records. Allocation slack of the growing arrays comes on top (at most 2x while
    /// filling; none once full). See [`estimate_bytes`](Self::estimate_bytes).
    pub fn memory_bytes(&self) -> usize {
        (self.obs.len() + self.action.len() + self.reward.len() + self.aux.len()) * size_of::<f32>()
            + self.episodes.len() * size_of::<Episode>()
    }

    /// What [`memory_bytes`](Self::memory_bytes) is for `transitions` transitions in `episodes`
    /// episodes: `(obs_dim + action_dim + 1 + aux_dim) * 4` bytes per transition, plus one
    /// observation row and one episode record per episode.
    pub fn estimate_bytes(transitions: usize, episodes: usize, obs_dim: usize, action_dim: usize, aux_dim: usize) -> usize {
        transitions * (obs_dim + action_dim + 1 + aux_dim) * size_of::<f32>()
            + episodes * (obs_dim * size_of::<f32>() + size_of::<Episode>())
    }

    /// Opens an episode with its first observation. An open episode ends as truncated (its last
    /// transition is not terminal); an open episode without any transition is replaced.
    pub fn start_episode(&mut self, obs0: &[f32]) -> Result<()> {
        check_width("start_episode", "obs0", "obs_dim", self.obs_dim, obs0.len())?;
        check_finite("start_episode", "obs0", obs0)?;
        if self.open && self.episodes.back().is_some_and(|e| e.len == 0) {
            // An empty episode is not kept: overwrite its first observation.
            let n = self.obs.len() - self.obs_dim;
            self.obs.truncate(n);
            self.obs.extend(obs0.iter().copied());
            return Ok(());
        }
        let soft = (self.capacity + self.capacity / 64 + self.episodes.len() + 2) * self.obs_dim;
        reserve(&mut self.obs, self.obs_dim, soft);
        let ep = Episode {
            obs_row: self.rows_dropped + (self.obs.len() / self.obs_dim) as u64,
            trans: self.trans_dropped + self.transitions as u64,
            len: 0,
            terminated: false,
        };
        self.obs.extend(obs0.iter().copied());
        self.episodes.push_back(ep);
        self.open = true;
        if let Some(ix) = &mut self.index {
            let last = ix.cum.back().copied().unwrap_or(ix.base);
            ix.cum.push_back(last + starts(0, ix.horizon));
        }
        Ok(())
    }

    /// Adds one transition to the open episode: the action taken, the reward received, the next
    /// observation, and whether the episode terminated (which closes it). A time-limit end is not
    /// a termination: push it with `terminated = false` and start the next episode.
    /// For a buffer with `aux_dim > 0`, use [`push_with_aux`](Self::push_with_aux).
    pub fn push(&mut self, action: &[f32], reward: f32, next_obs: &[f32], terminated: bool) -> Result<()> {
        if self.aux_dim > 0 {
            return Err(BufferError::Invalid(format!(
                "push: this buffer stores an auxiliary row of {} floats per transition; use push_with_aux",
                self.aux_dim
            )));
        }
        self.push_with_aux(action, reward, next_obs, terminated, &[])
    }

    /// [`push`](Self::push) with the transition's auxiliary row of `aux_dim` floats.
    pub fn push_with_aux(&mut self, action: &[f32], reward: f32, next_obs: &[f32], terminated: bool, aux: &[f32]) -> Result<()> {
        const CALL: &str = "push";
        if !self.open {
            return Err(if self.episodes.is_empty() { BufferError::NoEpisode } else { BufferError::EpisodeEnded });
        }
        check_width(CALL, "action", "action_dim", self.action_dim, action.len())?;
        check_width(CALL, "next_obs", "obs_dim", self.obs_dim, next_obs.len())?;
        check_width(CALL, "aux", "aux_dim", self.aux_dim, aux.len())?;
        check_finite(CALL, "action", action)?;
        check_finite(CALL, "reward", &[reward])?;
        check_finite(CALL, "next_obs", next_obs)?;
        check_finite(CALL, "aux", aux)?;

        self.make_room();
        let soft = (self.capacity + self.capacity / 64 + self.episodes.len() + 2) * self.obs_dim;
        reserve(&mut self.obs, self.obs_dim, soft);
        reserve(&mut self.action, self.action_dim, self.capacity * self.action_dim);
        reserve(&mut self.reward, 1, self.capacity);
        if self.aux_dim > 0 {
            reserve(&mut self.aux, self.aux_dim, self.capacity * self.aux_dim);
        }
        self.obs.extend(next_obs.iter().copied());
        self.action.extend(action.iter().copied());
        self.reward.push_back(reward);
        self.aux.extend(aux.iter().copied());
        self.transitions += 1;

        let ep = self.episodes.back_mut().expect("an open episode");
        ep.len += 1;
        ep.terminated = terminated;
        let len = ep.len;
        if terminated {
            self.open = false;
        }
        if let Some(ix) = &mut self.index
            && len >= ix.horizon
        {
            *ix.cum.back_mut().expect("one entry per episode") += 1;
        }
        Ok(())
    }

    /// Drops the oldest data until one more transition fits: whole episodes while more than one
    /// is held, else the oldest transitions of the only (open) episode.
    fn make_room(&mut self) {
        while self.transitions + 1 > self.capacity {
            if self.episodes.len() > 1 {
                let ep = self.episodes.pop_front().expect("more than one episode");
                self.drop_front(ep.len + 1, ep.len);
                if let Some(ix) = &mut self.index {
                    ix.base = ix.cum.pop_front().expect("one entry per episode");
                }
            } else {
                let k = self.transitions + 1 - self.capacity;
                let ep = self.episodes.front_mut().expect("a stored transition lies in an episode");
                ep.len -= k;
                ep.obs_row += k as u64;
                ep.trans += k as u64;
                self.drop_front(k, k);
                self.index = None;
            }
        }
    }

    fn drop_front(&mut self, rows: usize, trans: usize) {
        self.obs.drain(..rows * self.obs_dim);
        self.action.drain(..trans * self.action_dim);
        self.reward.drain(..trans);
        self.aux.drain(..trans * self.aux_dim);
        self.transitions -= trans;
        self.rows_dropped += rows as u64;
        self.trans_dropped += trans as u64;
    }

    /// The valid-start prefix sums for `horizon`, rebuilt if they were for another.
    fn index_for(&mut self, horizon: usize) -> &StartIndex {
        if self.index.as_ref().is_none_or(|ix| ix.horizon != horizon) {
            let mut cum = VecDeque::with_capacity(self.episodes.len());
            let mut total = 0u64;
            for e in &self.episodes {
                total += starts(e.len, horizon);
                cum.push_back(total);
            }
            self.index = Some(StartIndex { horizon, base: 0, cum });
        }
        self.index.as_ref().expect("just built")
    }

    /// Valid slice starts for `horizon` over all stored episodes.
    pub fn num_slices(&mut self, horizon: usize) -> u64 {
        let ix = self.index_for(horizon);
        ix.cum.back().map_or(0, |c| c - ix.base)
    }

    /// Draws `batch` slices of `horizon` transitions (`horizon + 1` observations), each within one
    /// episode, uniformly over all valid starts, with replacement. See [`Batch`] for the layout.
    pub fn sample<R: Rng + ?Sized>(&mut self, batch: usize, horizon: usize, rng: &mut R) -> Result<Batch> {
        let mut out = Batch::default();
        self.sample_into(batch, horizon, rng, &mut out)?;
        Ok(out)
    }

    /// [`sample`](Self::sample) into an existing batch, reusing its allocations. Draws exactly
    /// `batch` numbers from `rng` (one `random_range(0..num_slices)` per slice, in order).
    pub fn sample_into<R: Rng + ?Sized>(&mut self, batch: usize, horizon: usize, rng: &mut R, out: &mut Batch) -> Result<()> {
        self.sample_nstep_into(batch, horizon, None, rng, out)
    }

    /// [`sample_into`](Self::sample_into) that also fills the batch's n-step target fields
    /// when `nstep` is given. The n steps may run past the slice (never past its episode): an
    /// episode that terminated within them contributes its rewards up to the end and no
    /// bootstrap; one truncated (or still being played) bootstraps from its last stored
    /// observation. Draws the same numbers from `rng` as `sample_into`.
    pub fn sample_nstep_into<R: Rng + ?Sized>(&mut self, batch: usize, horizon: usize, nstep: Option<NStep>, rng: &mut R, out: &mut Batch) -> Result<()> {
        if let Some(n) = nstep
            && n.steps == 0
        {
            return Err(BufferError::Invalid("sample: n-step targets need n >= 1".into()));
        }
        if horizon == 0 {
            return Err(BufferError::Invalid("sample: horizon 0; a slice needs at least 1 transition".into()));
        }
        let total = self.num_slices(horizon);
        if total == 0 {
            return Err(BufferError::NoValidSlice { horizon, longest: self.longest_episode(), episodes: self.episodes.len() });
        }
        out.reset(batch, horizon, self.obs_dim, self.action_dim, self.aux_dim, nstep.is_some());
        for b in 0..batch {
            let u = rng.random_range(0..total);
            self.copy_slice(u, b, nstep, out);
        }
        Ok(())
    }

    /// Copies slice number `u` (of [`num_slices`](Self::num_slices), counted over the
    /// episodes in order) into column `b` of `out`.
    fn copy_slice(&self, u: u64, b: usize, nstep: Option<NStep>, out: &mut Batch) {
        let (d, a, w) = (self.obs_dim, self.action_dim, self.aux_dim);
        let (h, bsz) = (out.horizon, out.batch);
        let ix = self.index.as_ref().expect("built by num_slices");
        // The first episode whose cumulative count exceeds u holds start u.
        let i = ix.cum.partition_point(|&c| c - ix.base <= u);
        let before = if i == 0 { ix.base } else { ix.cum[i - 1] };
        let s = (u + ix.base - before) as usize;
        let ep = &self.episodes[i];
        debug_assert!(s + h <= ep.len);
        let row = (ep.obs_row - self.rows_dropped) as usize + s;
        let tr = (ep.trans - self.trans_dropped) as usize + s;
        for t in 0..=h {
            let o = (t * bsz + b) * d;
            copy_out(&self.obs, (row + t) * d, &mut out.obs[o..o + d]);
        }
        for t in 0..h {
            let j = t * bsz + b;
            copy_out(&self.action, (tr + t) * a, &mut out.action[j * a..(j + 1) * a]);
            copy_out(&self.aux, (tr + t) * w, &mut out.aux[j * w..(j + 1) * w]);
            out.reward[j] = self.reward[tr + t];
            out.terminated[j] = if ep.terminated && s + t + 1 == ep.len { 1.0 } else { 0.0 };
            if let Some(NStep { steps, discount }) = nstep {
                let p = s + t;
                let m = steps.min(ep.len - p);
                let (mut g, mut w) = (0.0f64, 1.0f64);
                for k in 0..m {
                    g += w * self.reward[tr + t + k] as f64;
                    w *= discount;
                }
                out.nstep_reward[j] = g as f32;
                out.boot_discount[j] = if ep.terminated && p + m == ep.len { 0.0 } else { w as f32 };
                copy_out(&self.obs, (row + t + m) * d, &mut out.boot_obs[j * d..(j + 1) * d]);
            }
        }
    }

    /// Writes the buffer to `path`, through a temporary file `path.tmp` that is synced and then
    /// renamed over `path`, so a crash leaves either the old file or the new one.
    ///
    /// Format (all little-endian): the magic `TOLDRBUF`, version u32 (1), then u64s `capacity`,
    /// `obs_dim`, `action_dim`, `aux_dim`, `episodes`, `open` (0/1); per episode a u64 of stored
    /// transitions and a u8 terminated flag; then the f32 arrays observations
    /// (`(transitions + episodes) * obs_dim`), actions (`transitions * action_dim`), rewards
    /// (`transitions`) and aux (`transitions * aux_dim`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let file = File::create(&tmp).map_err(io_err(&tmp))?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        self.write_to(&mut w).map_err(io_err(&tmp))?;
        let file = w.into_inner().map_err(|e| io_err(&tmp)(e.into_error()))?;
        file.sync_all().map_err(io_err(&tmp))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(io_err(path))?;
        Ok(())
    }

    fn write_to(&self, w: &mut impl Write) -> std::io::Result<()> {
        w.write_all(MAGIC)?;
        w.write_all(&VERSION.to_le_bytes())?;
        let header = [self.capacity, self.obs_dim, self.action_dim, self.aux_dim, self.episodes.len(), self.open as usize];
        for x in header {
            w.write_all(&(x as u64).to_le_bytes())?;
        }
        for e in &self.episodes {
            w.write_all(&(e.len as u64).to_le_bytes())?;
            w.write_all(&[e.terminated as u8])?;
        }
        let mut bytes = Vec::with_capacity(CHUNK * 4);
        for v in [&self.obs, &self.action, &self.reward, &self.aux] {
            let (a, b) = v.as_slices();
            for part in [a, b] {
                for chunk in part.chunks(CHUNK) {
                    bytes.clear();
                    bytes.extend(chunk.iter().flat_map(|x| x.to_le_bytes()));
                    w.write_all(&bytes)?;
                }
            }
        }
        w.flush()
    }

    /// Reads a buffer written by [`save`](Self::save).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let io = |source| BufferError::Io { path: path.to_path_buf(), source };
        let bad = |msg: String| BufferError::Format { path: path.to_path_buf(), msg };
        let file = File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let mut r = BufReader::with_capacity(1 << 20, file);
        let truncated = |e: std::io::Error| {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                bad("the file is truncated; it was not completely written (use an older checkpoint)".into())
            } else {
                io(e)
            }
        };

        let mut magic = [0u8; 8];
        r.read_exact(&mut magic).map_err(truncated)?;
        if &magic != MAGIC {
            return Err(bad("not a told replay buffer (wrong magic bytes)".into()));
        }
        let mut b4 = [0u8; 4];
        r.read_exact(&mut b4).map_err(truncated)?;
        let version = u32::from_le_bytes(b4);
        if version != VERSION {
            return Err(bad(format!("format version {version}, but this build reads version {VERSION}; load it with the build that wrote it")));
        }
        let read_u64 = |r: &mut BufReader<File>| -> Result<u64> {
            let mut b8 = [0u8; 8];
            r.read_exact(&mut b8).map_err(truncated)?;
            Ok(u64::from_le_bytes(b8))
        };
        let mut h = [0u64; 6];
        for x in &mut h {
            *x = read_u64(&mut r)?;
        }
        let [capacity, obs_dim, action_dim, aux_dim, n_eps, open] = h.map(|x| x as usize);
        if capacity == 0 || obs_dim == 0 || action_dim == 0 || open > 1 || (open == 1 && n_eps == 0) {
            return Err(bad(format!(
                "corrupt header (capacity {capacity}, obs_dim {obs_dim}, action_dim {action_dim}, episodes {n_eps}, open {open})"
            )));
        }
        let header_bytes = 12 + 6 * 8 + 9 * n_eps as u64;
        if header_bytes > file_len {
            return Err(bad(format!("the header names {n_eps} episodes, more than the file holds; the file is truncated or corrupt")));
        }
        let mut episodes = VecDeque::with_capacity(n_eps);
        let mut transitions = 0usize;
        for i in 0..n_eps {
            let len = read_u64(&mut r)? as usize;
            let mut flag = [0u8; 1];
            r.read_exact(&mut flag).map_err(truncated)?;
            if flag[0] > 1 {
                return Err(bad(format!("corrupt record of episode {i}")));
            }
            episodes.push_back(Episode { obs_row: (transitions + i) as u64, trans: transitions as u64, len, terminated: flag[0] == 1 });
            transitions += len;
        }
        if transitions > capacity {
            return Err(bad(format!("{transitions} transitions stored, more than the capacity {capacity}; the file is corrupt")));
        }
        let counts = [(transitions + n_eps) * obs_dim, transitions * action_dim, transitions, transitions * aux_dim];
        let expected = header_bytes + 4 * counts.iter().sum::<usize>() as u64;
        if expected != file_len {
            return Err(bad(format!("the file has {file_len} bytes but its header implies {expected}; it is truncated or corrupt")));
        }
        let mut arrays = counts.map(|n| {
            let mut v = VecDeque::new();
            v.reserve_exact(n);
            v
        });
        let mut bytes = vec![0u8; CHUNK * 4];
        for (v, n) in arrays.iter_mut().zip(counts) {
            let mut left = n;
            while left > 0 {
                let k = left.min(CHUNK);
                r.read_exact(&mut bytes[..k * 4]).map_err(truncated)?;
                v.extend(bytes[..k * 4].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])));
                left -= k;
            }
        }
        let [obs, action, reward, aux] = arrays;
        Ok(ReplayBuffer {
            capacity,
            obs_dim,
            action_dim,
            aux_dim,
            obs,
            action,
            reward,
            aux,
            episodes,
            open: open == 1,
            transitions,
            rows_dropped: 0,
            trans_dropped: 0,
            index: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    // Observations encode (episode id, t, 0.5); the action of transition t of episode e is
    // (e, t), its reward e * 1000 + t, its aux (e, t, -1).
    fn obs(e: usize, t: usize) -> [f32; 3] {
        [e as f32, t as f32, 0.5]
    }

    /// Plays episode `e` of `len` transitions, terminated or truncated at the end.
    fn play(buf: &mut ReplayBuffer, e: usize, len: usize, terminated: bool) {
        buf.start_episode(&obs(e, 0)).unwrap();
        for t in 0..len {
            let act = [e as f32, t as f32];
            let r = (e * 1000 + t) as f32;
            let term = terminated && t + 1 == len;
            if buf.aux_dim() > 0 {
                buf.push_with_aux(&act, r, &obs(e, t + 1), term, &[e as f32, t as f32, -1.0]).unwrap();
            } else {
                buf.push(&act, r, &obs(e, t + 1), term).unwrap();
            }
        }
    }

    /// Checks every slice of a batch is consecutive within one episode and aligned; returns the
    /// (episode, start) of each slice.
    fn check_batch(batch: &Batch, terminated_eps: &dyn Fn(usize) -> Option<usize>) -> Vec<(usize, usize)> {
        let h = batch.horizon;
        (0..batch.batch)
            .map(|b| {
                let o0 = batch.obs_at(0, b);
                let (e, s) = (o0[0] as usize, o0[1] as usize);
                for t in 0..=h {
                    assert_eq!(batch.obs_at(t, b), obs(e, s + t), "slice {b} step {t}: not consecutive in episode {e}");
                }
                for t in 0..h {
                    assert_eq!(batch.action_at(t, b), [e as f32, (s + t) as f32], "action misaligned");
                    assert_eq!(batch.reward_at(t, b), (e * 1000 + s + t) as f32, "reward misaligned");
                    if batch.aux_dim > 0 {
                        assert_eq!(batch.aux_at(t, b), [e as f32, (s + t) as f32, -1.0], "aux misaligned");
                    }
                    // terminated_eps(e) is Some(len) when episode e terminated after len transitions.
                    let want = terminated_eps(e).is_some_and(|len| s + t + 1 == len);
                    assert_eq!(batch.terminated_at(t, b), if want { 1.0 } else { 0.0 }, "terminated flag of ep {e} t {}", s + t);
                }
                (e, s)
            })
            .collect()
    }

    #[test]
    fn nstep_targets_stop_at_termination_and_bootstrap_after_truncation() {
        let gamma = 0.9f64;
        let mut buf = ReplayBuffer::new(3, 2, 10_000).unwrap();
        // Episode 1 terminates after 6 transitions, episode 2 is truncated after 7, episode 3
        // is still being played (4 transitions so far).
        let lens = [(1usize, 6usize, Some(true)), (2, 7, Some(false)), (3, 4, None)];
        for &(e, len, kind) in &lens {
            play(&mut buf, e, len, kind == Some(true));
        }
        let (h, n) = (2usize, 4usize);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut batch = Batch::default();
        buf.sample_nstep_into(256, h, Some(NStep { steps: n, discount: gamma }), &mut rng, &mut batch).unwrap();
        let mut seen_terminal_cut = false;
        let mut seen_truncated_cut = false;
        for b in 0..batch.batch {
            let o = batch.obs_at(0, b);
            let (e, s) = (o[0] as usize, o[1] as usize);
            let &(_, len, kind) = lens.iter().find(|l| l.0 == e).unwrap();
            for t in 0..h {
                let p = s + t;
                // Expected, step by step: rewards e*1000+k for k = p.., at most n of them and
                // none past the episode's end.
                let m = n.min(len - p);
                let g: f64 = (0..m).map(|k| gamma.powi(k as i32) * (e * 1000 + p + k) as f64).sum();
                let terminal = kind == Some(true) && p + m == len;
                let j = t * batch.batch + b;
                assert!((batch.nstep_reward[j] as f64 - g).abs() <= 1e-3 * g.abs().max(1.0), "ep {e} p {p}: G {} vs {g}", batch.nstep_reward[j]);
                let w = if terminal { 0.0 } else { gamma.powi(m as i32) };
                assert!((batch.boot_discount[j] as f64 - w).abs() < 1e-6, "ep {e} p {p}: weight {} vs {w}", batch.boot_discount[j]);
                assert_eq!(&batch.boot_obs[j * 3..(j + 1) * 3], obs(e, p + m), "ep {e} p {p}: bootstrap observation");
                seen_terminal_cut |= terminal && m < n;
                seen_truncated_cut |= !terminal && m < n;
            }
        }
        assert!(seen_terminal_cut && seen_truncated_cut, "the sample should cover both kinds of episode end");
        // n = 1 is the one-step target: reward, and gamma unless the transition terminated.
        let mut one = Batch::default();
        buf.sample_nstep_into(64, h, Some(NStep { steps: 1, discount: gamma }), &mut rng, &mut one).unwrap();
        for j in 0..h * one.batch {
            assert_eq!(one.nstep_reward[j], one.reward[j]);
            assert!((one.boot_discount[j] as f64 - gamma * (1.0 - one.terminated[j] as f64)).abs() < 1e-6);
        }
        let t1 = &one.obs[one.batch * 3..];
        assert_eq!(&one.boot_obs[..], &t1[..h * one.batch * 3], "n = 1 bootstraps from the next observation");
        // Without NStep the fields stay empty; n = 0 is refused.
        let mut plain = Batch::default();
        buf.sample_into(8, h, &mut rng, &mut plain).unwrap();
        assert!(plain.nstep_reward.is_empty() && plain.boot_obs.is_empty());
        assert!(buf.sample_nstep_into(8, h, Some(NStep { steps: 0, discount: gamma }), &mut rng, &mut plain).is_err());
    }

    #[test]
    fn slices_stay_within_episodes_and_are_aligned() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut buf = ReplayBuffer::with_aux(3, 2, 3, 100_000).unwrap();
        let mut lens = Vec::new();
        for e in 0..300 {
            let len = rng.random_range(1..40);
            let term = rng.random_bool(0.5);
            play(&mut buf, e, len, term);
            lens.push((len, term));
        }
        let info = |e: usize| if lens[e].1 { Some(lens[e].0) } else { None };
        for horizon in [1, 3, 5, 16] {
            let mut seen_terminal = 0;
            for _ in 0..20 {
                let batch = buf.sample(256, horizon, &mut rng).unwrap();
                assert_eq!(batch.obs.len(), (horizon + 1) * 256 * 3);
                assert_eq!(batch.action.len(), horizon * 256 * 2);
                assert_eq!(batch.aux.len(), horizon * 256 * 3);
                assert_eq!(batch.reward.len(), horizon * 256);
                for (e, s) in check_batch(&batch, &info) {
                    assert!(s + horizon <= lens[e].0, "start {s} of ep {e} (len {}) is invalid", lens[e].0);
                }
                seen_terminal += batch.terminated.iter().filter(|&&x| x == 1.0).count();
            }
            assert!(seen_terminal > 0, "no terminal transition was ever sampled");
        }
    }

    #[test]
    fn terminated_only_on_last_transition_of_terminated_episodes() {
        let mut buf = ReplayBuffer::new(3, 2, 1000).unwrap();
        // Even episodes terminate, odd ones are truncated, all 4 transitions long.
        for e in 0..10 {
            play(&mut buf, e, 4, e.is_multiple_of(2));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let batch = buf.sample(2000, 2, &mut rng).unwrap();
        let (mut term_hits, mut trunc_ends) = (0, 0);
        for b in 0..batch.batch {
            let e = batch.obs_at(0, b)[0] as usize;
            for t in 0..2 {
                let end = batch.obs_at(t + 1, b)[1] as usize == 4;
                let flag = batch.terminated_at(t, b);
                if e.is_multiple_of(2) && end {
                    assert_eq!(flag, 1.0, "the final transition of terminated episode {e} is not terminal");
                    term_hits += 1;
                } else {
                    assert_eq!(flag, 0.0, "episode {e}: a non-final or truncated transition is terminal");
                    trunc_ends += end as usize;
                }
            }
        }
        assert!(term_hits > 100 && trunc_ends > 100, "{term_hits} {trunc_ends}");
        // A terminated episode is closed; a truncated one ends by starting the next.
        assert!(buf.is_open(), "the last, truncated, episode is still open");
        play(&mut buf, 10, 4, true);
        assert!(!buf.is_open());
        assert!(matches!(buf.push(&[0.0, 0.0], 0.0, &obs(0, 0), false), Err(BufferError::EpisodeEnded)));
    }

    #[test]
    fn uniform_over_valid_starts() {
        let mut buf = ReplayBuffer::new(3, 2, 1000).unwrap();
        let lens = [2, 5, 1, 3, 7, 0, 4];
        for (e, &len) in lens.iter().enumerate() {
            play(&mut buf, e, len, false);
        }
        let horizon = 2;
        // Valid starts per episode: 1, 4, 0, 2, 6, (empty ep replaced), 3 -> 16.
        let cells: Vec<(usize, usize)> =
            lens.iter().enumerate().flat_map(|(e, &l)| (0..(l + 1).saturating_sub(horizon)).map(move |s| (e, s))).collect();
        assert_eq!(cells.len(), 16);
        assert_eq!(buf.num_slices(horizon), 16);
        let mut counts = vec![0usize; cells.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 160_000;
        for _ in 0..n / 1000 {
            let batch = buf.sample(1000, horizon, &mut rng).unwrap();
            for (e, s) in check_batch(&batch, &|_| None) {
                counts[cells.iter().position(|&c| c == (e, s)).expect("a valid start")] += 1;
            }
        }
        let expected = n as f64 / cells.len() as f64;
        let chi2: f64 = counts.iter().map(|&c| (c as f64 - expected).powi(2) / expected).sum();
        // 15 degrees of freedom: P(chi2 > 40) < 0.001. Uniform over episodes would give ~10^4.
        assert!(chi2 < 40.0, "chi-square {chi2} over counts {counts:?}");
    }

    #[test]
    fn fifo_eviction_keeps_newest_episodes_under_capacity() {
        let cap = 100;
        let mut buf = ReplayBuffer::new(3, 2, cap).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut lens = Vec::new();
        for e in 0..200 {
            let len = rng.random_range(1..30);
            play(&mut buf, e, len, e.is_multiple_of(3));
            lens.push(len);
            assert!(buf.len() <= cap, "{} transitions over the capacity {cap}", buf.len());
            // The stored episodes are the newest ones, whole, in order.
            let stored: Vec<usize> = buf.episode_lengths().collect();
            let k = stored.len();
            assert_eq!(stored, lens[lens.len() - k..], "not the newest whole episodes");
            assert_eq!(buf.len(), stored.iter().sum::<usize>());
            // One more older episode would not have fit.
            if k < lens.len() {
                assert!(buf.len() + lens[lens.len() - k - 1] >= cap, "evicted more than needed");
            }
        }
        // The oldest stored episode is the right one, and samples come only from stored episodes.
        let first = 200 - buf.num_episodes();
        let batch = buf.sample(500, 1, &mut rng).unwrap();
        let info = |e: usize| if e.is_multiple_of(3) { Some(lens[e]) } else { None };
        for (e, _) in check_batch(&batch, &info) {
            assert!(e >= first, "sampled evicted episode {e} (oldest stored {first})");
        }
        assert_eq!(buf.memory_bytes(), ReplayBuffer::estimate_bytes(buf.len(), buf.num_episodes(), 3, 2, 0));
    }

    #[test]
    fn episode_longer_than_capacity_keeps_its_newest_transitions() {
        let mut buf = ReplayBuffer::new(3, 2, 10).unwrap();
        play(&mut buf, 0, 5, false);
        play(&mut buf, 1, 25, false);
        assert_eq!(buf.len(), 10);
        assert_eq!(buf.num_episodes(), 1);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let batch = buf.sample(200, 3, &mut rng).unwrap();
        for (e, s) in check_batch(&batch, &|_| None) {
            assert_eq!(e, 1);
            assert!((15..=22).contains(&s), "start {s} outside the newest 10 transitions");
        }
        assert_eq!(buf.num_slices(3), 8);
        // The next episode evicts it whole once it needs the room.
        play(&mut buf, 2, 3, true);
        assert_eq!(buf.episode_lengths().collect::<Vec<_>>(), [3usize]);
    }

    #[test]
    fn in_progress_episode_is_sampled() {
        let mut buf = ReplayBuffer::new(3, 2, 1000).unwrap();
        buf.start_episode(&obs(0, 0)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        assert!(matches!(buf.sample(4, 3, &mut rng), Err(BufferError::NoValidSlice { horizon: 3, longest: 0, .. })));
        for t in 0..3 {
            buf.push(&[0.0, t as f32], t as f32, &obs(0, t + 1), false).unwrap();
        }
        assert!(buf.is_open());
        let batch = buf.sample(8, 3, &mut rng).unwrap();
        assert_eq!(check_batch(&batch, &|_| None), vec![(0usize, 0usize); 8]);
        // It keeps being sampled as it grows, also after sampling built the index.
        for t in 3..10 {
            buf.push(&[0.0, t as f32], t as f32, &obs(0, t + 1), false).unwrap();
        }
        let firsts: Vec<usize> =
            check_batch(&buf.sample(500, 3, &mut rng).unwrap(), &|_| None).into_iter().map(|(_, s)| s).collect();
        assert_eq!(*firsts.iter().max().unwrap(), 7, "the newest slice (start 7 of 10) was never drawn");
        // A finished episode plus an open one: both are sampled.
        play(&mut buf, 1, 4, true);
        buf.start_episode(&obs(2, 0)).unwrap();
        for t in 0..2 {
            buf.push(&[2.0, t as f32], (2000 + t) as f32, &obs(2, t + 1), false).unwrap();
        }
        let info = |e: usize| if e == 1 { Some(4) } else { None };
        let eps: Vec<usize> = check_batch(&buf.sample(2000, 1, &mut rng).unwrap(), &info).into_iter().map(|(e, _)| e).collect();
        assert!(eps.contains(&2) && eps.contains(&1) && eps.contains(&0));
    }

    #[test]
    fn no_valid_slice_is_an_error_naming_horizon_and_longest() {
        let mut buf = ReplayBuffer::new(3, 2, 100).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        play(&mut buf, 0, 2, true);
        play(&mut buf, 1, 1, false);
        let err = buf.sample(16, 3, &mut rng).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("horizon 3") && msg.contains("has 2"), "{msg}");
        assert!(buf.sample(16, 2, &mut rng).is_ok());
        assert!(buf.sample(16, 0, &mut rng).is_err());
    }

    #[test]
    fn wrong_widths_and_order_are_errors() {
        let mut buf = ReplayBuffer::new(3, 2, 100).unwrap();
        assert!(matches!(buf.push(&[0.0, 0.0], 0.0, &obs(0, 1), false), Err(BufferError::NoEpisode)));
        assert!(matches!(buf.start_episode(&[0.0; 4]), Err(BufferError::Width { expected: 3, got: 4, .. })));
        buf.start_episode(&obs(0, 0)).unwrap();
        let e = buf.push(&[0.0; 3], 0.0, &obs(0, 1), false).unwrap_err();
        assert!(e.to_string().contains("action has 3 values"), "{e}");
        assert!(matches!(buf.push(&[0.0; 2], 0.0, &[0.0; 2], false), Err(BufferError::Width { what: "next_obs", .. })));
        assert!(matches!(buf.push(&[0.0; 2], f32::NAN, &obs(0, 1), false), Err(BufferError::NonFinite { .. })));
        assert!(buf.push_with_aux(&[0.0; 2], 0.0, &obs(0, 1), false, &[1.0]).is_err());
        assert_eq!(buf.len(), 0, "a rejected push stored something");
        let mut aux = ReplayBuffer::with_aux(3, 2, 2, 100).unwrap();
        aux.start_episode(&obs(0, 0)).unwrap();
        assert!(aux.push(&[0.0; 2], 0.0, &obs(0, 1), false).is_err());
        assert!(ReplayBuffer::new(3, 2, 0).is_err());
    }

    fn same_contents(a: &ReplayBuffer, b: &ReplayBuffer) {
        assert_eq!((a.capacity, a.obs_dim, a.action_dim, a.aux_dim), (b.capacity, b.obs_dim, b.action_dim, b.aux_dim));
        assert_eq!((a.transitions, a.open), (b.transitions, b.open));
        let eps = |x: &ReplayBuffer| x.episodes.iter().map(|e| (e.len, e.terminated)).collect::<Vec<_>>();
        assert_eq!(eps(a), eps(b));
        assert!(a.obs == b.obs && a.action == b.action && a.reward == b.reward && a.aux == b.aux);
    }

    #[test]
    fn save_load_round_trip_samples_the_same() {
        let dir = std::env::temp_dir().join(format!("told-buffer-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("replay.bin");
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        // Small capacity so the ring has wrapped and episodes were evicted; end mid-episode.
        let mut buf = ReplayBuffer::with_aux(3, 2, 3, 150).unwrap();
        for e in 0..40 {
            play(&mut buf, e, rng.random_range(1..20), e.is_multiple_of(2));
        }
        buf.start_episode(&obs(40, 0)).unwrap();
        for t in 0..5 {
            buf.push_with_aux(&[40.0, t as f32], (40_000 + t) as f32, &obs(40, t + 1), false, &[40.0, t as f32, -1.0]).unwrap();
        }
        let _ = buf.sample(3, 3, &mut rng).unwrap();
        buf.save(&path).unwrap();
        assert!(!dir.join("replay.bin.tmp").exists(), "the temporary file was left behind");
        let mut loaded = ReplayBuffer::load(&path).unwrap();
        same_contents(&buf, &loaded);
        assert_eq!(loaded.memory_bytes(), buf.memory_bytes());

        let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(9), ChaCha8Rng::seed_from_u64(9));
        for h in [3, 1, 3] {
            assert_eq!(buf.sample(64, h, &mut r1).unwrap(), loaded.sample(64, h, &mut r2).unwrap());
        }
        // Continuing both (the open episode, then evictions) stays identical.
        for b in [&mut buf, &mut loaded] {
            for t in 5..8 {
                b.push_with_aux(&[40.0, t as f32], (40_000 + t) as f32, &obs(40, t + 1), false, &[40.0, t as f32, -1.0]).unwrap();
            }
            play(b, 41, 30, true);
        }
        same_contents(&buf, &loaded);
        assert_eq!(buf.sample(64, 3, &mut r1).unwrap(), loaded.sample(64, 3, &mut r2).unwrap());

        // Corrupt files are clear errors.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
        let e = ReplayBuffer::load(&path).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        let mut other = bytes.clone();
        other[0] = b'X';
        std::fs::write(&path, &other).unwrap();
        assert!(ReplayBuffer::load(&path).unwrap_err().to_string().contains("magic"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn memory_bytes_arithmetic() {
        let mut buf = ReplayBuffer::new(223, 38, 1000).unwrap();
        assert_eq!(buf.memory_bytes(), 0);
        for e in 0..3 {
            buf.start_episode(&[e as f32; 223]).unwrap();
            for _ in 0..10 {
                buf.push(&[0.0; 38], 1.0, &[e as f32; 223], false).unwrap();
            }
        }
        // 30 transitions, 33 observation rows.
        let want = (33 * 223 + 30 * 38 + 30) * 4 + 3 * size_of::<Episode>();
        assert_eq!(buf.memory_bytes(), want);
        assert_eq!(ReplayBuffer::estimate_bytes(30, 3, 223, 38, 0), want);
        // 1M dog-run transitions in 1000-step episodes: about (223 + 38 + 2) * 4 bytes each.
        let dog = ReplayBuffer::estimate_bytes(1_000_000, 1000, 223, 38, 0) as f64;
        let rough = (223.0 + 38.0 + 2.0) * 4.0 * 1e6;
        assert!((dog / rough - 1.0).abs() < 0.01, "{dog} bytes vs {rough}");
        assert!((dog / 1e9 - 1.05).abs() < 0.01, "{dog}");
    }
}

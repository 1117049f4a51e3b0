//! The search tree of a batch of roots, as flat arrays indexed by node id (mctx's layout).
//!
//! `B` roots, each with a capacity of `N = num_simulations + 1` nodes and `A` actions. Node 0 of
//! every root is its root; the node first expanded by simulation `i` (0-based) has id `i + 1`
//! in every root, so all roots fill their arrays in step. Per-node arrays are `[B, N]` and
//! per-edge arrays `[B, N, A]`, row-major, in `Vec`s on the CPU. The latents are kept by the
//! search's model side, row `b * N + node` (see [`super::search`]).
//!
//! Statistics follow mctx (and MuZero's pseudocode for non-root nodes): expanding a node counts
//! as its first visit, with its own network value as its first value sample (`visits = 1`,
//! `value_sum = value`), and every simulation through a node adds one visit and one return
//! sample. The root is expanded before the first simulation, so it also starts at one visit
//! with its network value (MuZero's pseudocode starts the root at 0 visits).

/// The id of every root's root node.
pub const ROOT: usize = 0;
/// `children` entry of an edge not yet expanded (and `parent` of a root).
pub const UNVISITED: i32 = -1;

/// A batch of search trees. Fields are public for inspection; [`super::search`] writes them.
#[derive(Debug)]
pub struct Tree {
    /// B.
    pub num_roots: usize,
    /// N, the capacity per root (`num_simulations + 1`).
    pub num_nodes: usize,
    /// A.
    pub num_actions: usize,
    /// gamma: `Q(s, a) = r(s, a) + discount * V(child)`.
    pub discount: f64,
    /// Nodes in use per root (the same for every root): the root plus one per simulation run.
    pub len: usize,
    /// `[B, N]`: visit counts (the expansion included).
    pub visits: Vec<u32>,
    /// `[B, N]`: sum of the value samples (the node's own network value and the discounted
    /// returns backed up through it); `V = value_sum / visits`.
    pub value_sum: Vec<f64>,
    /// `[B, N]`: the network value `V(z)` of the node when it was expanded.
    pub raw_value: Vec<f64>,
    /// `[B, N]`: the reward `R(z_parent, a)` of the edge into the node (0 at roots).
    pub reward: Vec<f64>,
    /// `[B, N]`: the discount of the edge into the node: `discount`, times the model's
    /// probability that the episode continues past it when the model predicts termination.
    pub edge_discount: Vec<f64>,
    /// `[B, N]`: the parent's id, [`UNVISITED`] at roots.
    pub parent: Vec<i32>,
    /// `[B, N]`: the action from the parent, -1 at roots.
    pub action: Vec<i32>,
    /// `[B, N]`: edges from the root (0 at roots).
    pub depth: Vec<u32>,
    /// `[B, N, A]`: the prior `pi(.|z)` of the node as probabilities (with Dirichlet noise at
    /// the roots when collecting).
    pub prior: Vec<f64>,
    /// `[B, N, A]`: the child's id per action, [`UNVISITED`] for edges not expanded.
    pub children: Vec<i32>,
}

impl Tree {
    /// An empty batch of trees (no node in use).
    pub fn new(num_roots: usize, num_nodes: usize, num_actions: usize, discount: f64) -> Self {
        let (bn, bna) = (num_roots * num_nodes, num_roots * num_nodes * num_actions);
        Tree {
            num_roots,
            num_nodes,
            num_actions,
            discount,
            len: 0,
            visits: vec![0; bn],
            value_sum: vec![0.0; bn],
            raw_value: vec![0.0; bn],
            reward: vec![0.0; bn],
            edge_discount: vec![discount; bn],
            parent: vec![UNVISITED; bn],
            action: vec![-1; bn],
            depth: vec![0; bn],
            prior: vec![0.0; bna],
            children: vec![UNVISITED; bna],
        }
    }

    /// The flat index of node `n` of root `b` in the `[B, N]` arrays (and the latent row).
    #[inline]
    pub fn idx(&self, b: usize, n: usize) -> usize {
        b * self.num_nodes + n
    }

    /// The `[A]` slice of `[B, N, A]` edge array `x` at node `n` of root `b`.
    #[inline]
    pub fn edges<'a, T>(&self, x: &'a [T], b: usize, n: usize) -> &'a [T] {
        let i = self.idx(b, n) * self.num_actions;
        &x[i..i + self.num_actions]
    }

    /// The child of node `n` along action `a`, or `None` when that edge is unexpanded.
    #[inline]
    pub fn child(&self, b: usize, n: usize, a: usize) -> Option<usize> {
        let c = self.children[self.idx(b, n) * self.num_actions + a];
        (c != UNVISITED).then_some(c as usize)
    }

    /// `V(n) = value_sum / visits` (0 for a node not in use).
    #[inline]
    pub fn value(&self, b: usize, n: usize) -> f64 {
        let i = self.idx(b, n);
        if self.visits[i] == 0 { 0.0 } else { self.value_sum[i] / self.visits[i] as f64 }
    }

    /// `N(n, a)` for every action: the child's visits, 0 for unexpanded edges. `[A]`.
    pub fn child_visits(&self, b: usize, n: usize) -> Vec<u32> {
        (0..self.num_actions).map(|a| self.child(b, n, a).map_or(0, |c| self.visits[self.idx(b, c)])).collect()
    }

    /// `Q(n, a) = r(n, a) + discount * V(child)` for every action, 0 for unexpanded edges. `[A]`.
    pub fn qvalues(&self, b: usize, n: usize) -> Vec<f64> {
        (0..self.num_actions).map(|a| self.child(b, n, a).map_or(0.0, |c| self.q_into(b, c))).collect()
    }

    /// The Q value of the edge into node `c`: `r(parent, a) + discount(edge) * V(c)`.
    #[inline]
    pub fn q_into(&self, b: usize, c: usize) -> f64 {
        let i = self.idx(b, c);
        self.reward[i] + self.edge_discount[i] * self.value(b, c)
    }

    /// Fills node `n` of root `b`: prior `[A]`, network value, the edge from `parent` (with
    /// its action and reward), and one visit with the node's own value (its latent is kept by
    /// the search's model side).
    pub fn expand(
        &mut self,
        b: usize,
        n: usize,
        parent: Option<(usize, usize)>,
        reward: f64,
        prior: &[f64],
        value: f64,
    ) {
        assert_eq!(prior.len(), self.num_actions, "MCTS: a prior needs one entry per action");
        let i = self.idx(b, n);
        assert_eq!(self.visits[i], 0, "MCTS: node {n} of root {b} is already expanded");
        self.visits[i] = 1;
        self.value_sum[i] = value;
        self.raw_value[i] = value;
        self.reward[i] = reward;
        let a_len = self.num_actions;
        self.prior[i * a_len..(i + 1) * a_len].copy_from_slice(prior);
        if let Some((p, a)) = parent {
            let pi = self.idx(b, p);
            assert_eq!(
                self.children[pi * a_len + a],
                UNVISITED,
                "MCTS: edge ({p}, {a}) of root {b} is already expanded"
            );
            self.children[pi * a_len + a] = n as i32;
            self.parent[i] = p as i32;
            self.action[i] = a as i32;
            self.depth[i] = self.depth[pi] + 1;
        }
    }

    /// MuZero's backup from a freshly expanded `leaf`: `G = V(leaf)`, then up the path
    /// `G <- r(edge) + discount(edge) * G`, each ancestor gaining one visit and `G` in its value sum.
    /// Calls `on_edge(Q)` with the updated `Q(parent, a) = r + discount * V(child)` of every
    /// edge on the path, leaf edge first (what the min-max statistics see).
    pub fn backup(&mut self, b: usize, leaf: usize, mut on_edge: impl FnMut(f64)) {
        let mut g = self.value(b, leaf);
        let mut node = leaf;
        while node != ROOT {
            let i = self.idx(b, node);
            let p = self.parent[i];
            assert!(p != UNVISITED, "MCTS: node {node} of root {b} has no parent");
            g = self.reward[i] + self.edge_discount[i] * g;
            let pi = self.idx(b, p as usize);
            self.visits[pi] += 1;
            self.value_sum[pi] += g;
            on_edge(self.q_into(b, node));
            node = p as usize;
        }
    }
}

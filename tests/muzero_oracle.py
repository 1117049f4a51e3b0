"""Oracle for rust/told-core/tests/mcts_muzero_reference.rs: MuZero's tree search, written anew.

An independent reference for the Rust search's default path, pUCT with `QNorm::MinMax` and the
Dirichlet-mixed root prior, which mctx cannot check (mctx has no tree-wide running min-max).
It follows the appendix pseudocode of Schrittwieser et al. 2020 ("Mastering Atari, Go, chess
and shogi by planning with a learned model"), function by function, in plain Python floats
(float64) with numpy only for the version string and the table reshapes. The Dirichlet noise is
not drawn here: each root's noise vector comes with the request.

Which pseudocode function each part follows, and where the Rust search's documented convention
(rust/told-core/src/planner/mcts/{mod,tree,select,search}.rs) is adopted instead because the
pseudocode differs or leaves room:

  - `Node`, `Node.expanded`, `Node.value`: the pseudocode's `Node`. A node is expanded iff it
    has children; `value() = value_sum / visit_count` (0 before the first visit).
  - `MinMaxStats`: the pseudocode's class with no known bounds (min +inf, max -inf), one
    fresh instance per root per search.
      * CONVENTION (select.rs `MinMaxStats::normalize`): while max <= min (fewer than two
        distinct values seen) `normalize` returns 0, where the pseudocode returns the raw value.
      * CONVENTION (tree.rs `Tree::backup`, select.rs `MinMaxStats`): `update` is fed the
        quantity that `normalize` is later asked about, the edge's Q = r + gamma V(node), for
        every non-root node on the backed-up path, after that node's statistics are updated.
        The pseudocode's `backpropagate` feeds `node.value()` (no reward, no discount) and
        includes the root; the root has no edge, so no Q, and is not fed here.
  - `expand_node`: the pseudocode's, for one player: the node takes its state (its "hidden
    state"), the reward of the edge into it, and one child per action with the prior.
      * CONVENTION: the prior is the table's probabilities as given (the pseudocode
        normalises exp(logits); the tables' rows already sum to 1, and the Rust search takes the
        model's probabilities as they are).
      * CONVENTION (tree.rs `Tree::expand`, mctx's): expanding a node is its first visit, with
        its network value as the first value sample. For non-root nodes this is exactly the
        leaf step of the pseudocode's `backpropagate`; the root, which the pseudocode expands
        with zero visits, starts here too at one visit with value_sum = its network value, so
        N(root) = 1 + simulations run and the root value averages in its network value.
      * EXTENSION (search.rs, a model that predicts termination): the discount of the edge into
        a node is gamma * clamp(continuation(node's state), 0, 1) when the case gives a
        continuation table, else gamma, the pseudocode's `config.discount`.
  - `add_exploration_noise`: the pseudocode's mixing `prior * (1 - frac) + noise * frac` at the
    root only, with the noise given (the pseudocode draws `numpy.random.dirichlet`).
  - `ucb_score`: the pseudocode's, term by term: pb_c = ln((N + c2 + 1) / c2) + c1, times
    sqrt(N) / (N(a) + 1), times the prior; plus the normalised Q of a visited child, 0 for an
    unvisited one (as in the pseudocode). Q = child.reward + edge discount * child.value().
  - `select_child`: the pseudocode's max over the children's scores.
      * CONVENTION (select.rs `argmax`): ties go to the lowest action index (the pseudocode's
        max over `(score, action, child)` tuples would take the highest).
  - `backpropagate`: the pseudocode's, for one player: from the leaf up, value_sum += value,
    visit_count += 1 (the leaf's own step being its expansion visit, see above), then
    value = node.reward + edge discount * value; min-max statistics as above.
  - `run_mcts`: the pseudocode's loop: walk down by `select_child` while expanded, expand the
    reached child with the table (reward[parent state, a], state next[parent state, a], its
    prior and value), back up. Roots are independent (the Rust search batches them).
  - Outputs, after `store_search_statistics`: visit counts N(root, a) and the search policy
    N(root, a) / sum_b N(root, b) (uniform if no child was visited); root value =
    root.value() (with the convention above); root Q = r + gamma V(child), 0 for unvisited.

Node ids: as the Rust search (and mctx) numbers them, the root is 0 and the node expanded by
simulation i (0-based) is i + 1.

Request:
  {"cases": [{"num_states": S, "num_actions": A,
              "next": [S*A] int, "reward": [S*A], "prior": [S*A] (rows sum to 1), "value": [S],
              "continuation": [S] or null,
              "roots": [B] int, "discount": float, "num_simulations": int,
              "c1": float, "c2": float,
              "noise": [B*A] or null (per root, per action: the Dirichlet sample),
              "noise_fraction": float}, ...]}

Answer (row-major lists; N = num_simulations + 1):
  {"versions": {"numpy": str, "python": str},
   "cases": [{"visit_counts": [B*A] int, "visit_probs": [B*A], "root_value": [B],
              "root_prior": [B*A] (after the noise), "root_q": [B*A],
              "node_visits": [B*N] int, "node_values": [B*N], "raw_values": [B*N],
              "rewards": [B*N], "edge_discounts": [B*N] (gamma at roots),
              "parents": [B*N] int, "action_from_parent": [B*N] int (-1 at roots),
              "children_index": [B*N*A] int (-1: unexpanded),
              "min_margin": float or null (the smallest nonzero gap between the best and the
                            second-best ucb score over every selection),
              "exact_ties": int (selections where the best score was tied exactly)}, ...]}

Exits with status 3 (and a message on stderr) when numpy cannot be imported.
"""

import json
import math
import sys

try:
    import numpy as np
except ImportError as e:  # pragma: no cover - reported by the Rust test
    print(f"muzero_oracle: cannot import {e.name}: {e}", file=sys.stderr)
    sys.exit(3)

MAXIMUM_FLOAT_VALUE = float("inf")


class Node:
    """The pseudocode's `Node`; `discount` is the discount of the edge into it."""

    def __init__(self, prior):
        self.visit_count = 0
        self.prior = prior
        self.value_sum = 0.0
        self.children = {}
        self.state = None
        self.reward = 0.0
        self.discount = None
        self.raw_value = 0.0
        self.node_id = None
        self.parent_id = -1
        self.action = -1

    def expanded(self):
        return len(self.children) > 0

    def value(self):
        if self.visit_count == 0:
            return 0.0
        return self.value_sum / self.visit_count


class MinMaxStats:
    """The pseudocode's `MinMaxStats` (no known bounds); normalize gives 0 before max > min."""

    def __init__(self):
        self.maximum = -MAXIMUM_FLOAT_VALUE
        self.minimum = MAXIMUM_FLOAT_VALUE

    def update(self, value):
        self.maximum = max(self.maximum, value)
        self.minimum = min(self.minimum, value)

    def normalize(self, value):
        if self.maximum > self.minimum:
            return (value - self.minimum) / (self.maximum - self.minimum)
        return 0.0  # CONVENTION: the pseudocode returns `value`


class Model:
    """The table model: state ids as hidden states. Shapes as in the request."""

    def __init__(self, case):
        s, a = int(case["num_states"]), int(case["num_actions"])
        self.num_actions = a
        self.next = np.asarray(case["next"], dtype=np.int64).reshape(s, a).tolist()
        self.reward = np.asarray(case["reward"], dtype=np.float64).reshape(s, a).tolist()
        self.prior = np.asarray(case["prior"], dtype=np.float64).reshape(s, a).tolist()
        self.value = [float(v) for v in case["value"]]
        cont = case.get("continuation")
        self.continuation = None if cont is None else [float(c) for c in cont]
        self.discount = float(case["discount"])

    def edge_discount(self, state):
        """gamma, times the continuation of the state entered when the model has one."""
        if self.continuation is None:
            return self.discount
        return self.discount * min(max(self.continuation[state], 0.0), 1.0)


def expand_node(node, state, reward, discount, model):
    """The pseudocode's `expand_node` for one player (the prior as given, see above)."""
    node.state = state
    node.reward = reward
    node.discount = discount
    node.raw_value = model.value[state]
    for action, p in enumerate(model.prior[state]):
        node.children[action] = Node(p)


def add_exploration_noise(node, noise, frac):
    """The pseudocode's `add_exploration_noise` with the noise given."""
    for a, n in zip(list(node.children.keys()), noise):
        node.children[a].prior = node.children[a].prior * (1 - frac) + n * frac


def ucb_score(c1, c2, parent, child, min_max_stats):
    """The pseudocode's `ucb_score`."""
    pb_c = math.log((parent.visit_count + c2 + 1) / c2) + c1
    pb_c *= math.sqrt(parent.visit_count) / (child.visit_count + 1)
    prior_score = pb_c * child.prior
    if child.visit_count > 0:
        value_score = min_max_stats.normalize(child.reward + child.discount * child.value())
    else:
        value_score = 0.0
    return prior_score + value_score


def select_child(c1, c2, node, min_max_stats, margins):
    """The pseudocode's `select_child`, ties to the lowest action (CONVENTION)."""
    scores = [ucb_score(c1, c2, node, node.children[a], min_max_stats) for a in sorted(node.children)]
    best = 0
    for a, s in enumerate(scores):
        if s > scores[best]:
            best = a
    if len(scores) > 1:
        second = max(s for a, s in enumerate(scores) if a != best)
        margins.append(scores[best] - second)
    return best, node.children[best]


def backpropagate(search_path, value, min_max_stats):
    """The pseudocode's `backpropagate` for one player, leaf first (the leaf's step is its
    first visit); min-max statistics fed each non-root node's edge Q (CONVENTION: the
    pseudocode feeds every node's node.value())."""
    for i in range(len(search_path) - 1, -1, -1):
        node = search_path[i]
        node.value_sum += value
        node.visit_count += 1
        if i > 0:
            min_max_stats.update(node.reward + node.discount * node.value())
        value = node.reward + node.discount * value


def run_mcts(model, root_state, num_simulations, c1, c2, noise, frac, margins):
    """The pseudocode's `play_game` root set-up and `run_mcts` for one root; returns the root
    and every node in id order."""
    root = Node(0.0)
    expand_node(root, root_state, 0.0, model.discount, model)
    root.node_id = 0
    # CONVENTION: the root's expansion is its first visit, with its network value.
    root.visit_count, root.value_sum = 1, root.raw_value
    if noise is not None:
        add_exploration_noise(root, noise, frac)
    nodes = [root]
    min_max_stats = MinMaxStats()
    for sim in range(num_simulations):
        node = root
        search_path = [node]
        action = None
        while node.expanded():
            action, node = select_child(c1, c2, node, min_max_stats, margins)
            search_path.append(node)
        parent = search_path[-2]
        state = model.next[parent.state][action]
        expand_node(node, state, model.reward[parent.state][action], model.edge_discount(state), model)
        node.node_id, node.parent_id, node.action = sim + 1, parent.node_id, action
        nodes.append(node)
        backpropagate(search_path, node.raw_value, min_max_stats)
    return root, nodes


def run_case(case):
    model = Model(case)
    a_len = model.num_actions
    n_sims = int(case["num_simulations"])
    c1, c2 = float(case["c1"]), float(case["c2"])
    noise = case.get("noise")
    frac = float(case.get("noise_fraction", 0.0))
    keys = ["visit_counts", "visit_probs", "root_value", "root_prior", "root_q", "node_visits",
            "node_values", "raw_values", "rewards", "edge_discounts", "parents",
            "action_from_parent", "children_index"]
    ans = {k: [] for k in keys}
    margins = []
    for b, state in enumerate(case["roots"]):
        root_noise = None if noise is None else [float(x) for x in noise[b * a_len:(b + 1) * a_len]]
        root, nodes = run_mcts(model, int(state), n_sims, c1, c2, root_noise, frac, margins)
        kids = [root.children[a] for a in range(a_len)]
        total = sum(k.visit_count for k in kids)
        ans["visit_counts"] += [k.visit_count for k in kids]
        ans["visit_probs"] += [k.visit_count / total if total > 0 else 1.0 / a_len for k in kids]
        ans["root_value"].append(root.value())
        ans["root_prior"] += [k.prior for k in kids]
        ans["root_q"] += [k.reward + k.discount * k.value() if k.visit_count > 0 else 0.0 for k in kids]
        for n in nodes:
            ans["node_visits"].append(n.visit_count)
            ans["node_values"].append(n.value())
            ans["raw_values"].append(n.raw_value)
            ans["rewards"].append(n.reward)
            ans["edge_discounts"].append(n.discount)
            ans["parents"].append(n.parent_id)
            ans["action_from_parent"].append(n.action)
            ans["children_index"] += [n.children[a].node_id if n.children[a].visit_count > 0 else -1
                                      for a in range(a_len)]
    gaps = [m for m in margins if m > 0.0]
    ans["min_margin"] = min(gaps) if gaps else None
    ans["exact_ties"] = len(margins) - len(gaps)
    return ans


def main():
    req = json.load(sys.stdin)
    cases = [run_case(c) for c in req["cases"]]
    versions = {"numpy": np.__version__, "python": sys.version.split()[0]}
    json.dump({"versions": versions, "cases": cases}, sys.stdout)


if __name__ == "__main__":
    main()

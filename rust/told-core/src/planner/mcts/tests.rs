//! Hand-checked trees, normalisation, noise, batching and acting. The golden comparison with
//! mctx is in `tests/mcts_golden.rs`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{Kind, Tensor};

use super::select::considered_visit_sequence;
use super::tree::ROOT;
use super::*;

fn puct(num_simulations: usize, discount: f64, qnorm: QNorm) -> SearchConfig {
    SearchConfig { num_simulations, discount, qnorm, ..SearchConfig::MUZERO }
}

fn gumbel_cfg(num_simulations: usize, max_considered: usize) -> SearchConfig {
    let g = GumbelConfig { max_considered, ..GumbelConfig::MCTX };
    SearchConfig { num_simulations, discount: 0.9, kind: SearchKind::Gumbel(g), ..SearchConfig::MUZERO }
}

/// A two-armed bandit: state 0 is the root; arm a leads to absorbing state 1 + a, whose
/// rewards and values are 0. Uniform priors.
fn bandit(r0: f64, r1: f64) -> TableModel {
    let next = vec![1, 2, 1, 1, 2, 2];
    let reward = vec![r0, r1, 0.0, 0.0, 0.0, 0.0];
    TableModel::new(3, 2, next, reward, vec![0.5; 6], vec![0.0; 3], Kind::Double)
}

#[test]
fn bandit_visits_the_better_arm_and_its_q_values_are_the_rewards() {
    let model = bandit(0.2, 1.0);
    let z = model.latents(&[0]);
    for qnorm in [QNorm::MinMax, QNorm::ParentAndSiblings] {
        let out = search(&model, &z, &puct(40, 0.9, qnorm), None, None);
        let n = &out.visit_counts;
        assert_eq!(n[0] + n[1], 40);
        assert!(n[1] > 3 * n[0], "{qnorm:?}: visits {n:?} should favour arm 1");
        assert_eq!(out.root_q, vec![0.2, 1.0], "{qnorm:?}: Q = r + gamma * 0 exactly");
        let expected = (n[0] as f64 * 0.2 + n[1] as f64 * 1.0) / 41.0;
        assert!(
            (out.root_value[0] - expected).abs() < 1e-12,
            "{qnorm:?}: root value {} vs {expected}",
            out.root_value[0]
        );
        assert_eq!(out.action_weights, out.search_policy);
        assert_eq!(select_action(&out, 0.0, &mut ChaCha8Rng::seed_from_u64(0)), vec![1]);
    }
    // Gumbel with two arms halves nothing: both arms get half the budget; the action and the
    // improved policy pick the better one.
    let out = search(&model, &z, &gumbel_cfg(20, 16), None, None);
    assert_eq!(out.visit_counts, vec![10, 10]);
    assert_eq!(out.gumbel_action, Some(vec![1]));
    assert!(out.action_weights[1] > 0.95, "improved policy {:?}", out.action_weights);
    assert_eq!(out.root_q, vec![0.2, 1.0]);
}

/// Root 0; (0, a0) -> 1, (0, a1) -> 2; (1, a0) -> 3, (1, a1) -> 4; everything else goes to
/// absorbing state 5. Rewards r(0, .) = [1, 0], r(1, .) = [0.5, -0.5], else 0; values 0;
/// uniform priors; gamma 0.9.
fn depth_two() -> TableModel {
    let next = vec![1, 2, 3, 4, 5, 5, 5, 5, 5, 5, 5, 5];
    let mut reward = vec![0.0; 12];
    reward[..4].copy_from_slice(&[1.0, 0.0, 0.5, -0.5]);
    TableModel::new(6, 2, next, reward, vec![0.5; 12], vec![0.0; 6], Kind::Double)
}

#[test]
fn depth_two_tree_matches_the_hand_computed_search() {
    // By hand (MinMax): sim 1 ties at the root -> a0 (expands node 1, return 1); sim 2: the
    // range is still empty, so the prior term sends it to a1 (node 2, return 0); sim 3: a0,
    // then a tie at node 1 -> a0 (node 3, return 1 + 0.9 * 0.5); sim 4: a0 (score 1.417 vs
    // 0.625), then at node 1 a1 (0.884 vs 0.850) (node 4, return 1 + 0.9 * -0.5).
    let model = depth_two();
    let out = search(&model, &model.latents(&[0]), &puct(4, 0.9, QNorm::MinMax), None, None);
    let t = &out.tree;
    assert_eq!(t.parent[..5], [-1, 0, 0, 1, 1]);
    assert_eq!(t.action[..5], [-1, 0, 1, 0, 1]);
    assert_eq!(t.depth[..5], [0, 1, 1, 2, 2]);
    assert_eq!(out.visit_counts, vec![3, 1]);
    assert_eq!(t.child_visits(0, 1), vec![1, 1]);
    let returns = [1.0, 0.0, 1.0 + 0.9 * 0.5, 1.0 + 0.9 * -0.5];
    let root_value = (0.0 + returns.iter().sum::<f64>()) / 5.0;
    assert!((out.root_value[0] - root_value).abs() < 1e-12, "{} vs {root_value}", out.root_value[0]);
    assert!((out.root_value[0] - 0.6).abs() < 1e-12);
    // V(node 1) = (0 + 0.5 - 0.5) / 3 = 0, so Q(root) = [1 + 0.9 * 0, 0 + 0.9 * 0].
    let q = &out.root_q;
    assert!((q[0] - 1.0).abs() < 1e-12 && q[1] == 0.0, "root Q {q:?}");
    assert_eq!(t.qvalues(0, 1), vec![0.5, -0.5]);
}

#[test]
fn chain_root_value_is_the_mean_of_discounted_returns() {
    // One action: state i -> i + 1 (the last absorbing), reward r_i, value v_i. Simulation k
    // expands depth k, returning sum_{i<k} gamma^i r_i + gamma^k v_k.
    let (len, gamma) = (7usize, 0.8);
    let r: Vec<f64> = (0..len).map(|i| 0.3 * i as f64 - 0.5).collect();
    let v: Vec<f64> = (0..len).map(|i| 1.0 - 0.25 * i as f64).collect();
    let next = (0..len as i64).map(|i| (i + 1).min(len as i64 - 1)).collect();
    let model = TableModel::new(len, 1, next, r.clone(), vec![1.0; len], v.clone(), Kind::Double);
    let sims = len - 1;
    let out = search(&model, &model.latents(&[0]), &puct(sims, gamma, QNorm::MinMax), None, None);
    let mut sum = v[0];
    for k in 1..=sims {
        sum += (0..k).map(|i| gamma.powi(i as i32) * r[i]).sum::<f64>() + gamma.powi(k as i32) * v[k];
    }
    let expected = sum / (sims + 1) as f64;
    assert!((out.root_value[0] - expected).abs() < 1e-12, "{} vs {expected}", out.root_value[0]);
    assert_eq!(out.tree.depth[sims], sims as u32);
}

#[test]
fn a_terminal_edge_cuts_the_values_behind_it() {
    // The chain again, with continuation c_i at state i: the edge into state i is discounted
    // by gamma * c_i. State 3 ends the episode (c = 0): no reward or value behind it counts,
    // so every simulation from depth 3 on returns the same sum_{i<3} (prod_{1<=j<=i} gamma c_j) r_i.
    let (len, gamma) = (7usize, 0.8);
    let r: Vec<f64> = (0..len).map(|i| 0.3 * i as f64 + 0.2).collect();
    let v: Vec<f64> = (0..len).map(|i| 2.0 - 0.1 * i as f64).collect();
    let c = vec![1.0, 0.5, 1.0, 0.0, 1.0, 1.0, 1.0];
    let next = (0..len as i64).map(|i| (i + 1).min(len as i64 - 1)).collect();
    let model = TableModel::new(len, 1, next, r.clone(), vec![1.0; len], v.clone(), Kind::Double).with_continuation(c.clone());
    let sims = len - 1;
    let out = search(&model, &model.latents(&[0]), &puct(sims, gamma, QNorm::MinMax), None, None);
    let weight = |i: usize| (1..=i).map(|j| gamma * c[j]).product::<f64>();
    let ret = |k: usize| (0..k).map(|i| weight(i) * r[i]).sum::<f64>() + weight(k) * v[k];
    let expected = (v[0] + (1..=sims).map(ret).sum::<f64>()) / (sims + 1) as f64;
    assert!((out.root_value[0] - expected).abs() < 1e-12, "{} vs {expected}", out.root_value[0]);
    for k in 4..=sims {
        assert!((ret(k) - ret(3)).abs() < 1e-12, "nothing past the terminal edge counts");
    }
    assert!((out.tree.edge_discount[3] - 0.0).abs() < 1e-15 && (out.tree.edge_discount[1] - gamma * 0.5).abs() < 1e-15);
    // Without the head the same tables give a larger value (the rewards behind state 3 are positive).
    let plain = TableModel::new(len, 1, model.next.clone(), r, vec![1.0; len], v, Kind::Double);
    let free = search(&plain, &plain.latents(&[0]), &puct(sims, gamma, QNorm::MinMax), None, None);
    assert!(free.root_value[0] > out.root_value[0] + 0.1);
}

#[test]
fn min_max_statistics_reset_per_search() {
    // Scaling rewards and values by a power of two changes no normalised Q value, not even
    // in rounding; a search after (or before) a search at another scale must not see its
    // statistics.
    let small = TableModel::random(12, 3, 7);
    let big = small.scaled(1024.0);
    let z = small.latents(&[0, 4, 8]);
    let cfg = puct(30, 0.95, QNorm::MinMax);
    let first = search(&small, &z, &cfg, None, None);
    let scaled = search(&big, &z, &cfg, None, None);
    let again = search(&small, &z, &cfg, None, None);
    assert_eq!(first.visit_counts, scaled.visit_counts);
    assert_eq!(first.tree.visits, scaled.tree.visits);
    assert_eq!(first.tree.parent, again.tree.parent);
    assert_eq!(first.root_value, again.root_value);
    let up: Vec<f64> = first.root_value.iter().map(|v| v * 1024.0).collect();
    assert_eq!(up, scaled.root_value);
}

#[test]
fn dirichlet_noise_changes_only_the_root_prior() {
    let model = TableModel::random(10, 4, 3);
    let z = model.latents(&[1, 2]);
    let cfg = puct(20, 0.9, QNorm::MinMax);
    let state_of = |out: &SearchOutput, b: usize, n: usize| -> usize {
        let row = out.latents.get((b * out.tree.num_nodes + n) as i64);
        row.argmax(0, false).int64_value(&[]) as usize
    };
    let plain = search(&model, &z, &cfg, None, None);
    let plain2 = search(&model, &z, &cfg, None, None);
    assert_eq!(plain.tree.visits, plain2.tree.visits, "no noise: deterministic");
    assert_eq!(plain.root_value, plain2.root_value);
    for b in 0..2 {
        let s = state_of(&plain, b, 0);
        assert_eq!(plain.root_prior[b * 4..(b + 1) * 4], model.prior[s * 4..(s + 1) * 4]);
    }
    let zero = SearchConfig { dirichlet_fraction: 0.0, ..cfg };
    let zero_out = search(&model, &z, &zero, Some(&mut ChaCha8Rng::seed_from_u64(1)), None);
    assert_eq!(zero_out.tree.visits, plain.tree.visits, "fraction 0: no noise");

    for f in [0.25, 0.5] {
        let cfg = SearchConfig { dirichlet_fraction: f, ..cfg };
        let out = search(&model, &z, &cfg, Some(&mut ChaCha8Rng::seed_from_u64(5)), None);
        let again = search(&model, &z, &cfg, Some(&mut ChaCha8Rng::seed_from_u64(5)), None);
        assert_eq!(out.root_prior, again.root_prior, "same seed, same noise");
        assert_eq!(out.tree.visits, again.tree.visits);
        for b in 0..2 {
            let s = state_of(&out, b, 0);
            let p = &model.prior[s * 4..(s + 1) * 4];
            let noisy = &out.root_prior[b * 4..(b + 1) * 4];
            assert!((noisy.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert_ne!(noisy, p);
            let noise: Vec<f64> = (0..4).map(|a| (noisy[a] - (1.0 - f) * p[a]) / f).collect();
            assert!(noise.iter().all(|&e| e >= -1e-12), "f = {f}: noise {noise:?}");
            assert!((noise.iter().sum::<f64>() - 1.0).abs() < 1e-9, "f = {f}: noise {noise:?}");
            assert_eq!(out.tree.edges(&out.tree.prior, b, ROOT), noisy);
            for n in 1..out.tree.len {
                let s = state_of(&out, b, n);
                assert_eq!(out.tree.edges(&out.tree.prior, b, n), &model.prior[s * 4..(s + 1) * 4], "node {n}");
            }
        }
    }
}

#[test]
fn dirichlet_noise_has_the_dirichlet_moments() {
    // Dir(0.3 x 4): mean 1/4, variance (1/4)(3/4) / (4 * 0.3 + 1).
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let draws = 40_000;
    let (mut m, mut m2) = (0.0, 0.0);
    for _ in 0..draws {
        let x = dirichlet_noise(&mut rng, 0.3, 4);
        assert!((x.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        m += x[0];
        m2 += x[0] * x[0];
    }
    let mean = m / draws as f64;
    let var = m2 / draws as f64 - mean * mean;
    let expected = 0.25 * 0.75 / 2.2;
    assert!((mean - 0.25).abs() < 0.005, "mean {mean}");
    assert!((var / expected - 1.0).abs() < 0.05, "variance {var} vs {expected}");
}

#[test]
fn batched_roots_equal_separate_searches_with_the_same_number_of_model_calls() {
    let sims = 24;
    let states = [0i64, 5, 9];
    let noise = Tensor::from_slice(&[0.3, -0.2, 1.1, 0.0, 0.7, 0.1, -0.5, 0.4, 0.9]).view([3, 3]);
    for cfg in [puct(sims, 0.95, QNorm::MinMax), puct(sims, 0.95, QNorm::ParentAndSiblings), gumbel_cfg(sims, 2)] {
        let model = TableModel::random(16, 3, 21);
        let all = search(&model, &model.latents(&states), &cfg, None, Some(&noise));
        assert_eq!(model.calls(), (sims, sims + 1), "{cfg:?}: 1 + 2 * sims calls for B = 3");
        for (b, &s) in states.iter().enumerate() {
            let one_model = TableModel::random(16, 3, 21);
            let one = search(&one_model, &one_model.latents(&[s]), &cfg, None, Some(&noise.narrow(0, b as i64, 1)));
            assert_eq!(one_model.calls(), (sims, sims + 1), "{cfg:?}: B = 1");
            let n = sims + 1;
            assert_eq!(one.visit_counts, all.visit_counts[b * 3..(b + 1) * 3], "{cfg:?} root {b}");
            assert_eq!(one.root_value[0], all.root_value[b]);
            assert_eq!(one.action_weights, all.action_weights[b * 3..(b + 1) * 3]);
            assert_eq!(one.tree.visits, all.tree.visits[b * n..(b + 1) * n]);
            assert_eq!(one.tree.parent, all.tree.parent[b * n..(b + 1) * n]);
            assert_eq!(one.tree.value_sum, all.tree.value_sum[b * n..(b + 1) * n]);
            assert_eq!(one.gumbel_action.map(|a| a[0]), all.gumbel_action.as_ref().map(|a| a[b]));
        }
    }
}

#[test]
fn sample_by_visits_is_the_argmax_at_zero_temperature_and_proportional_otherwise() {
    let counts = [1u32, 3, 6, 5, 5, 0, 0, 0, 0];
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    assert_eq!(sample_by_visits(&counts[..6], 3, 0.0, &mut rng), vec![2, 0], "argmax, lowest index among ties");
    for (t, expected) in [(1.0, [0.1, 0.3, 0.6]), (0.5, [1.0 / 46.0, 9.0 / 46.0, 36.0 / 46.0])] {
        let draws = 30_000;
        let mut freq = [[0.0; 3]; 3];
        for _ in 0..draws {
            for (b, a) in sample_by_visits(&counts, 3, t, &mut rng).into_iter().enumerate() {
                freq[b][a as usize] += 1.0 / draws as f64;
            }
        }
        for a in 0..3 {
            assert!((freq[0][a] - expected[a]).abs() < 0.012, "T = {t}: {:?} vs {expected:?}", freq[0]);
        }
        assert_eq!(freq[1][2], 0.0, "unvisited actions are never drawn");
        assert!((freq[1][0] - 0.5).abs() < 0.012);
        assert!(freq[2].iter().all(|&p| (p - 1.0 / 3.0).abs() < 0.012), "no visits: uniform");
    }
    // A tiny temperature is the argmax without overflow.
    assert!((0..100).all(|_| sample_by_visits(&counts[..3], 3, 1e-3, &mut rng) == vec![2]));
}

#[test]
fn sequential_halving_schedule_matches_mctx() {
    // get_sequence_of_considered_visits(4, 10) in mctx's seq_halving.py, by hand:
    // log2(4) = 2; 4 actions once each, then 2 actions twice per round.
    assert_eq!(considered_visit_sequence(4, 10), vec![0, 0, 0, 0, 1, 1, 2, 2, 3, 3]);
    assert_eq!(considered_visit_sequence(1, 4), vec![0, 1, 2, 3]);
    assert_eq!(considered_visit_sequence(2, 6), vec![0, 0, 1, 1, 2, 2]);
    // 3 actions: log2max = 2, extra = max(1, 12 / 6) = 2 -> [0,0,0,1,1,1], then 2 actions
    // with extra = 3 -> [2,2,3,3,4,4].
    assert_eq!(considered_visit_sequence(3, 12), vec![0, 0, 0, 1, 1, 1, 2, 2, 3, 3, 4, 4]);
}

#[test]
fn gumbel_select_action_returns_the_gumbel_action() {
    let model = TableModel::random(10, 4, 9);
    let z = model.latents(&[0, 3]);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let out = search(&model, &z, &gumbel_cfg(12, 4), Some(&mut rng), None);
    assert_eq!(out.visit_counts.iter().sum::<u32>(), 24);
    let a = select_action(&out, 1.0, &mut rng);
    assert_eq!(Some(a), out.gumbel_action);
    assert!(out.gumbel.as_ref().unwrap().iter().any(|&g| g != 0.0), "noise drawn from the RNG");
    for b in 0..2 {
        assert!((out.action_weights[b * 4..(b + 1) * 4].iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
    // Without an RNG (evaluation) the noise is 0 and the search deterministic.
    let e1 = search(&model, &z, &gumbel_cfg(12, 4), None, None);
    let e2 = search(&model, &z, &gumbel_cfg(12, 4), None, None);
    assert_eq!(e1.gumbel, Some(vec![0.0; 8]));
    assert_eq!(e1.tree.visits, e2.tree.visits);
}

#[test]
fn the_tensor_free_table_search_is_the_same_search() {
    // Random tables with continuations, several roots, both searches, with and without noise.
    let cont: Vec<f64> = (0..12).map(|s| if s % 5 == 0 { 0.0 } else { 1.0 - 0.02 * s as f64 }).collect();
    let model = TableModel::random(12, 3, 9).with_continuation(cont);
    let states = [0usize, 4, 7, 11];
    let z = model.latents(&states.map(|s| s as i64));
    let noise = Tensor::randn([4, 3], (Kind::Double, tch::Device::Cpu));
    let noise_v = Vec::<f64>::try_from(noise.view([-1])).unwrap();
    for cfg in [puct(30, 0.95, QNorm::MinMax), puct(30, 0.95, QNorm::ParentAndSiblings), gumbel_cfg(30, 2)] {
        let gumbel = matches!(cfg.kind, SearchKind::Gumbel(_));
        let t = search(&model, &z, &cfg, None, gumbel.then_some(&noise));
        let v = search_table(&model, &states, &cfg, None, gumbel.then_some(noise_v.as_slice()));
        assert_eq!(t.tree.visits, v.tree.visits, "{cfg:?}");
        assert_eq!(t.tree.children, v.tree.children);
        assert_eq!(t.tree.edge_discount, v.tree.edge_discount);
        assert_eq!(t.root_value, v.root_value);
        assert_eq!(t.action_weights, v.action_weights);
        assert!(t.latents.equal(&v.latents), "the node latents (one-hot states)");
        // With an RNG: Dirichlet (pUCT) or Gumbel noise drawn alike from the same seed.
        let a = search(&model, &z, &cfg, Some(&mut ChaCha8Rng::seed_from_u64(4)), None);
        let b = search_table(&model, &states, &cfg, Some(&mut ChaCha8Rng::seed_from_u64(4)), None);
        assert_eq!(a.visit_counts, b.visit_counts);
        assert_eq!(a.root_prior, b.root_prior);
        assert!(t.tree.edge_discount.iter().any(|&d| d == 0.0), "a terminal edge was expanded");
    }
}

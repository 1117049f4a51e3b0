//! Helpers shared by the whole-tree search tests (`mcts_golden.rs`, `mcts_muzero_reference.rs`):
//! reading an oracle's JSON answer and comparing values.

use serde_json::Value;

/// The integers under `key` of an oracle's answer.
pub fn ints(v: &Value, key: &str) -> Vec<i64> {
    v[key].as_array().unwrap_or_else(|| panic!("oracle answer lacks {key}")).iter().map(|x| x.as_i64().unwrap()).collect()
}

/// The numbers under `key` of an oracle's answer.
pub fn floats(v: &Value, key: &str) -> Vec<f64> {
    v[key].as_array().unwrap_or_else(|| panic!("oracle answer lacks {key}")).iter().map(|x| x.as_f64().unwrap()).collect()
}

/// Asserts every `ours[i]` is within `1e-9 (1 + |theirs[i]|)` of `theirs[i]` (what `oracle`
/// computed); returns the worst absolute error.
pub fn assert_close(label: &str, what: &str, oracle: &str, ours: &[f64], theirs: &[f64]) -> f64 {
    assert_eq!(ours.len(), theirs.len(), "{label}: {what}: lengths");
    let mut worst = 0.0f64;
    for (i, (&o, &t)) in ours.iter().zip(theirs).enumerate() {
        let err = (o - t).abs();
        assert!(err <= 1e-9 * (1.0 + t.abs()), "{label}: {what}[{i}]: ours {o}, {oracle} {t}\nours {ours:?}\n{oracle} {theirs:?}");
        worst = worst.max(err);
    }
    worst
}

//! Action and observation spaces, as gymnasium defines them.

use serde::{Deserialize, Serialize};

/// A gymnasium space: `Discrete(n)` or `Box(low, high, shape)`.
///
/// Box bounds are stored as `f64` so that gymnasium's float32 bounds (including
/// `±f32::MAX`, and `±inf`) round-trip exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Space {
    /// `{0, 1, ..., n-1}` (gymnasium's `Discrete(n)` with `start=0`).
    Discrete { n: usize },
    /// A float32 box; `low` and `high` hold one value per element (row-major over `shape`).
    Box { low: Vec<f64>, high: Vec<f64>, shape: Vec<usize> },
}

impl Space {
    /// A box of the given shape with the same bounds in every element.
    pub fn uniform_box(low: f64, high: f64, shape: &[usize]) -> Self {
        let n = shape.iter().product();
        Space::Box { low: vec![low; n], high: vec![high; n], shape: shape.to_vec() }
    }

    /// Number of scalars in one element of the space (1 for `Discrete`).
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Discrete { .. } => 1,
            Space::Box { shape, .. } => shape.iter().product(),
        }
    }

    /// True for `Discrete`.
    pub fn is_discrete(&self) -> bool {
        matches!(self, Space::Discrete { .. })
    }

    /// Checks that `action` is an element of this space's *type and shape*.
    /// A continuous action outside its bounds is accepted: each env treats it
    /// as gymnasium does (clipping, usually).
    pub fn check_action(&self, action: &Action) -> Result<(), crate::EnvError> {
        match (self, action) {
            (Space::Discrete { n }, Action::Discrete(a)) if *a < *n => Ok(()),
            (Space::Box { .. }, Action::Continuous(v)) if v.len() == self.flat_dim() => Ok(()),
            _ => Err(crate::EnvError::BadAction { expected: self.to_string(), got: action.describe() }),
        }
    }
}

impl std::fmt::Display for Space {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Space::Discrete { n } => write!(f, "Discrete({n})"),
            Space::Box { low, high, shape } => {
                let shape_s = shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ");
                let uniform = |v: &[f64]| v.iter().all(|x| *x == v[0]);
                if !low.is_empty() && uniform(low) && uniform(high) {
                    write!(f, "Box({}, {}, ({shape_s},))", fmt_bound(low[0]), fmt_bound(high[0]))
                } else {
                    let l = low.iter().map(|x| fmt_bound(*x)).collect::<Vec<_>>().join(", ");
                    let h = high.iter().map(|x| fmt_bound(*x)).collect::<Vec<_>>().join(", ");
                    write!(f, "Box([{l}], [{h}], ({shape_s},))")
                }
            }
        }
    }
}

fn fmt_bound(x: f64) -> String {
    if x == f32::MAX as f64 {
        "3.4e38".into()
    } else if x == -(f32::MAX as f64) {
        "-3.4e38".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{}", x as f32)
    }
}

/// One action: an index for `Discrete`, a flat vector for `Box`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Action {
    Discrete(usize),
    Continuous(Vec<f32>),
}

impl Action {
    /// A short description for error messages.
    pub fn describe(&self) -> String {
        match self {
            Action::Discrete(a) => format!("discrete action {a}"),
            Action::Continuous(v) => format!("continuous action of length {} {:?}", v.len(), v),
        }
    }
}

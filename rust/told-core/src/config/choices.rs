//! The config keys that choose among named alternatives, as enums. Each serialises as the
//! lowercase name `--set` takes (`search=gumbel`), so run.json files keep their strings.

use serde::{Deserialize, Serialize};

/// An enum of named choices: its names, in declaration order, for messages and parsing.
pub trait Choice: Sized + Copy + 'static {
    /// `(name, value)` for every choice.
    const CHOICES: &'static [(&'static str, Self)];

    /// The name `--set` and run.json use.
    fn name(self) -> &'static str
    where
        Self: PartialEq,
    {
        Self::CHOICES.iter().find(|(_, v)| *v == self).map(|(n, _)| *n).expect("every value is listed")
    }

    /// Every name, comma-separated.
    fn names() -> String {
        Self::CHOICES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
    }
}

macro_rules! choice {
    ($(#[$doc:meta])* $name:ident { $($(#[$vdoc:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
        pub enum $name {
            $($(#[$vdoc])* #[serde(rename = $text)] $variant),+
        }
        impl Choice for $name {
            const CHOICES: &'static [(&'static str, Self)] = &[$(($text, $name::$variant)),+];
        }
        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

choice!(
    /// The action whose value the discrete TD target bootstraps from at z'.
    TdTarget {
        /// `sum_a pi(a|z') Q(z', a)` (SPEC §3).
        Expect = "expect",
        /// `max_a Q(z', a)`.
        Max = "max",
    }
);

choice!(
    /// How the discrete TD target combines the two target Q heads at z'.
    TdHeads {
        /// Their minimum (TD-MPC2's, against overestimation).
        Min = "min",
        /// Their mean (one value estimate, as MuZero's single value head gives).
        Avg = "avg",
    }
);

choice!(
    /// TOLD-ZERO's root selection rule.
    SearchRule {
        /// MuZero's pUCT, with Dirichlet noise at the roots when collecting.
        Puct = "puct",
        /// Gumbel MuZero's sequential halving.
        Gumbel = "gumbel",
    }
);

choice!(
    /// How pUCT normalises Q values (Gumbel search uses completed Q values instead).
    QNorm {
        /// MuZero's: min-max over every Q value seen in this search; unvisited actions 0.
        MinMax = "minmax",
        /// mctx's `qtransform_by_parent_and_siblings`; unvisited actions 0.
        ParentAndSiblings = "parent_and_siblings",
    }
);

choice!(
    /// How TOLD-ZERO's search teaches the policy prior.
    Teacher {
        /// No teacher: the discrete TD-MPC2 policy objective alone.
        None = "none",
        /// Cross-entropy to the search policy instead of the TD-MPC2 objective (MuZero's way).
        Replace = "replace",
        /// Both, summed.
        Add = "add",
    }
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_serialise_as_their_names() {
        assert_eq!(serde_json::to_value(QNorm::ParentAndSiblings).unwrap(), serde_json::json!("parent_and_siblings"));
        assert_eq!(serde_json::from_value::<Teacher>(serde_json::json!("add")).unwrap(), Teacher::Add);
        assert!(serde_json::from_value::<SearchRule>(serde_json::json!("Gumbel")).is_err());
        assert_eq!((SearchRule::Gumbel.name(), TdTarget::names()), ("gumbel", "expect, max".to_string()));
    }
}

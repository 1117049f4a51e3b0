//! Env wrappers.

use crate::{Action, Env, EnvError, Result, Space, Step};

/// Presents a continuous task's actions as the box [-1, 1]^n and scales them to the task's
/// bounds (SPEC §1: agents see actions in [-1, 1]). Discrete tasks and boxes that already are
/// [-1, 1] pass through unchanged. Out-of-range actions are clipped to [-1, 1] first.
pub struct UnitActions {
    inner: Box<dyn Env>,
    space: Space,
    /// Per dimension (low, high) of the task, when scaling applies.
    bounds: Option<Vec<(f64, f64)>>,
}

impl UnitActions {
    pub fn new(inner: Box<dyn Env>) -> Result<Self> {
        let (space, bounds) = match inner.action_space() {
            Space::Box { low, high, shape } => {
                if let Some(i) = low.iter().zip(high).position(|(l, h)| !(l.is_finite() && h.is_finite())) {
                    return Err(EnvError::Unsupported { env: inner.id().to_string(), what: format!("scaling an unbounded action dimension ({i}) to [-1, 1]") });
                }
                let unit = low.iter().all(|l| *l == -1.0) && high.iter().all(|h| *h == 1.0);
                let bounds = (!unit).then(|| low.iter().copied().zip(high.iter().copied()).collect());
                (Space::uniform_box(-1.0, 1.0, shape), bounds)
            }
            s => (s.clone(), None),
        };
        Ok(UnitActions { inner, space, bounds })
    }

    /// The task's own action for a unit action (what the inner env receives).
    pub fn scale(&self, action: &Action) -> Action {
        match (action, &self.bounds) {
            (Action::Continuous(v), Some(b)) => Action::Continuous(
                v.iter().zip(b).map(|(&x, &(l, h))| (l + (f64::from(x.clamp(-1.0, 1.0)) + 1.0) * 0.5 * (h - l)) as f32).collect(),
            ),
            (Action::Continuous(v), None) => Action::Continuous(v.iter().map(|x| x.clamp(-1.0, 1.0)).collect()),
            (a, _) => a.clone(),
        }
    }
}

impl Env for UnitActions {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &Space {
        &self.space
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.inner.max_episode_steps()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        self.space.check_action(action).map_err(|e| e.for_env(self.inner.id()))?;
        let a = self.scale(action);
        self.inner.step(&a)
    }
    fn state(&self) -> Result<Vec<f64>> {
        self.inner.state()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.inner.set_state(state)
    }
    fn backend(&self) -> &'static str {
        self.inner.backend()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{EnvOptions, make};

    #[test]
    fn pendulum_unit_actions_scale_to_its_torque_bounds() {
        let w = UnitActions::new(make("Pendulum-v1", &EnvOptions::default()).unwrap()).unwrap();
        assert_eq!(w.action_space(), &Space::uniform_box(-1.0, 1.0, &[1]));
        assert_eq!(w.scale(&Action::Continuous(vec![1.0])), Action::Continuous(vec![2.0]));
        assert_eq!(w.scale(&Action::Continuous(vec![-0.5])), Action::Continuous(vec![-1.0]));
        assert_eq!(w.scale(&Action::Continuous(vec![7.0])), Action::Continuous(vec![2.0]));
    }

    #[test]
    fn scaled_steps_equal_the_task_stepped_with_scaled_actions() {
        let mut w = UnitActions::new(make("Pendulum-v1", &EnvOptions::default()).unwrap()).unwrap();
        let mut raw = make("Pendulum-v1", &EnvOptions::default()).unwrap();
        assert_eq!(w.reset(Some(5)).unwrap(), raw.reset(Some(5)).unwrap());
        for i in 0..50 {
            let u = ((i as f32) * 0.37).sin();
            let a = w.step(&Action::Continuous(vec![u])).unwrap();
            let b = raw.step(&Action::Continuous(vec![2.0 * u])).unwrap();
            assert_eq!(a, b);
        }
    }

    #[test]
    fn discrete_and_unit_boxes_pass_through() {
        let w = UnitActions::new(make("CartPole-v1", &EnvOptions::default()).unwrap()).unwrap();
        assert_eq!(w.action_space(), &Space::Discrete { n: 2 });
        let w = UnitActions::new(make("MountainCarContinuous-v0", &EnvOptions::default()).unwrap()).unwrap();
        assert!(w.bounds.is_none());
        let mut w = w;
        w.reset(Some(0)).unwrap();
        assert!(matches!(w.step(&Action::Continuous(vec![0.0, 1.0])), Err(EnvError::BadActionFor { .. })));
    }
}

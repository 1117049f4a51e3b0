//! `MountainCar-v0` (gymnasium's `MountainCarEnv`) and
//! `MountainCarContinuous-v0` (`Continuous_MountainCarEnv`).
//!
//! The discrete task computes in float64 throughout. The continuous one is
//! subtler: after its first step the state is a float32 array, so position and
//! velocity are numpy float32 scalars, and its Python-float constants turn
//! float32 on meeting them (NEP 50), while a clipped force is a Python float and
//! stays float64. [`Num`] tracks those types so that every operation rounds as
//! numpy's does.

use super::{Episode, clip, f32_box, parse_state, pow2, state_of};
use crate::{Action, Env, Result, Space, Step};

const MIN_POSITION: f64 = -1.2;
const MAX_POSITION: f64 = 0.6;
const MAX_SPEED: f64 = 0.07;

fn obs_space() -> Space {
    f32_box(
        &[MIN_POSITION as f32, -MAX_SPEED as f32],
        &[MAX_POSITION as f32, MAX_SPEED as f32],
    )
}

/// `np.array([np_random.uniform(low=-0.6, high=-0.4), 0])`
fn initial_state(ep: &mut Episode, seed: Option<u64>) -> [f64; 2] {
    [ep.reset(seed).uniform(-0.6, -0.4), 0.0]
}

fn obs(s: &[f64; 2]) -> Vec<f32> {
    vec![s[0] as f32, s[1] as f32]
}

/// The discrete mountain car: actions push left, not at all, right.
#[derive(Clone, Debug)]
pub struct MountainCar {
    ep: Episode,
    obs_space: Space,
    act_space: Space,
    state: Option<[f64; 2]>,
}

impl Default for MountainCar {
    fn default() -> Self {
        Self::new()
    }
}

impl MountainCar {
    const FORCE: f64 = 0.001;
    const GRAVITY: f64 = 0.0025;
    const GOAL_POSITION: f64 = 0.5;

    pub fn new() -> Self {
        MountainCar {
            ep: Episode::new("MountainCar-v0", 200),
            obs_space: obs_space(),
            act_space: Space::Discrete { n: 3 },
            state: None,
        }
    }

    #[inline]
    fn dynamics(s: [f64; 2], a: usize) -> ([f64; 2], bool) {
        let [position, velocity] = s;
        let velocity =
            velocity + ((a as f64 - 1.0) * Self::FORCE + (3.0 * position).cos() * (-Self::GRAVITY));
        let mut velocity = clip(velocity, -MAX_SPEED, MAX_SPEED);
        let position = clip(position + velocity, MIN_POSITION, MAX_POSITION);
        if position == MIN_POSITION && velocity < 0.0 {
            velocity = 0.0;
        }
        let terminated = position >= Self::GOAL_POSITION && velocity >= 0.0;
        ([position, velocity], terminated)
    }
}

impl Env for MountainCar {
    native_env_accessors!();

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        let s = initial_state(&mut self.ep, seed);
        self.state = Some(s);
        Ok(obs(&s))
    }

    fn step(&mut self, action: &Action) -> Result<Step> {
        self.ep.check_step(&self.act_space, action)?;
        let (Action::Discrete(a), Some(s)) = (action, self.state) else {
            return Err(self.ep.not_reset());
        };
        let (s, terminated) = Self::dynamics(s, *a);
        self.state = Some(s);
        Ok(self.ep.step_result(obs(&s), -1.0, terminated))
    }

    fn state(&self) -> Result<Vec<f64>> {
        state_of(&self.ep, self.state)
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.state = Some(parse_state(&self.ep, state, false)?);
        Ok(())
    }
}

/// A scalar as numpy 2 types it: a numpy float32, a numpy float64, or a
/// Python float/int (weak: it takes the other operand's type).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Num {
    F32(f32),
    F64(f64),
    Py(f64),
}

impl Num {
    fn val(self) -> f64 {
        match self {
            Num::F32(x) => f64::from(x),
            Num::F64(x) | Num::Py(x) => x,
        }
    }

    /// Both operands in the common type: `Some((a, b))` as float32, or `None` with float64 work to do.
    #[inline]
    fn as_f32_pair(self, o: Num) -> Option<(f32, f32)> {
        match (self, o) {
            (Num::F32(a), Num::F32(b)) => Some((a, b)),
            (Num::F32(a), Num::Py(b)) => Some((a, b as f32)),
            (Num::Py(a), Num::F32(b)) => Some((a as f32, b)),
            _ => None,
        }
    }

    #[inline]
    fn binop(self, o: Num, f32op: fn(f32, f32) -> f32, f64op: fn(f64, f64) -> f64) -> Num {
        if let Some((a, b)) = self.as_f32_pair(o) {
            return Num::F32(f32op(a, b));
        }
        let r = f64op(self.val(), o.val());
        match (self, o) {
            (Num::Py(_), Num::Py(_)) => Num::Py(r),
            _ => Num::F64(r),
        }
    }

    fn add(self, o: Num) -> Num {
        self.binop(o, |a, b| a + b, |a, b| a + b)
    }

    fn sub(self, o: Num) -> Num {
        self.binop(o, |a, b| a - b, |a, b| a - b)
    }

    fn mul(self, o: Num) -> Num {
        self.binop(o, |a, b| a * b, |a, b| a * b)
    }

    fn gt(self, o: Num) -> bool {
        match self.as_f32_pair(o) {
            Some((a, b)) => a > b,
            None => self.val() > o.val(),
        }
    }

    fn lt(self, o: Num) -> bool {
        o.gt(self)
    }

    fn ge(self, o: Num) -> bool {
        match self.as_f32_pair(o) {
            Some((a, b)) => a >= b,
            None => self.val() >= o.val(),
        }
    }

    fn eq(self, o: Num) -> bool {
        match self.as_f32_pair(o) {
            Some((a, b)) => a == b,
            None => self.val() == o.val(),
        }
    }
}

/// The continuous mountain car: a force in [-1, 1] (clipped), reward
/// `100 * reached - 0.1 * action^2` (on the unclipped action, as gymnasium does).
#[derive(Clone, Debug)]
pub struct MountainCarContinuous {
    ep: Episode,
    obs_space: Space,
    act_space: Space,
    state: Option<[f64; 2]>,
    /// The state array is float32 (after any step) rather than float64 (after reset).
    state_f32: bool,
}

impl Default for MountainCarContinuous {
    fn default() -> Self {
        Self::new()
    }
}

impl MountainCarContinuous {
    const POWER: f64 = 0.0015;
    const GOAL_POSITION: f64 = 0.45;

    pub fn new() -> Self {
        MountainCarContinuous {
            ep: Episode::new("MountainCarContinuous-v0", 999),
            obs_space: obs_space(),
            act_space: f32_box(&[-1.0], &[1.0]),
            state: None,
            state_f32: false,
        }
    }

    /// gymnasium's `step` line by line, with numpy's types.
    #[inline]
    fn dynamics(s: [f64; 2], state_f32: bool, action: f32) -> ([f32; 2], bool, f64) {
        use Num::{F32, F64, Py};
        let (mut position, mut velocity) = if state_f32 {
            (F32(s[0] as f32), F32(s[1] as f32))
        } else {
            (F64(s[0]), F64(s[1]))
        };
        let a = F32(action);
        // force = min(max(action[0], self.min_action), self.max_action), with Python's builtins.
        let mut force = a;
        if Py(-1.0).gt(force) {
            force = Py(-1.0);
        }
        if Py(1.0).lt(force) {
            force = Py(1.0);
        }
        // velocity += force * self.power - 0.0025 * math.cos(3 * position)
        let cos3p = Py((Py(3.0).mul(position).val()).cos());
        velocity = velocity.add(force.mul(Py(Self::POWER)).sub(Py(0.0025).mul(cos3p)));
        if velocity.gt(Py(MAX_SPEED)) {
            velocity = Py(MAX_SPEED);
        }
        if velocity.lt(Py(-MAX_SPEED)) {
            velocity = Py(-MAX_SPEED);
        }
        position = position.add(velocity);
        if position.gt(Py(MAX_POSITION)) {
            position = Py(MAX_POSITION);
        }
        if position.lt(Py(MIN_POSITION)) {
            position = Py(MIN_POSITION);
        }
        if position.eq(Py(MIN_POSITION)) && velocity.lt(Py(0.0)) {
            velocity = Py(0.0);
        }
        let terminated = position.ge(Py(Self::GOAL_POSITION)) && velocity.ge(Py(0.0));
        let bonus = if terminated { 100.0 } else { 0.0 };
        // reward -= math.pow(action[0], 2) * 0.1
        let reward = bonus - pow2(f64::from(action)) * 0.1;
        (
            [position.val() as f32, velocity.val() as f32],
            terminated,
            reward,
        )
    }
}

impl Env for MountainCarContinuous {
    native_env_accessors!();

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        let s = initial_state(&mut self.ep, seed);
        self.state = Some(s);
        self.state_f32 = false;
        Ok(obs(&s))
    }

    fn step(&mut self, action: &Action) -> Result<Step> {
        self.ep.check_step(&self.act_space, action)?;
        let (Action::Continuous(a), Some(s)) = (action, self.state) else {
            return Err(self.ep.not_reset());
        };
        let (ns, terminated, reward) = Self::dynamics(s, self.state_f32, a[0]);
        self.state = Some(ns.map(f64::from));
        self.state_f32 = true;
        Ok(self.ep.step_result(ns.to_vec(), reward, terminated))
    }

    fn state(&self) -> Result<Vec<f64>> {
        state_of(&self.ep, self.state)
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.state = Some(parse_state(&self.ep, state, self.state_f32)?);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nep50_promotion() {
        use Num::{F32, F64, Py};
        // np.float32(0.1) + 0.2 -> float32 0.3; np.float32(0.1) + np.float64(0.2) -> float64.
        assert_eq!(F32(0.1).add(Py(0.2)), F32(0.3));
        assert_eq!(F32(0.1).add(F64(0.2)), F64(0.30000000149011613));
        // np.float32(0.07) > 0.07 is False (0.07 becomes float32).
        assert!(!F32(0.07).gt(Py(0.07)));
        assert!(F64(f64::from(0.07f32)).gt(Py(0.07)));
        assert!(F32(-1.2).eq(Py(-1.2)));
    }

    #[test]
    fn discrete_wall_stops_the_car() {
        let mut env = MountainCar::new();
        env.reset(Some(0)).unwrap();
        env.set_state(&[-1.19, -0.05]).unwrap();
        let s = env.step(&Action::Discrete(0)).unwrap();
        assert_eq!(env.state().unwrap(), vec![MIN_POSITION, 0.0]);
        assert_eq!(s.reward, -1.0);
        assert!(!s.terminated);
    }

    #[test]
    fn continuous_goal_gives_bonus_less_unclipped_action_cost() {
        let mut env = MountainCarContinuous::new();
        env.reset(Some(0)).unwrap();
        env.set_state(&[0.449, 0.06]).unwrap();
        let s = env.step(&Action::Continuous(vec![3.0])).unwrap();
        assert!(s.terminated);
        assert!((s.reward - (100.0 - 0.9)).abs() < 1e-12, "{}", s.reward);
    }

    #[test]
    fn continuous_state_becomes_float32_after_a_step() {
        let mut env = MountainCarContinuous::new();
        env.reset(Some(2)).unwrap();
        let s0 = env.state().unwrap();
        assert_ne!(f64::from(s0[0] as f32), s0[0]);
        env.step(&Action::Continuous(vec![0.5])).unwrap();
        for x in env.state().unwrap() {
            assert_eq!(f64::from(x as f32), x);
        }
    }
}

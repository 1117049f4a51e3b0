//! `Pendulum-v1` (gymnasium's `PendulumEnv`, g = 10).
//!
//! The action arrives as a float32 array, so after `np.clip(u, -2, 2)[0]` the
//! torque `u` is a numpy float32 scalar, and by NEP 50 every Python float that
//! meets it becomes float32: `0.001 * (u ** 2)` and `3.0 * u` are float32
//! products (with `u ** 2` as `powf`), which join the float64 terms afterwards.

use super::{Episode, clip, f32_box, parse_state, pow2, pow2_f32, py_mod, state_of};
use crate::{Action, Env, Result, Space, Step};
use std::f64::consts::PI;

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f32 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;

/// The inverted-pendulum swing-up task. The state is float64 `[theta, theta_dot]`;
/// the observation is float32 `[cos theta, sin theta, theta_dot]`.
#[derive(Clone, Debug)]
pub struct Pendulum {
    ep: Episode,
    obs_space: Space,
    act_space: Space,
    state: Option<[f64; 2]>,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

/// gymnasium's `angle_normalize`: `((x + pi) % (2 * pi)) - pi`.
#[inline]
fn angle_normalize(x: f64) -> f64 {
    py_mod(x + PI, 2.0 * PI) - PI
}

impl Pendulum {
    pub fn new() -> Self {
        let high = [1.0f32, 1.0, MAX_SPEED as f32];
        let low = high.map(|x| -x);
        Pendulum {
            ep: Episode::new("Pendulum-v1", 200),
            obs_space: f32_box(&low, &high),
            act_space: f32_box(&[-MAX_TORQUE], &[MAX_TORQUE]),
            state: None,
        }
    }

    fn obs(s: &[f64; 2]) -> Vec<f32> {
        vec![s[0].cos() as f32, s[0].sin() as f32, s[1] as f32]
    }

    /// One step from `[th, thdot]` under the raw (unclipped) torque: the new state and the reward.
    #[inline]
    fn dynamics(s: [f64; 2], torque: f32) -> ([f64; 2], f64) {
        let [th, thdot] = s;
        let u = clip(torque, -MAX_TORQUE, MAX_TORQUE);
        let costs =
            pow2(angle_normalize(th)) + 0.1 * pow2(thdot) + f64::from(0.001f32 * pow2_f32(u));
        // 3 * g / (2 * l) * sin(th) is float64; 3.0 / (m * l**2) * u is float32.
        let coef_sin = 3.0 * G / (2.0 * L);
        let coef_u = (3.0 / (M * pow2(L))) as f32;
        let newthdot = thdot + (coef_sin * th.sin() + f64::from(coef_u * u)) * DT;
        let newthdot = clip(newthdot, -MAX_SPEED, MAX_SPEED);
        let newth = th + newthdot * DT;
        ([newth, newthdot], -costs)
    }
}

impl Env for Pendulum {
    native_env_accessors!();

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        let rng = self.ep.reset(seed);
        // high = [pi, 1.0]; low = -high; np_random.uniform(low, high), element by element.
        let th = rng.uniform(-PI, PI);
        let thdot = rng.uniform(-1.0, 1.0);
        let s = [th, thdot];
        self.state = Some(s);
        Ok(Self::obs(&s))
    }

    fn step(&mut self, action: &Action) -> Result<Step> {
        self.ep.check_step(&self.act_space, action)?;
        let (Action::Continuous(u), Some(s)) = (action, self.state) else {
            return Err(self.ep.not_reset());
        };
        let (s, reward) = Self::dynamics(s, u[0]);
        self.state = Some(s);
        Ok(self.ep.step_result(Self::obs(&s), reward, false))
    }

    fn state(&self) -> Result<Vec<f64>> {
        state_of(&self.ep, self.state)
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.state = Some(parse_state(&self.ep, state, false)?);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_is_clipped_but_not_the_state() {
        let mut a = Pendulum::new();
        let mut b = Pendulum::new();
        a.reset(Some(1)).unwrap();
        b.reset(Some(1)).unwrap();
        let sa = a.step(&Action::Continuous(vec![5.0])).unwrap();
        let sb = b.step(&Action::Continuous(vec![2.0])).unwrap();
        assert_eq!(sa, sb);
        assert!(!sa.terminated);
    }

    #[test]
    fn speed_is_clipped_and_angle_normalised_in_the_cost() {
        let mut env = Pendulum::new();
        env.reset(Some(0)).unwrap();
        env.set_state(&[2.0 * PI, 100.0]).unwrap();
        let s = env.step(&Action::Continuous(vec![0.0])).unwrap();
        assert_eq!(env.state().unwrap()[1], MAX_SPEED);
        // angle_normalize(2 pi) is ~0, so the cost is 0.1 * 100^2.
        assert!((s.reward + 1000.0).abs() < 1e-9, "{}", s.reward);
    }
}

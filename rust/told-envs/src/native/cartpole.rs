//! `CartPole-v0` / `CartPole-v1` (gymnasium's `CartPoleEnv`, Euler integrator,
//! default reward: +1 per step including the terminating one).

use super::{Episode, f32_box, parse_state, state_of};
use crate::{Action, Env, Result, Space, Step};

const GRAVITY: f64 = 9.8;
const MASSCART: f64 = 1.0;
const MASSPOLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASSPOLE + MASSCART;
/// Half the pole's length.
const LENGTH: f64 = 0.5;
const POLEMASS_LENGTH: f64 = MASSPOLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
/// `12 * 2 * math.pi / 360`, evaluated left to right as Python does.
const THETA_THRESHOLD_RADIANS: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
const X_THRESHOLD: f64 = 2.4;

/// The cart-pole balancing task. The state is float64 `[x, x_dot, theta, theta_dot]`;
/// the observation is that state cast to float32.
#[derive(Clone, Debug)]
pub struct CartPole {
    ep: Episode,
    obs_space: Space,
    act_space: Space,
    state: Option<[f64; 4]>,
    /// gymnasium's `steps_beyond_terminated`: None until the first terminal step of an episode.
    steps_beyond_terminated: Option<u64>,
}

impl CartPole {
    /// `CartPole-v0`: 200 steps.
    pub fn v0() -> Self {
        Self::with_id("CartPole-v0", 200)
    }

    /// `CartPole-v1`: 500 steps.
    pub fn v1() -> Self {
        Self::with_id("CartPole-v1", 500)
    }

    fn with_id(id: &'static str, max_steps: usize) -> Self {
        let high = [
            (X_THRESHOLD * 2.0) as f32,
            f32::INFINITY,
            (THETA_THRESHOLD_RADIANS * 2.0) as f32,
            f32::INFINITY,
        ];
        let low = high.map(|x| -x);
        CartPole {
            ep: Episode::new(id, max_steps),
            obs_space: f32_box(&low, &high),
            act_space: Space::Discrete { n: 2 },
            state: None,
            steps_beyond_terminated: None,
        }
    }

    fn obs(s: &[f64; 4]) -> Vec<f32> {
        s.iter().map(|&x| x as f32).collect()
    }

    /// One step of the dynamics from `s` under action index `a`.
    #[inline]
    fn dynamics(s: [f64; 4], a: usize) -> [f64; 4] {
        let [x, x_dot, theta, theta_dot] = s;
        let force = if a == 1 { FORCE_MAG } else { -FORCE_MAG };
        let costheta = theta.cos();
        let sintheta = theta.sin();
        // np.square is a multiply (unlike `** 2`).
        let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        [
            x + TAU * x_dot,
            x_dot + TAU * xacc,
            theta + TAU * theta_dot,
            theta_dot + TAU * thetaacc,
        ]
    }
}

impl Env for CartPole {
    native_env_accessors!();

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        let rng = self.ep.reset(seed);
        // np_random.uniform(low=-0.05, high=0.05, size=(4,))
        let s = [(); 4].map(|_| rng.uniform(-0.05, 0.05));
        self.state = Some(s);
        self.steps_beyond_terminated = None;
        Ok(Self::obs(&s))
    }

    fn step(&mut self, action: &Action) -> Result<Step> {
        self.ep.check_step(&self.act_space, action)?;
        let (Action::Discrete(a), Some(s)) = (action, self.state) else {
            // check_step admits only Discrete here, and reset set the state.
            return Err(self.ep.not_reset());
        };
        let s = Self::dynamics(s, *a);
        self.state = Some(s);
        let [x, _, theta, _] = s;
        // Written as gymnasium does: a NaN state is not terminal (a range check would say it is).
        #[allow(clippy::manual_range_contains)]
        let terminated = x < -X_THRESHOLD
            || x > X_THRESHOLD
            || theta < -THETA_THRESHOLD_RADIANS
            || theta > THETA_THRESHOLD_RADIANS;
        let reward = if !terminated {
            1.0
        } else if let Some(n) = &mut self.steps_beyond_terminated {
            // Stepping on after termination (gymnasium warns): reward 0.
            *n += 1;
            0.0
        } else {
            self.steps_beyond_terminated = Some(0);
            1.0
        };
        Ok(self.ep.step_result(Self::obs(&s), reward, terminated))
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
    fn reward_is_zero_after_the_terminal_step() {
        let mut env = CartPole::v1();
        env.reset(Some(0)).unwrap();
        // Far past the angle threshold: every step is terminal.
        env.set_state(&[0.0, 0.0, 1.0, 0.0]).unwrap();
        let first = env.step(&Action::Discrete(1)).unwrap();
        assert!(first.terminated && first.reward == 1.0);
        for _ in 0..3 {
            let s = env.step(&Action::Discrete(1)).unwrap();
            assert!(s.terminated && s.reward == 0.0);
        }
        assert_eq!(env.steps_beyond_terminated, Some(3));
        env.reset(None).unwrap();
        assert_eq!(env.steps_beyond_terminated, None);
    }

    #[test]
    fn thresholds_are_strict() {
        let mut env = CartPole::v1();
        env.reset(Some(0)).unwrap();
        // x lands exactly on 2.4 (x_dot 0, pole balanced): not terminated.
        env.set_state(&[X_THRESHOLD, 0.0, 0.0, 0.0]).unwrap();
        assert!(!env.step(&Action::Discrete(0)).unwrap().terminated);
        env.set_state(&[X_THRESHOLD, 1e-9, 0.0, 0.0]).unwrap();
        assert!(env.step(&Action::Discrete(0)).unwrap().terminated);
    }
}

//! `Acrobot-v1` (gymnasium's `AcrobotEnv`: the book dynamics, `dt = 0.2`,
//! one RK4 step per env step, no torque noise).
//!
//! After reset the state is float32 (`uniform(...).astype(np.float32)`); the
//! step appends the torque with `np.append`, which widens everything to
//! float64, and the state stays float64 from then on.

use super::{Episode, clip, f32_box, parse_state, pow2, state_of};
use crate::{Action, Env, Result, Space, Step};
use std::f64::consts::PI;

const DT: f64 = 0.2;
const LINK_LENGTH_1: f64 = 1.0;
const LINK_MASS_1: f64 = 1.0;
const LINK_MASS_2: f64 = 1.0;
const LINK_COM_POS_1: f64 = 0.5;
const LINK_COM_POS_2: f64 = 0.5;
const LINK_MOI: f64 = 1.0;
const MAX_VEL_1: f64 = 4.0 * PI;
const MAX_VEL_2: f64 = 9.0 * PI;
const AVAIL_TORQUE: [f64; 3] = [-1.0, 0.0, 1.0];
const G: f64 = 9.8;

/// The two-link swing-up task. The state is `[theta1, theta2, dtheta1, dtheta2]`;
/// the observation is float32 `[cos t1, sin t1, cos t2, sin t2, dt1, dt2]`.
#[derive(Clone, Debug)]
pub struct Acrobot {
    ep: Episode,
    obs_space: Space,
    act_space: Space,
    state: Option<[f64; 4]>,
    /// The state array is float32 (right after reset) rather than float64.
    state_f32: bool,
}

impl Default for Acrobot {
    fn default() -> Self {
        Self::new()
    }
}

/// gymnasium's `_dsdt` ("book" dynamics), term by term in Python's evaluation order.
#[inline]
fn dsdt(s: &[f64; 5]) -> [f64; 5] {
    let (m1, m2, l1, lc1, lc2, i1, i2) = (
        LINK_MASS_1,
        LINK_MASS_2,
        LINK_LENGTH_1,
        LINK_COM_POS_1,
        LINK_COM_POS_2,
        LINK_MOI,
        LINK_MOI,
    );
    let a = s[4];
    let (theta1, theta2, dtheta1, dtheta2) = (s[0], s[1], s[2], s[3]);
    // Python-float constants (powers of exact halves, so `**` is exact here).
    let lc1_2 = lc1 * lc1;
    let lc2_2 = lc2 * lc2;
    let l1_2 = l1 * l1;
    let cos_t2 = theta2.cos();
    let sin_t2 = theta2.sin();
    let d1 = m1 * lc1_2 + m2 * (l1_2 + lc2_2 + 2.0 * l1 * lc2 * cos_t2) + i1 + i2;
    let d2 = m2 * (lc2_2 + l1 * lc2 * cos_t2) + i2;
    let phi2 = m2 * lc2 * G * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -m2 * l1 * lc2 * pow2(dtheta2) * sin_t2
        - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin_t2
        + (m1 * lc1 + m2 * l1) * G * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * pow2(dtheta1) * sin_t2 - phi2)
        / (m2 * lc2_2 + i2 - pow2(d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0]
}

/// `y + h * k`, elementwise.
#[inline]
fn axpy(y: &[f64; 5], h: f64, k: &[f64; 5]) -> [f64; 5] {
    std::array::from_fn(|i| y[i] + h * k[i])
}

/// gymnasium's `rk4(derivs, y0, [0, dt])`: one classic Runge-Kutta step.
#[inline]
fn rk4(y0: [f64; 5]) -> [f64; 4] {
    let dt = DT - 0.0;
    let dt2 = dt / 2.0;
    let k1 = dsdt(&y0);
    let k2 = dsdt(&axpy(&y0, dt2, &k1));
    let k3 = dsdt(&axpy(&y0, dt2, &k2));
    let k4 = dsdt(&axpy(&y0, dt, &k3));
    let h = dt / 6.0;
    std::array::from_fn(|i| y0[i] + h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// gymnasium's `wrap(x, m, M)`: shifts by `M - m` until `m <= x <= M`. Values too
/// large for that loop (only reachable through `set_state`) are first brought
/// near the range with a remainder, and non-finite values are returned as they are
/// (gymnasium would loop forever on infinity).
#[inline]
fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    if !x.is_finite() {
        return x;
    }
    if x.abs() > 1e6 {
        x = m + (x - m).rem_euclid(diff);
    }
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

impl Acrobot {
    pub fn new() -> Self {
        let high = [1.0f32, 1.0, 1.0, 1.0, MAX_VEL_1 as f32, MAX_VEL_2 as f32];
        let low = high.map(|x| -x);
        Acrobot {
            ep: Episode::new("Acrobot-v1", 500),
            obs_space: f32_box(&low, &high),
            act_space: Space::Discrete { n: 3 },
            state: None,
            state_f32: false,
        }
    }

    fn obs(s: &[f64; 4]) -> Vec<f32> {
        // For a float32 state numpy evaluates cos/sin in float32 (its own SIMD
        // kernels, within an ulp); the float64 value rounded is used here.
        vec![
            s[0].cos() as f32,
            s[0].sin() as f32,
            s[1].cos() as f32,
            s[1].sin() as f32,
            s[2] as f32,
            s[3] as f32,
        ]
    }

    fn terminal(s: &[f64; 4]) -> bool {
        -s[0].cos() - (s[1] + s[0]).cos() > 1.0
    }
}

impl Env for Acrobot {
    native_env_accessors!();

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        let rng = self.ep.reset(seed);
        let s = [(); 4].map(|_| f64::from(rng.uniform(-0.1, 0.1) as f32));
        self.state = Some(s);
        self.state_f32 = true;
        Ok(Self::obs(&s))
    }

    fn step(&mut self, action: &Action) -> Result<Step> {
        self.ep.check_step(&self.act_space, action)?;
        let (Action::Discrete(a), Some(s)) = (action, self.state) else {
            return Err(self.ep.not_reset());
        };
        let torque = AVAIL_TORQUE[*a];
        let ns = rk4([s[0], s[1], s[2], s[3], torque]);
        let ns = [
            wrap(ns[0], -PI, PI),
            wrap(ns[1], -PI, PI),
            clip(ns[2], -MAX_VEL_1, MAX_VEL_1),
            clip(ns[3], -MAX_VEL_2, MAX_VEL_2),
        ];
        self.state = Some(ns);
        self.state_f32 = false;
        let terminated = Self::terminal(&ns);
        let reward = if terminated { 0.0 } else { -1.0 };
        Ok(self.ep.step_result(Self::obs(&ns), reward, terminated))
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
    fn wrap_is_gymnasiums_loop() {
        assert_eq!(wrap(3.0 * PI, -PI, PI), 3.0 * PI - 2.0 * PI);
        assert_eq!(wrap(-PI, -PI, PI), -PI);
        assert_eq!(wrap(PI, -PI, PI), PI);
        assert!(wrap(f64::INFINITY, -PI, PI).is_infinite());
        let w = wrap(1e300, -PI, PI);
        assert!((-PI..=PI).contains(&w));
    }

    #[test]
    fn terminal_when_tip_is_above_the_bar() {
        let mut env = Acrobot::new();
        env.reset(Some(0)).unwrap();
        // Both links pointing up: -cos(pi) - cos(0)... tip height 2 > 1.
        env.set_state(&[PI, 0.0, 0.0, 0.0]).unwrap();
        let s = env.step(&Action::Discrete(1)).unwrap();
        assert!(s.terminated);
        assert_eq!(s.reward, 0.0);
    }

    #[test]
    fn reset_state_is_float32() {
        let mut env = Acrobot::new();
        env.reset(Some(5)).unwrap();
        for x in env.state().unwrap() {
            assert_eq!(f64::from(x as f32), x);
        }
    }
}

//! Native Rust ports of gymnasium 1.4's classic-control tasks.
//!
//! Each reproduces gymnasium exactly from the same state and actions, and
//! `reset(Some(seed))` draws the same initial state as gymnasium does for that
//! seed (numpy's SeedSequence + PCG64, ported in [`np_random`]).
//!
//! The ports follow numpy 2's arithmetic, operation by operation: which values
//! are float32 and which float64 (NEP 50: a Python float meeting a float32
//! scalar becomes float32), and `x ** 2` as the C library's `pow`, which is not
//! always `x * x` (CartPole's `np.square` is). `set_state(s)` is gymnasium's
//! `env.unwrapped.state = np.array(s, dtype=<dtype of the current state>)`
//! (float64 when there is no state array yet); the time-limit counter is left
//! as it is. Step before reset is [`crate::EnvError::NotReset`], as gymnasium's
//! `OrderEnforcing` makes it.

/// The `Env` methods that every native env answers alike from its `ep`,
/// `obs_space` and `act_space` fields: `id`, the spaces, the time limit and
/// the backend name. Used inside each `impl Env`.
macro_rules! native_env_accessors {
    () => {
        fn id(&self) -> &str {
            self.ep.id
        }

        fn observation_space(&self) -> &crate::Space {
            &self.obs_space
        }

        fn action_space(&self) -> &crate::Space {
            &self.act_space
        }

        fn max_episode_steps(&self) -> Option<usize> {
            Some(self.ep.max_steps())
        }

        fn backend(&self) -> &'static str {
            "native"
        }
    };
}

mod acrobot;
mod cartpole;
mod mountain_car;
pub mod np_random;
mod pendulum;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use mountain_car::{MountainCar, MountainCarContinuous};
pub use pendulum::Pendulum;

use crate::{Action, EnvError, Result, Space, Step};
use np_random::Generator;

/// The native ids, in the order `told envs` lists them.
pub const IDS: &[&str] = &[
    "CartPole-v0",
    "CartPole-v1",
    "Pendulum-v1",
    "Acrobot-v1",
    "MountainCar-v0",
    "MountainCarContinuous-v0",
];

/// The native env for `id`, or None when `id` is not native.
pub fn make(id: &str) -> Option<Box<dyn crate::Env>> {
    Some(match id {
        "CartPole-v0" => Box::new(CartPole::v0()),
        "CartPole-v1" => Box::new(CartPole::v1()),
        "Pendulum-v1" => Box::new(Pendulum::new()),
        "Acrobot-v1" => Box::new(Acrobot::new()),
        "MountainCar-v0" => Box::new(MountainCar::new()),
        "MountainCarContinuous-v0" => Box::new(MountainCarContinuous::new()),
        _ => return None,
    })
}

/// What gymnasium's `Env` base class and its `TimeLimit` / `OrderEnforcing`
/// wrappers keep: the seeded generator and the elapsed-step counter.
#[derive(Clone, Debug)]
pub(crate) struct Episode {
    pub(crate) id: &'static str,
    max_steps: usize,
    /// None until the first reset (gymnasium's `OrderEnforcing`).
    elapsed: Option<usize>,
    /// None until first needed; then seeded from OS entropy unless a seed was given.
    rng: Option<Generator>,
}

impl Episode {
    pub(crate) fn new(id: &'static str, max_steps: usize) -> Self {
        Episode {
            id,
            max_steps,
            elapsed: None,
            rng: None,
        }
    }

    pub(crate) fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// `Env.reset(seed=...)`'s seeding and `TimeLimit.reset`: returns the
    /// generator to draw the initial state from.
    pub(crate) fn reset(&mut self, seed: Option<u64>) -> &mut Generator {
        self.elapsed = Some(0);
        if let Some(s) = seed {
            self.rng = Some(Generator::np_random(Some(s)));
        }
        self.rng.get_or_insert_with(|| Generator::np_random(None))
    }

    /// The error for stepping or reading the state before the first reset.
    pub(crate) fn not_reset(&self) -> EnvError {
        EnvError::NotReset {
            env: self.id.to_string(),
        }
    }

    /// Errors unless reset has been called.
    #[inline]
    pub(crate) fn check_reset(&self) -> Result<()> {
        match self.elapsed {
            Some(_) => Ok(()),
            None => Err(self.not_reset()),
        }
    }

    /// What `step` checks before it moves anything, in this order: that reset
    /// has been called, then that `action` belongs to `space`.
    #[inline]
    pub(crate) fn check_step(&self, space: &Space, action: &Action) -> Result<()> {
        self.check_reset()?;
        space.check_action(action).map_err(|e| e.for_env(self.id))
    }

    /// `TimeLimit.step`'s bookkeeping after a step: true when truncated.
    #[inline]
    pub(crate) fn tick(&mut self) -> bool {
        match &mut self.elapsed {
            Some(e) => {
                *e += 1;
                *e >= self.max_steps
            }
            None => false,
        }
    }

    /// The step's result, after [`Episode::tick`] has said whether it truncates.
    #[inline]
    pub(crate) fn step_result(&mut self, obs: Vec<f32>, reward: f64, terminated: bool) -> Step {
        let truncated = self.tick();
        Step {
            obs,
            reward,
            terminated,
            truncated,
        }
    }
}

/// `Env::state`: the state array as a vector, or NotReset before the first reset.
pub(crate) fn state_of<const N: usize>(ep: &Episode, state: Option<[f64; N]>) -> Result<Vec<f64>> {
    state.map(|s| s.to_vec()).ok_or_else(|| ep.not_reset())
}

/// `Env::set_state`'s `np.array(state, dtype=...)` for an `N`-element state:
/// another length is [`EnvError::BadState`]; with `float32` (the current state
/// array is float32) every value is rounded to float32.
pub(crate) fn parse_state<const N: usize>(
    ep: &Episode,
    state: &[f64],
    float32: bool,
) -> Result<[f64; N]> {
    let s: [f64; N] = state.try_into().map_err(|_| EnvError::BadState {
        env: ep.id.to_string(),
        expected: N,
        got: state.len(),
    })?;
    Ok(if float32 {
        s.map(|x| f64::from(x as f32))
    } else {
        s
    })
}

/// A box whose float32 bounds are given per element.
pub(crate) fn f32_box(low: &[f32], high: &[f32]) -> crate::Space {
    crate::Space::Box {
        low: low.iter().map(|&x| f64::from(x)).collect(),
        high: high.iter().map(|&x| f64::from(x)).collect(),
        shape: vec![low.len()],
    }
}

/// `np.clip` / `min(max(x, lo), hi)` on one value: NaN passes through.
#[inline]
pub(crate) fn clip<T: PartialOrd>(x: T, lo: T, hi: T) -> T {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

/// `x ** 2` on a numpy float64 scalar or Python float: the C library's
/// `pow(x, 2.0)`, which differs from `x * x` in the last bit for about one
/// value in a thousand. (The exponent goes through `black_box` so that the
/// compiler keeps the `pow` call instead of turning it into `x * x`.)
#[inline]
pub(crate) fn pow2(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

/// `x ** 2` on a numpy float32 scalar: the C library's `powf(x, 2.0f)`.
#[inline]
pub(crate) fn pow2_f32(x: f32) -> f32 {
    x.powf(std::hint::black_box(2.0))
}

/// Python's (and numpy's) float modulo: the result takes the divisor's sign.
#[inline]
pub(crate) fn py_mod(a: f64, b: f64) -> f64 {
    let m = a % b;
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) { m + b } else { m }
    } else {
        0.0f64.copysign(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Action, Env, Space};

    fn all() -> Vec<Box<dyn Env>> {
        IDS.iter().map(|id| make(id).unwrap()).collect()
    }

    #[test]
    fn make_knows_every_native_id_and_nothing_else() {
        for id in IDS {
            let env = make(id).unwrap_or_else(|| panic!("{id} missing"));
            assert_eq!(env.id(), *id);
            assert_eq!(env.backend(), "native");
        }
        assert!(make("CartPole-v2").is_none());
        assert!(make("gym:CartPole-v1").is_none());
    }

    #[test]
    fn time_limits_match_gymnasium_registry() {
        let want = [200, 500, 200, 500, 200, 999];
        for (env, n) in all().iter().zip(want) {
            assert_eq!(env.max_episode_steps(), Some(n), "{}", env.id());
        }
    }

    fn f32s(v: &[f32]) -> Vec<f64> {
        v.iter().map(|&x| f64::from(x)).collect()
    }

    #[test]
    fn spaces_are_gymnasium_exact() {
        // The float32 values gymnasium stores (printed by numpy: float(space.high[i])).
        let theta2 = (2.0 * (12.0 * 2.0 * std::f64::consts::PI / 360.0)) as f32;
        assert_eq!(f64::from(theta2), 0.41887903213500977);
        let cp_high = [4.8f32, f32::INFINITY, theta2, f32::INFINITY];
        let cp_low: Vec<f32> = cp_high.iter().map(|x| -x).collect();
        for id in ["CartPole-v0", "CartPole-v1"] {
            let env = make(id).unwrap();
            assert_eq!(
                env.observation_space(),
                &Space::Box {
                    low: f32s(&cp_low),
                    high: f32s(&cp_high),
                    shape: vec![4]
                }
            );
            assert_eq!(env.action_space(), &Space::Discrete { n: 2 });
        }
        let Space::Box { high, .. } = make("CartPole-v1").unwrap().observation_space().clone()
        else {
            panic!()
        };
        assert_eq!(high[0], 4.800000190734863);
        assert!(high[1].is_infinite());

        let env = make("Pendulum-v1").unwrap();
        assert_eq!(
            env.observation_space(),
            &Space::Box {
                low: vec![-1.0, -1.0, -8.0],
                high: vec![1.0, 1.0, 8.0],
                shape: vec![3]
            }
        );
        assert_eq!(
            env.action_space(),
            &Space::Box {
                low: vec![-2.0],
                high: vec![2.0],
                shape: vec![1]
            }
        );

        let env = make("Acrobot-v1").unwrap();
        let pi = std::f64::consts::PI;
        let hi = [1.0, 1.0, 1.0, 1.0, (4.0 * pi) as f32, (9.0 * pi) as f32];
        let lo: Vec<f32> = hi.iter().map(|x| -x).collect();
        assert_eq!(
            env.observation_space(),
            &Space::Box {
                low: f32s(&lo),
                high: f32s(&hi),
                shape: vec![6]
            }
        );
        let Space::Box { high, .. } = env.observation_space() else {
            panic!()
        };
        assert_eq!(high[4], 12.566370964050293);
        assert_eq!(high[5], 28.274333953857422);
        assert_eq!(env.action_space(), &Space::Discrete { n: 3 });

        let mc_low = f32s(&[-1.2, -0.07]);
        let mc_high = f32s(&[0.6, 0.07]);
        assert_eq!(mc_low, vec![-1.2000000476837158, -0.07000000029802322]);
        assert_eq!(mc_high, vec![0.6000000238418579, 0.07000000029802322]);
        let env = make("MountainCar-v0").unwrap();
        assert_eq!(
            env.observation_space(),
            &Space::Box {
                low: mc_low.clone(),
                high: mc_high.clone(),
                shape: vec![2]
            }
        );
        assert_eq!(env.action_space(), &Space::Discrete { n: 3 });
        let env = make("MountainCarContinuous-v0").unwrap();
        assert_eq!(
            env.observation_space(),
            &Space::Box {
                low: mc_low,
                high: mc_high,
                shape: vec![2]
            }
        );
        assert_eq!(
            env.action_space(),
            &Space::Box {
                low: vec![-1.0],
                high: vec![1.0],
                shape: vec![1]
            }
        );
    }

    fn a_valid_action(env: &dyn Env) -> Action {
        match env.action_space() {
            Space::Discrete { .. } => Action::Discrete(0),
            Space::Box { .. } => Action::Continuous(vec![0.0]),
        }
    }

    #[test]
    fn step_before_reset_is_not_reset() {
        for mut env in all() {
            let a = a_valid_action(env.as_ref());
            let err = env.step(&a).unwrap_err();
            assert!(
                matches!(&err, EnvError::NotReset { env: e } if e == env.id()),
                "{err:?}"
            );
            assert!(err.to_string().contains("before reset"), "{err}");
            assert!(matches!(env.state(), Err(EnvError::NotReset { .. })));
        }
    }

    #[test]
    fn bad_actions_name_env_and_space() {
        for mut env in all() {
            env.reset(Some(0)).unwrap();
            let before = env.state().unwrap();
            let bad: Vec<Action> = match env.action_space() {
                Space::Discrete { n } => vec![
                    Action::Discrete(*n),
                    Action::Discrete(usize::MAX),
                    Action::Continuous(vec![0.0]),
                ],
                Space::Box { .. } => vec![
                    Action::Discrete(0),
                    Action::Continuous(vec![]),
                    Action::Continuous(vec![0.0, 0.0]),
                ],
            };
            for a in bad {
                let err = env.step(&a).unwrap_err();
                let EnvError::BadActionFor {
                    env: name,
                    expected,
                    ..
                } = &err
                else {
                    panic!("{}: {a:?} gave {err:?}", env.id())
                };
                assert_eq!(name, env.id());
                assert_eq!(expected, &env.action_space().to_string());
                assert!(err.to_string().contains(env.id()), "{err}");
            }
            // A rejected action changes nothing.
            assert_eq!(env.state().unwrap(), before);
        }
    }

    #[test]
    fn state_round_trips_and_length_is_checked() {
        let lens = [4, 4, 2, 4, 2, 2];
        for (mut env, n) in all().into_iter().zip(lens) {
            env.reset(Some(3)).unwrap();
            let s = env.state().unwrap();
            assert_eq!(s.len(), n, "{}", env.id());
            // set_state(state()) is a no-op: the next step is the same.
            let a = a_valid_action(env.as_ref());
            let mut twin = make(env.id()).unwrap();
            twin.reset(Some(3)).unwrap();
            twin.set_state(&s).unwrap();
            assert_eq!(env.step(&a).unwrap(), twin.step(&a).unwrap());
            let s2 = env.state().unwrap();
            twin.set_state(&s2).unwrap();
            assert_eq!(twin.state().unwrap(), s2);
            assert_eq!(env.step(&a).unwrap(), twin.step(&a).unwrap());

            let err = env.set_state(&vec![0.0; n + 1]).unwrap_err();
            assert!(
                matches!(err, EnvError::BadState { expected, got, .. } if expected == n && got == n + 1),
                "{err:?}"
            );
            assert!(env.set_state(&[]).is_err());
        }
    }

    #[test]
    fn set_state_values_are_what_state_returns() {
        let mut env = make("CartPole-v1").unwrap();
        env.reset(Some(0)).unwrap();
        env.set_state(&[0.1, -0.2, 0.03, 0.4]).unwrap();
        assert_eq!(env.state().unwrap(), vec![0.1, -0.2, 0.03, 0.4]);
        let mut env = make("Pendulum-v1").unwrap();
        env.reset(Some(0)).unwrap();
        env.set_state(&[3.0, -1.5]).unwrap();
        assert_eq!(env.state().unwrap(), vec![3.0, -1.5]);
    }

    #[test]
    fn truncation_at_exactly_max_episode_steps() {
        for mut env in all() {
            let max = env.max_episode_steps().unwrap();
            env.reset(Some(7)).unwrap();
            let hold = env.state().unwrap();
            let a = a_valid_action(env.as_ref());
            for t in 1..=max + 2 {
                // Hold the system at its initial state so that it never terminates.
                env.set_state(&hold).unwrap();
                let step = env.step(&a).unwrap();
                assert!(!step.terminated, "{} step {t}", env.id());
                assert_eq!(step.truncated, t >= max, "{} step {t}", env.id());
            }
            env.reset(None).unwrap();
            env.set_state(&hold).unwrap();
            assert!(
                !env.step(&a).unwrap().truncated,
                "{}: reset restarts the clock",
                env.id()
            );
        }
    }

    #[test]
    fn reset_seed_reproduces_and_none_continues() {
        for mut env in all() {
            let a = env.reset(Some(11)).unwrap();
            let a2 = env.reset(None).unwrap();
            let b = env.reset(Some(11)).unwrap();
            let b2 = env.reset(None).unwrap();
            assert_eq!(a, b);
            assert_eq!(a2, b2);
            assert_ne!(a, a2, "{}", env.id());
            let mut fresh = make(env.id()).unwrap();
            assert_eq!(fresh.reset(Some(11)).unwrap(), a);
            // Never seeded: OS entropy, so two envs differ.
            let mut u1 = make(env.id()).unwrap();
            let mut u2 = make(env.id()).unwrap();
            assert_ne!(
                u1.reset(None).unwrap(),
                u2.reset(None).unwrap(),
                "{}",
                env.id()
            );
        }
    }

    #[test]
    fn reset_matches_numpy_for_known_seeds() {
        // gymnasium 1.4.0 / numpy 2.4.6: gym.make(id).reset(seed=42)[0]
        let mut env = make("CartPole-v1").unwrap();
        let obs = env.reset(Some(42)).unwrap();
        let want = [0.0273956f32, -0.00611216, 0.03585979, 0.0197368];
        for (a, b) in obs.iter().zip(want) {
            assert!((a - b).abs() < 1e-7, "{obs:?}");
        }
    }

    #[test]
    fn pow2_is_libm_pow_not_a_multiply() {
        // A value where pow(x, 2) and x * x differ in numpy (float32 case printed by numpy).
        let x = 2.9592059f32;
        assert_eq!(pow2_f32(x), 8.7569f32);
        assert_eq!(x * x, 8.756899f32);
    }

    #[test]
    fn py_mod_follows_python() {
        assert_eq!(py_mod(-1.0, 3.0), 2.0);
        assert_eq!(py_mod(1.0, -3.0), -2.0);
        assert_eq!(py_mod(-3.0, 3.0), 0.0);
        assert!(py_mod(-3.0, 3.0).is_sign_positive());
        assert!(py_mod(f64::NAN, 3.0).is_nan());
    }
}

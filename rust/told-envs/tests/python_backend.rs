//! The Python backend (gymnasium, dm_control) through `told_envs::make`, checked
//! against gymnasium and dm_control themselves (run in a Python subprocess).
//!
//! These tests need the told virtual environment (scripts/bootstrap.sh); they fail,
//! not skip, without it.
#![cfg(feature = "python")]

use std::io::Write;
use std::process::{Command, Stdio};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use told_envs::{Action, Env, EnvError, EnvOptions, Space, make};

fn env(id: &str) -> Box<dyn Env> {
    make(id, &EnvOptions::default()).unwrap_or_else(|e| panic!("make({id}): {e}"))
}

fn env_with(id: &str, opts: EnvOptions) -> Box<dyn Env> {
    make(id, &opts).unwrap_or_else(|e| panic!("make({id}): {e}"))
}

/// The told venv's python, for the oracle.
fn python() -> String {
    for var in ["VIRTUAL_ENV", "TOLD_VENV"] {
        if let Ok(v) = std::env::var(var) {
            let p = format!("{v}/bin/python");
            if std::path::Path::new(&p).exists() {
                return p;
            }
        }
    }
    env!("TOLD_ENVS_BUILD_PYTHON").to_string()
}

/// Runs gymnasium / dm_control directly: one job in, one JSON record out.
/// Observations are float32 bytes and rewards float64 bytes (hex), for exact comparison.
const ORACLE: &str = r#"
import json, struct, sys, warnings
import numpy as np

def h32(x):
    return np.ascontiguousarray(x, dtype="<f4").ravel().tobytes().hex()

def h64(r):
    return struct.pack("<d", float(r)).hex()

job = json.load(sys.stdin)
rec = {"resets": [], "steps": []}
if job["kind"] == "gym":
    import gymnasium
    env = gymnasium.make(job["id"], **job.get("kwargs", {}))
    discrete = isinstance(env.action_space, gymnasium.spaces.Discrete)
    obs, _ = env.reset(seed=job["seed"])
    rec["resets"].append(h32(obs))
    for a in job["actions"]:
        a = int(a) if discrete else np.array(a, dtype=np.float32)
        obs, r, te, tr, _ = env.step(a)
        rec["steps"].append([h32(obs), h64(r), bool(te), bool(tr)])
        if te or tr:
            obs, _ = env.reset()
            rec["resets"].append(h32(obs))
else:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from dm_control import suite
    env = suite.load(job["domain"], job["task"], task_kwargs={"random": job["seed"]})
    flat = lambda ts: np.concatenate([np.asarray(v, dtype=np.float32).ravel() for v in ts.observation.values()])
    rec["resets"].append(h32(flat(env.reset())))
    for a in job["actions"]:
        total = 0.0
        for _ in range(job["repeat"]):
            ts = env.step(np.array(a, dtype=np.float32).astype(np.float64))
            total += ts.reward
            if ts.last():
                break
        rec["steps"].append([h32(flat(ts)), h64(total), bool(ts.last() and ts.discount == 0), bool(ts.last() and ts.discount > 0)])
        if ts.last():
            break
print(json.dumps(rec))
"#;

fn oracle(job: Value) -> Value {
    let mut child = Command::new(python())
        .args(["-c", ORACLE])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the oracle python");
    child.stdin.take().unwrap().write_all(job.to_string().as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "oracle failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("oracle output")
}

fn hex_bytes(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

fn hex_f32s(v: &Value) -> Vec<f32> {
    hex_bytes(v.as_str().unwrap()).chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()
}

fn hex_f64(v: &Value) -> f64 {
    f64::from_le_bytes(hex_bytes(v.as_str().unwrap()).try_into().unwrap())
}

/// Random actions for `space`; continuous ones reach 20% past the bounds (the env clips).
fn actions(space: &Space, n: usize, seed: u64) -> Vec<Action> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| match space {
            Space::Discrete { n } => Action::Discrete(rng.random_range(0..*n)),
            Space::Box { low, high, .. } => Action::Continuous(
                low.iter()
                    .zip(high)
                    .map(|(l, h)| {
                        let w = 0.2 * (h - l);
                        rng.random_range((l - w) as f32..(h + w) as f32)
                    })
                    .collect(),
            ),
        })
        .collect()
}

fn actions_json(acts: &[Action]) -> Value {
    Value::Array(
        acts.iter()
            .map(|a| match a {
                Action::Discrete(i) => json!(i),
                // f32 -> f64 is exact, and f64 round-trips through JSON text
                Action::Continuous(v) => json!(v.iter().map(|x| f64::from(*x)).collect::<Vec<_>>()),
            })
            .collect(),
    )
}

/// One record in the oracle's format: reset obs, then per step (obs, reward, terminated, truncated).
#[derive(Debug, PartialEq)]
struct Rollout {
    resets: Vec<Vec<f32>>,
    steps: Vec<(Vec<f32>, f64, bool, bool)>,
}

/// `reset(Some(seed))`, then the actions, resetting with `reset(None)` at each episode end.
fn rollout(env: &mut dyn Env, seed: u64, acts: &[Action]) -> Rollout {
    let mut r = Rollout { resets: vec![env.reset(Some(seed)).unwrap()], steps: vec![] };
    for a in acts {
        let s = env.step(a).unwrap();
        let done = s.terminated || s.truncated;
        r.steps.push((s.obs, s.reward, s.terminated, s.truncated));
        if done {
            r.resets.push(env.reset(None).unwrap());
        }
    }
    r
}

fn from_oracle(v: &Value) -> Rollout {
    Rollout {
        resets: v["resets"].as_array().unwrap().iter().map(hex_f32s).collect(),
        steps: v["steps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| (hex_f32s(&s[0]), hex_f64(&s[1]), s[2].as_bool().unwrap(), s[3].as_bool().unwrap()))
            .collect(),
    }
}

fn assert_same(a: &Rollout, b: &Rollout, what: &str) {
    assert_eq!(a.resets.len(), b.resets.len(), "{what}: number of episodes");
    assert_eq!(a.steps.len(), b.steps.len(), "{what}: number of steps");
    for (i, (x, y)) in a.resets.iter().zip(&b.resets).enumerate() {
        assert_eq!(x, y, "{what}: reset obs of episode {i}");
    }
    for (i, (x, y)) in a.steps.iter().zip(&b.steps).enumerate() {
        assert_eq!(x, y, "{what}: step {i}");
    }
}

// ---------------------------------------------------------------------------
// gymnasium

#[test]
fn gym_spaces_and_time_limits() {
    let e = env("BipedalWalker-v3");
    assert_eq!(e.backend(), "gymnasium");
    assert_eq!(e.id(), "BipedalWalker-v3");
    assert!(matches!(e.observation_space(), Space::Box { shape, .. } if shape == &[24]));
    assert_eq!(e.action_space(), &Space::uniform_box(-1.0, 1.0, &[4]));
    assert_eq!(e.max_episode_steps(), Some(1600));

    let e = env("LunarLander-v3");
    assert!(matches!(e.observation_space(), Space::Box { shape, .. } if shape == &[8]));
    assert_eq!(e.action_space(), &Space::Discrete { n: 4 });
    assert_eq!(e.max_episode_steps(), Some(1000));

    let e = env("gym:LunarLanderContinuous-v3");
    assert_eq!(e.id(), "LunarLanderContinuous-v3");
    assert!(matches!(e.observation_space(), Space::Box { shape, .. } if shape == &[8]));
    assert_eq!(e.action_space(), &Space::uniform_box(-1.0, 1.0, &[2]));
    assert_eq!(e.max_episode_steps(), Some(1000));

    // any gymnasium id, with its float32 bounds exactly (CartPole's: 4.8 as f32, inf)
    let e = env("gym:CartPole-v1");
    assert_eq!(e.id(), "gym:CartPole-v1");
    assert_eq!(e.max_episode_steps(), Some(500));
    let Space::Box { high, .. } = e.observation_space() else { panic!("box") };
    assert_eq!(high[1], f64::INFINITY);
    assert_eq!(high[0], f64::from(4.8f32));
}

#[test]
fn gym_seeded_rollouts_match_gymnasium() {
    for (id, n) in [("BipedalWalker-v3", 1700), ("LunarLander-v3", 1200), ("LunarLanderContinuous-v3", 1200)] {
        let mut a = env(id);
        let mut b = env(id);
        let acts = actions(a.action_space(), n, 7);
        let ra = rollout(a.as_mut(), 42, &acts);
        let rb = rollout(b.as_mut(), 42, &acts);
        assert_same(&ra, &rb, &format!("{id}: two envs, seed 42"));
        let want = from_oracle(&oracle(json!({"kind": "gym", "id": id, "seed": 42, "actions": actions_json(&acts)})));
        assert_same(&ra, &want, &format!("{id}: vs gymnasium, seed 42"));
        assert!(ra.resets.len() >= 2, "{id}: the rollout should span episodes (reset(None) continues the stream)");

        // a different seed gives a different episode; the same seed again the same one
        let other = a.reset(Some(43)).unwrap();
        assert_ne!(other, ra.resets[0], "{id}: seed 43 vs 42");
        assert_eq!(a.reset(Some(42)).unwrap(), ra.resets[0], "{id}: reseeding an used env");
    }
}

#[test]
fn gym_kwargs_and_truncation() {
    let mut kwargs = serde_json::Map::new();
    kwargs.insert("max_episode_steps".into(), json!(30));
    let mut e = env_with("gym:LunarLander-v3", EnvOptions { gym_kwargs: Some(kwargs.clone()), action_repeat: None });
    assert_eq!(e.max_episode_steps(), Some(30));
    e.reset(Some(0)).unwrap();
    // action 0 (noop) for 30 steps: the lander is still falling, so the end is the time limit
    for t in 1..=30 {
        let s = e.step(&Action::Discrete(0)).unwrap();
        assert!(!s.terminated, "step {t}");
        assert_eq!(s.truncated, t == 30, "step {t}");
    }
    let want = oracle(json!({"kind": "gym", "id": "LunarLander-v3", "kwargs": kwargs, "seed": 0, "actions": vec![0; 30]}));
    assert_eq!(want["steps"][29][3], json!(true));
    assert_eq!(want["steps"][29][2], json!(false));
}

#[test]
fn gym_bad_actions_are_errors() {
    let mut e = env("LunarLander-v3");
    assert!(matches!(e.step(&Action::Discrete(0)), Err(EnvError::NotReset { .. })));
    e.reset(Some(1)).unwrap();
    for bad in [Action::Discrete(4), Action::Continuous(vec![0.0, 0.0])] {
        let err = e.step(&bad).expect_err("bad action");
        assert!(matches!(err, EnvError::BadActionFor { .. }), "{err}");
        assert!(err.to_string().contains("Discrete(4)"), "{err}");
    }
    let mut e = env("BipedalWalker-v3");
    e.reset(Some(1)).unwrap();
    for bad in [Action::Discrete(1), Action::Continuous(vec![0.0; 3])] {
        let err = e.step(&bad).expect_err("bad action");
        assert!(matches!(err, EnvError::BadActionFor { .. }), "{err}");
        assert!(err.to_string().contains("Box(-1, 1, (4,))"), "{err}");
    }
    // the env still works after the errors
    assert!(e.step(&Action::Continuous(vec![0.0; 4])).is_ok());
}

#[test]
fn gym_state() {
    let mut e = env("BipedalWalker-v3");
    e.reset(Some(0)).unwrap();
    assert!(matches!(e.state(), Err(EnvError::Unsupported { .. })));
    assert!(matches!(e.set_state(&[0.0; 4]), Err(EnvError::Unsupported { .. })));

    let mut e = env("gym:CartPole-v1");
    assert!(matches!(e.state(), Err(EnvError::NotReset { .. })));
    let obs = e.reset(Some(3)).unwrap();
    let s = e.state().unwrap();
    assert_eq!(s.len(), 4);
    assert_eq!(s.iter().map(|x| *x as f32).collect::<Vec<_>>(), obs);
    let s1 = e.step(&Action::Discrete(1)).unwrap();
    e.set_state(&s).unwrap();
    assert_eq!(e.state().unwrap(), s);
    let s2 = e.step(&Action::Discrete(1)).unwrap();
    assert_eq!(s1.obs, s2.obs);
    assert!(matches!(e.set_state(&[0.0; 3]), Err(EnvError::BadState { expected: 4, got: 3, .. })));
}

#[test]
fn gym_python_errors_do_not_panic() {
    let err = make("gym:NoSuchEnv-v0", &EnvOptions::default()).err().expect("unknown gymnasium id");
    assert!(matches!(err, EnvError::Python(_)), "{err}");
    assert!(err.to_string().contains("NoSuchEnv"), "{err}");
    let mut kwargs = serde_json::Map::new();
    kwargs.insert("no_such_kwarg".into(), json!(1));
    let err = make("gym:CartPole-v1", &EnvOptions { gym_kwargs: Some(kwargs), action_repeat: None }).err().expect("bad kwarg");
    assert!(matches!(err, EnvError::Python(_)), "{err}");
    assert!(err.to_string().contains("no_such_kwarg"), "{err}");
}

// ---------------------------------------------------------------------------
// dm_control

#[test]
fn dmc_dog_run_spaces_and_full_episode() {
    let mut e = env("dmc:dog-run");
    assert_eq!(e.backend(), "dm_control");
    assert_eq!(e.id(), "dmc:dog-run");
    assert_eq!(e.observation_space().flat_dim(), 223);
    assert_eq!(e.action_space(), &Space::uniform_box(-1.0, 1.0, &[38]));
    assert_eq!(e.max_episode_steps(), Some(500));
    assert!(matches!(e.step(&Action::Continuous(vec![0.0; 38])), Err(EnvError::NotReset { .. })));

    let obs = e.reset(Some(1)).unwrap();
    assert_eq!(obs.len(), 223);
    let acts = actions(e.action_space(), 500, 3);
    let mut ret = 0.0;
    for (t, a) in acts.iter().enumerate() {
        let s = e.step(a).unwrap();
        assert_eq!(s.obs.len(), 223);
        assert!(s.obs.iter().all(|x| x.is_finite()));
        assert!((0.0..=2.0).contains(&s.reward), "reward {} (two steps of [0, 1])", s.reward);
        ret += s.reward;
        assert!(!s.terminated, "dog-run never terminates (step {t})");
        assert_eq!(s.truncated, t == 499, "truncated exactly at agent step 500 (step {t})");
    }
    assert!(ret.is_finite());
    assert!(matches!(e.step(&acts[0]), Err(EnvError::NotReset { .. })), "a step after the end needs a reset");

    for bad in [Action::Discrete(0), Action::Continuous(vec![0.0; 37])] {
        let err = e.step(&bad).expect_err("bad action");
        assert!(matches!(err, EnvError::BadActionFor { .. }), "{err}");
    }

    // physics state round trip
    e.reset(Some(2)).unwrap();
    let s0 = e.state().unwrap();
    let a = e.step(&acts[0]).unwrap();
    e.set_state(&s0).unwrap();
    assert_eq!(e.state().unwrap(), s0);
    let b = e.step(&acts[0]).unwrap();
    for (x, y) in a.obs.iter().zip(&b.obs) {
        assert!((x - y).abs() <= 1e-3 * (1.0 + x.abs()), "{x} vs {y}");
    }
    assert!(matches!(e.set_state(&s0[1..]), Err(EnvError::BadState { .. })));
}

#[test]
fn dmc_seeds_match_dm_control() {
    let mut a = env("dmc:dog-run");
    let mut b = env("dmc:dog-run");
    let acts = actions(a.action_space(), 25, 11);
    // b first runs another episode: reseeding must not depend on the history
    rollout(b.as_mut(), 5, &acts[..10]);
    let ra = rollout(a.as_mut(), 9, &acts);
    let rb = rollout(b.as_mut(), 9, &acts);
    assert_same(&ra, &rb, "dog-run: two envs, seed 9");
    let want = from_oracle(&oracle(
        json!({"kind": "dmc", "domain": "dog", "task": "run", "seed": 9, "repeat": 2, "actions": actions_json(&acts)}),
    ));
    assert_same(&ra, &want, "dog-run vs suite.load(task_kwargs={'random': 9})");
    assert_ne!(a.reset(Some(10)).unwrap(), ra.resets[0], "seed 10 vs 9");
    assert!(matches!(a.reset(Some(1 << 40)), Err(EnvError::BadOption { .. })));
}

#[test]
fn dmc_action_repeat_is_configurable() {
    let opts = |r| EnvOptions { action_repeat: Some(r), gym_kwargs: None };
    let e = env_with("dmc:dog-run", opts(4));
    assert_eq!(e.max_episode_steps(), Some(250));

    // cartpole is cheap: a whole episode with repeat 3 ends at ceil(1000 / 3) = 334, truncated
    let mut e = env_with("dmc:cartpole-balance", opts(3));
    assert_eq!(e.max_episode_steps(), Some(334));
    let acts = actions(e.action_space(), 334, 5);
    let r = rollout(e.as_mut(), 4, &acts);
    let last = r.steps.last().unwrap();
    assert!(!last.2 && last.3, "the time limit ends it, truncated");
    assert!(r.steps[..333].iter().all(|s| !s.2 && !s.3));
    let want = from_oracle(&oracle(
        json!({"kind": "dmc", "domain": "cartpole", "task": "balance", "seed": 4, "repeat": 3, "actions": actions_json(&acts)}),
    ));
    assert_eq!(r.resets[0], want.resets[0]);
    assert_eq!(r.steps, want.steps, "repeat 3 vs dm_control stepped 3 times, rewards summed");

    assert!(matches!(make("dmc:dog-run", &opts(0)), Err(EnvError::BadOption { .. })));
    assert!(matches!(make("gym:CartPole-v1", &opts(2)), Err(EnvError::BadOption { .. })));
}

#[test]
fn dmc_unknown_tasks() {
    let err = make("dmc:dog-rn", &EnvOptions::default()).err().expect("unknown task");
    assert!(matches!(err, EnvError::UnknownId { .. }), "{err}");
    assert!(err.to_string().contains("run"), "lists the domain's tasks: {err}");
    let err = make("dmc:nodomain-run", &EnvOptions::default()).err().expect("unknown domain");
    assert!(err.to_string().contains("no domain 'nodomain'"), "{err}");
    let err = make("dmc:dog", &EnvOptions::default()).err().expect("no task");
    assert!(matches!(err, EnvError::UnknownId { .. }), "{err}");
}

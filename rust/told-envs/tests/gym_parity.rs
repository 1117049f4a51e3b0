//! Parity of the native classic-control envs with real gymnasium 1.4, checked live.
//!
//! Each test builds a request (seeds, actions and states picked here from a
//! seeded RNG), runs it through `tests/gym_parity_oracle.py` in the project's
//! Python (`$TOLD_VENV`, else `$VIRTUAL_ENV`, else `python3`), runs the same
//! request through the native envs, and compares every observation and state
//! (to 1e-6, relative above 1), every reward (1e-6) and every `terminated` /
//! `truncated` flag (exactly). Python floats come back as float64 bit patterns.
//!
//! Without Python or gymnasium these tests fail, naming `scripts/bootstrap.sh`.
//! With `TOLD_PARITY_EXACT=1` every value must also be bit-identical.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use told_envs::{Action, Env, Space, native};

const BOOTSTRAP_HINT: &str = "run `scripts/bootstrap.sh` and then `eval \"$(scripts/bootstrap.sh --env)\"` \
     (or set TOLD_VENV to a virtual environment with gymnasium 1.4.0 and numpy 2)";

// ---------------------------------------------------------------------------
// The oracle process.


fn oracle_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/gym_parity_oracle.py")
}

/// Runs the oracle on `req` with the interpreter `py`.
fn run_oracle_with(py: &Path, req: &Value) -> Result<Value, String> {
    let v = told_envs::pyscript::run_json(py, &[], &oracle_script(), req, "gymnasium oracle", BOOTSTRAP_HINT)?;
    let gym_version = v["versions"]["gymnasium"].as_str().unwrap_or("?");
    if !gym_version.starts_with("1.4.") {
        return Err(format!(
            "the oracle's Python has gymnasium {gym_version}, the native envs follow gymnasium 1.4.0; {BOOTSTRAP_HINT}"
        ));
    }
    Ok(v)
}

fn oracle(req: &Value) -> Value {
    match run_oracle_with(&told_envs::pyscript::project_python(), req) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    }
}

fn f64_bits(v: &Value) -> f64 {
    f64::from_bits(
        v.as_u64()
            .unwrap_or_else(|| panic!("expected float bits, got {v}")),
    )
}

fn f64_list(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected a list, got {v}"))
        .iter()
        .map(f64_bits)
        .collect()
}

// ---------------------------------------------------------------------------
// Requests: runs of steps, executed the same way on both sides.

#[derive(Clone, Debug)]
struct StepCmd {
    a: Action,
    s: Option<Vec<f64>>,
}

#[derive(Clone, Debug)]
struct Run {
    id: &'static str,
    seed: Option<u64>,
    extra_after_end: usize,
    steps: Vec<StepCmd>,
}

fn action_json(a: &Action) -> Value {
    match a {
        Action::Discrete(i) => json!(i),
        Action::Continuous(v) => json!(v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>()),
    }
}

fn runs_json(runs: &[Run]) -> Value {
    Value::Array(
        runs.iter()
            .map(|r| {
                let steps: Vec<Value> = r
                    .steps
                    .iter()
                    .map(|s| match &s.s {
                        Some(st) => json!({"a": action_json(&s.a), "s": st}),
                        None => json!({"a": action_json(&s.a)}),
                    })
                    .collect();
                json!({"id": r.id, "seed": r.seed, "extra_after_end": r.extra_after_end, "steps": steps})
            })
            .collect(),
    )
}

#[derive(Clone, Debug, PartialEq)]
enum Rec {
    Reset {
        obs: Vec<f64>,
        state: Vec<f64>,
    },
    Step {
        obs: Vec<f64>,
        r: f64,
        term: bool,
        trunc: bool,
        state: Vec<f64>,
    },
}

fn obs64(obs: &[f32]) -> Vec<f64> {
    obs.iter().map(|&x| f64::from(x)).collect()
}

/// The oracle's semantics, on the native envs (one env per id, kept across runs).
fn run_native(runs: &[Run]) -> Vec<Vec<Rec>> {
    let mut envs: HashMap<&str, Box<dyn Env>> = HashMap::new();
    runs.iter()
        .map(|run| {
            let env = envs
                .entry(run.id)
                .or_insert_with(|| native::make(run.id).unwrap());
            let mut recs = Vec::new();
            let obs = env.reset(run.seed).unwrap();
            recs.push(Rec::Reset {
                obs: obs64(&obs),
                state: env.state().unwrap(),
            });
            let mut pending: Option<usize> = None;
            for st in &run.steps {
                if let Some(s) = &st.s {
                    env.set_state(s).unwrap();
                }
                let step = env
                    .step(&st.a)
                    .unwrap_or_else(|e| panic!("{}: {e}", run.id));
                recs.push(Rec::Step {
                    obs: obs64(&step.obs),
                    r: step.reward,
                    term: step.terminated,
                    trunc: step.truncated,
                    state: env.state().unwrap(),
                });
                if pending.is_none() && (step.terminated || step.truncated) {
                    pending = Some(run.extra_after_end);
                }
                match pending {
                    Some(0) => {
                        let obs = env.reset(None).unwrap();
                        recs.push(Rec::Reset {
                            obs: obs64(&obs),
                            state: env.state().unwrap(),
                        });
                        pending = None;
                    }
                    Some(n) => pending = Some(n - 1),
                    None => {}
                }
            }
            recs
        })
        .collect()
}

fn parse_runs(v: &Value) -> Vec<Vec<Rec>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|run| {
            run.as_array()
                .unwrap()
                .iter()
                .map(|r| match r["k"].as_str() {
                    Some("reset") => Rec::Reset {
                        obs: f64_list(&r["obs"]),
                        state: f64_list(&r["state"]),
                    },
                    Some("step") => Rec::Step {
                        obs: f64_list(&r["obs"]),
                        r: f64_bits(&r["r"]),
                        term: r["term"].as_bool().unwrap(),
                        trunc: r["trunc"].as_bool().unwrap(),
                        state: f64_list(&r["state"]),
                    },
                    other => panic!("unknown record kind {other:?}"),
                })
                .collect()
        })
        .collect()
}

// ---------------------------------------------------------------------------
// Comparison.

/// `TOLD_PARITY_EXACT=1` demands bit-identical values (true on x86-64 Linux with
/// numpy's wheels, where numpy and Rust share glibc's libm; the default 1e-6
/// leaves room for platforms whose numpy brings its own sin/cos).
fn strict() -> bool {
    std::env::var("TOLD_PARITY_EXACT").is_ok_and(|v| v == "1")
}

fn close(ours: f64, theirs: f64) -> bool {
    ours == theirs
        || (ours.is_nan() && theirs.is_nan())
        || (ours - theirs).abs() <= 1e-6 * theirs.abs().max(1.0)
}

#[derive(Default)]
struct Tally {
    values: usize,
    bit_exact: usize,
    flags: usize,
    records: usize,
}

impl Tally {
    fn values(&mut self, what: &str, ours: &[f64], theirs: &[f64], ctx: &dyn Fn() -> String) {
        assert_eq!(
            ours.len(),
            theirs.len(),
            "{what} length: ours {ours:?}, gymnasium {theirs:?}\n{}",
            ctx()
        );
        for (i, (&a, &b)) in ours.iter().zip(theirs).enumerate() {
            assert!(
                close(a, b),
                "{what}[{i}]: ours {a:e}, gymnasium {b:e} (diff {:e})\n{}",
                a - b,
                ctx()
            );
            if strict() {
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "TOLD_PARITY_EXACT: {what}[{i}] not bit-identical: ours {a:?}, gymnasium {b:?}\n{}",
                    ctx()
                );
            }
            self.values += 1;
            self.bit_exact += usize::from(a.to_bits() == b.to_bits());
        }
    }

    fn report(&self, what: &str) {
        eprintln!(
            "{what}: {} records, {} flags equal, {} values within 1e-6, of which {} bit-identical",
            self.records, self.flags, self.values, self.bit_exact
        );
    }
}

fn compare_runs(runs: &[Run], ours: &[Vec<Rec>], theirs: &[Vec<Rec>]) -> Tally {
    assert_eq!(ours.len(), theirs.len());
    let mut t = Tally::default();
    for (ri, ((run, o), g)) in runs.iter().zip(ours).zip(theirs).enumerate() {
        for (k, (a, b)) in o.iter().zip(g).enumerate() {
            let ctx = || {
                let lo = k.saturating_sub(3);
                format!(
                    "{} run {ri} (seed {:?}), record {k}:\n ours:      {a:?}\n gymnasium: {b:?}\n previous (ours): {:?}",
                    run.id,
                    run.seed,
                    &o[lo..k]
                )
            };
            t.records += 1;
            match (a, b) {
                (Rec::Reset { obs: oa, state: sa }, Rec::Reset { obs: ob, state: sb }) => {
                    t.values("reset obs", oa, ob, &ctx);
                    t.values("reset state", sa, sb, &ctx);
                }
                (
                    Rec::Step {
                        obs: oa,
                        r: ra,
                        term: ta,
                        trunc: ua,
                        state: sa,
                    },
                    Rec::Step {
                        obs: ob,
                        r: rb,
                        term: tb,
                        trunc: ub,
                        state: sb,
                    },
                ) => {
                    assert_eq!(ta, tb, "terminated differs\n{}", ctx());
                    assert_eq!(ua, ub, "truncated differs\n{}", ctx());
                    t.flags += 2;
                    t.values("obs", oa, ob, &ctx);
                    t.values("reward", &[*ra], &[*rb], &ctx);
                    t.values("state", sa, sb, &ctx);
                }
                _ => panic!(
                    "record kinds differ (one side reset, the other stepped)\n{}",
                    ctx()
                ),
            }
        }
        assert_eq!(
            o.len(),
            g.len(),
            "{} run {ri}: {} records here, {} in gymnasium",
            run.id,
            o.len(),
            g.len()
        );
    }
    t
}

// ---------------------------------------------------------------------------
// What to ask: actions and states, including out-of-bounds actions and
// states at or near each task's thresholds.

const SEEDS: &[u64] = &[0, 1, 42, (1 << 32) + 7, u64::MAX, 123_456_789];
const CARTPOLE_THETA: f64 = 12.0 * 2.0 * PI / 360.0;

fn random_action(id: &str, rng: &mut ChaCha8Rng) -> Action {
    match id {
        "CartPole-v0" | "CartPole-v1" => Action::Discrete(rng.random_range(0..2)),
        "Acrobot-v1" | "MountainCar-v0" => Action::Discrete(rng.random_range(0..3)),
        "Pendulum-v1" => Action::Continuous(vec![if rng.random_bool(0.15) {
            [5.0, -5.0, 2.0, -2.0, 0.0, 2.000_000_2, -3.5, 1e6][rng.random_range(0..8)]
        } else {
            rng.random_range(-2.5f32..2.5)
        }]),
        "MountainCarContinuous-v0" => Action::Continuous(vec![if rng.random_bool(0.15) {
            [
                1.0,
                -1.0,
                5.0,
                -5.0,
                0.0,
                1.000_000_1,
                -0.999_999_94,
                -1.000_000_1,
            ][rng.random_range(0..8)]
        } else {
            rng.random_range(-1.2f32..1.2)
        }]),
        _ => unreachable!("{id}"),
    }
}

/// A state for `set_state`: near a threshold, exactly on one, or anywhere plausible.
fn edge_state(id: &str, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut u = |lo: f64, hi: f64| rng.random_range(lo..hi);
    match id {
        "CartPole-v0" | "CartPole-v1" => match u(0.0, 5.0) as u32 {
            0 => {
                let exact = [
                    [2.4, 0.0, 0.0, 0.0],
                    [-2.4, 0.0, 0.0, 0.0],
                    [0.0, 0.0, CARTPOLE_THETA, 0.0],
                    [0.0, 0.0, -CARTPOLE_THETA, 0.0],
                    [2.4, 1e-12, 0.0, 0.0],
                ];
                exact[(u(0.0, 5.0) as usize).min(4)].to_vec()
            }
            1 => {
                let (x, xd, th, thd) = (
                    2.4 + u(-0.03, 0.03),
                    u(-1.5, 1.5),
                    u(-0.2, 0.2),
                    u(-2.0, 2.0),
                );
                let sign = if xd > 0.0 { 1.0 } else { -1.0 };
                vec![sign * x, xd, th, thd]
            }
            2 => {
                let (x, xd, th, thd) = (
                    u(-2.0, 2.0),
                    u(-1.0, 1.0),
                    CARTPOLE_THETA + u(-0.02, 0.02),
                    u(-1.0, 1.0),
                );
                let sign = if thd > 0.0 { 1.0 } else { -1.0 };
                vec![x, xd, sign * th, thd]
            }
            _ => vec![u(-3.0, 3.0), u(-3.0, 3.0), u(-0.5, 0.5), u(-3.0, 3.0)],
        },
        "Pendulum-v1" => match u(0.0, 4.0) as u32 {
            0 => vec![
                [PI, -PI, 3.0 * PI, 0.0][(u(0.0, 4.0) as usize).min(3)],
                u(-1.0, 1.0),
            ],
            1 => {
                let s = if u(0.0, 1.0) < 0.5 { 1.0 } else { -1.0 };
                vec![s * PI + u(-1e-3, 1e-3), u(-8.5, 8.5)]
            }
            2 => {
                let s = if u(0.0, 1.0) < 0.5 { 1.0 } else { -1.0 };
                vec![u(-4.0, 4.0), s * (8.0 + u(-0.3, 0.3))]
            }
            _ => vec![u(-10.0, 10.0), u(-10.0, 10.0)],
        },
        "Acrobot-v1" => match u(0.0, 4.0) as u32 {
            0 | 1 => {
                // Tip height -cos(t1) - cos(t1 + t2) close to the bar at 1.0.
                let t1 = u(PI / 2.0 + 0.1, 1.5 * PI - 0.1);
                let t2 = (-1.0 - t1.cos()).acos() - t1 + u(-0.05, 0.05);
                let t1 = if t1 > PI { t1 - 2.0 * PI } else { t1 };
                vec![t1, t2, u(-0.5, 0.5), u(-0.5, 0.5)]
            }
            2 => vec![u(-7.0, 7.0), u(-7.0, 7.0), u(-14.0, 14.0), u(-30.0, 30.0)],
            _ => vec![u(-PI, PI), u(-PI, PI), u(-4.0, 4.0), u(-9.0, 9.0)],
        },
        "MountainCar-v0" | "MountainCarContinuous-v0" => {
            let goal = if id == "MountainCar-v0" { 0.5 } else { 0.45 };
            match u(0.0, 5.0) as u32 {
                0 => vec![goal + u(-0.06, 0.02), u(-0.01, 0.02)],
                1 => vec![u(-1.21, -1.15), u(-0.07, 0.0)],
                2 => {
                    let exact = [
                        [-1.2, -0.07],
                        [0.6, 0.07],
                        [-1.2, 0.0],
                        [goal, 0.0],
                        [f64::from(-1.2f32), -0.01],
                        [0.6 - 0.07, 0.07],
                    ];
                    exact[(u(0.0, 6.0) as usize).min(5)].to_vec()
                }
                3 => {
                    let s = if u(0.0, 1.0) < 0.5 { 1.0 } else { -1.0 };
                    vec![u(-1.2, 0.6), s * (0.07 + u(-0.005, 0.005))]
                }
                _ => vec![u(-1.3, 0.7), u(-0.08, 0.08)],
            }
        }
        _ => unreachable!("{id}"),
    }
}

/// A state that ends the episode on the next step.
fn terminal_state(id: &str) -> Option<Vec<f64>> {
    match id {
        "CartPole-v0" | "CartPole-v1" => Some(vec![0.0, 0.0, 0.3, 0.0]),
        "Acrobot-v1" => Some(vec![PI, 0.0, 0.0, 0.0]),
        "MountainCar-v0" => Some(vec![0.55, 0.03]),
        "MountainCarContinuous-v0" => Some(vec![0.5, 0.03]),
        _ => None,
    }
}

/// A calm state that does not end the episode on the next step.
fn calm_state(id: &str, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut u = |lo: f64, hi: f64| rng.random_range(lo..hi);
    match id {
        "CartPole-v0" | "CartPole-v1" => vec![
            u(-0.05, 0.05),
            u(-0.05, 0.05),
            u(-0.05, 0.05),
            u(-0.05, 0.05),
        ],
        "Pendulum-v1" => vec![u(-PI, PI), u(-1.0, 1.0)],
        "Acrobot-v1" => vec![u(-0.1, 0.1), u(-0.1, 0.1), u(-0.1, 0.1), u(-0.1, 0.1)],
        _ => vec![u(-0.6, -0.4), 0.0],
    }
}

fn steps_per_run(id: &str) -> usize {
    match id {
        "CartPole-v0" | "CartPole-v1" => 900,
        "Pendulum-v1" => 500,
        "Acrobot-v1" => 600,
        "MountainCar-v0" => 450,
        _ => 1100,
    }
}

/// Random rollouts from each seed, one continuing the stream unseeded, with
/// the occasional edge state mid-episode, and one "held" episode per task that
/// reaches the time limit (and, where the task can end, terminates on its last step).
fn rollout_runs(id: &'static str, rng: &mut ChaCha8Rng) -> Vec<Run> {
    let mut runs = Vec::new();
    let mut seeds: Vec<Option<u64>> = SEEDS.iter().map(|&s| Some(s)).collect();
    seeds.insert(2, None);
    for seed in seeds {
        let steps = (0..steps_per_run(id))
            .map(|_| StepCmd {
                a: random_action(id, rng),
                s: rng.random_bool(0.015).then(|| edge_state(id, rng)),
            })
            .collect();
        let extra_after_end = [0, 0, 1, 3][rng.random_range(0..4)];
        runs.push(Run {
            id,
            seed,
            extra_after_end,
            steps,
        });
    }
    let max = native::make(id).unwrap().max_episode_steps().unwrap();
    let mut steps: Vec<StepCmd> = (0..max + 2)
        .map(|_| StepCmd {
            a: random_action(id, rng),
            s: Some(calm_state(id, rng)),
        })
        .collect();
    if let Some(t) = terminal_state(id) {
        steps[max - 1].s = Some(t);
    }
    steps[max].s = None;
    steps[max + 1].s = None;
    runs.push(Run {
        id,
        seed: Some(9),
        extra_after_end: 2,
        steps,
    });
    runs
}

/// Single steps from set states: right after a reset, or after one ordinary step
/// (where the state's dtype can differ from the reset's).
fn set_state_runs(id: &'static str, rng: &mut ChaCha8Rng, n: usize) -> Vec<Run> {
    (0..n)
        .map(|k| {
            let mut steps = Vec::new();
            if k % 2 == 1 {
                steps.push(StepCmd {
                    a: random_action(id, rng),
                    s: None,
                });
            }
            steps.push(StepCmd {
                a: random_action(id, rng),
                s: Some(edge_state(id, rng)),
            });
            Run {
                id,
                seed: Some(k as u64),
                extra_after_end: 0,
                steps,
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------
// The tests.

#[test]
fn spaces_and_time_limits_match_gymnasium() {
    let ans = oracle(&json!({"spaces": native::IDS}));
    eprintln!("oracle versions: {}", ans["versions"]);
    for id in native::IDS {
        let env = native::make(id).unwrap();
        let g = &ans["spaces"][id];
        assert_eq!(
            env.max_episode_steps().map(|n| n as u64),
            g["max_episode_steps"].as_u64(),
            "{id}"
        );
        for (ours, theirs, what) in [
            (env.observation_space(), &g["obs"], "observation"),
            (env.action_space(), &g["act"], "action"),
        ] {
            match ours {
                Space::Discrete { n } => {
                    assert_eq!(theirs["kind"], "discrete", "{id} {what}: {theirs}");
                    assert_eq!(theirs["n"].as_u64(), Some(*n as u64), "{id} {what}");
                    assert_eq!(theirs["start"].as_i64(), Some(0), "{id} {what}");
                }
                Space::Box { low, high, shape } => {
                    assert_eq!(theirs["kind"], "box", "{id} {what}: {theirs}");
                    assert_eq!(theirs["dtype"], "float32", "{id} {what}");
                    let gshape: Vec<usize> = theirs["shape"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|d| d.as_u64().unwrap() as usize)
                        .collect();
                    assert_eq!(&gshape, shape, "{id} {what}");
                    // Bit for bit: the float32 bounds widened to float64 (inf stays inf).
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(
                        bits(low),
                        bits(&f64_list(&theirs["low"])),
                        "{id} {what} low"
                    );
                    assert_eq!(
                        bits(high),
                        bits(&f64_list(&theirs["high"])),
                        "{id} {what} high"
                    );
                }
            }
        }
    }
}

#[test]
fn seeded_resets_match_gymnasium() {
    let seeds: Vec<u64> = vec![
        0,
        1,
        2,
        3,
        7,
        42,
        1000,
        (1 << 31) - 1,
        1 << 32,
        (1 << 32) + 7,
        (1 << 53) + 1,
        (1 << 63) + 12345,
        u64::MAX,
        123_456_789,
        987_654_321_987,
    ];
    let fresh: Vec<Value> = native::IDS
        .iter()
        .flat_map(|id| seeds.iter().map(move |s| json!({"id": id, "seed": s})))
        .collect();
    let ans = oracle(&json!({ "fresh": fresh }));
    let got = ans["fresh"].as_array().unwrap();
    assert_eq!(got.len(), fresh.len());
    let mut t = Tally::default();
    for (req, g) in fresh.iter().zip(got) {
        let id = req["id"].as_str().unwrap();
        let seed = req["seed"].as_u64().unwrap();
        let mut env = native::make(id).unwrap();
        let obs = obs64(&env.reset(Some(seed)).unwrap());
        let ctx = || format!("{id} reset(seed={seed})");
        t.records += 1;
        t.values("reset obs", &obs, &f64_list(&g["obs"]), &ctx);
        t.values(
            "reset state",
            &env.state().unwrap(),
            &f64_list(&g["state"]),
            &ctx,
        );
        // The initial state is a pure function of the seed: it must match to the bit.
        let want: Vec<u64> = f64_list(&g["state"]).iter().map(|x| x.to_bits()).collect();
        let have: Vec<u64> = env.state().unwrap().iter().map(|x| x.to_bits()).collect();
        assert_eq!(have, want, "{}: initial state not bit-identical", ctx());
    }
    t.report("seeded resets");
}

#[test]
fn random_rollouts_match_gymnasium() {
    let mut rng = ChaCha8Rng::seed_from_u64(20240601);
    let runs: Vec<Run> = native::IDS
        .iter()
        .flat_map(|id| rollout_runs(id, &mut rng))
        .collect();
    let t0 = std::time::Instant::now();
    let ans = oracle(&json!({ "runs": runs_json(&runs) }));
    let python_s = t0.elapsed().as_secs_f64();
    let theirs = parse_runs(&ans["runs"]);
    let t1 = std::time::Instant::now();
    let ours = run_native(&runs);
    let native_s = t1.elapsed().as_secs_f64();
    let t = compare_runs(&runs, &ours, &theirs);
    t.report("rollouts");
    let steps: usize = runs.iter().map(|r| r.steps.len()).sum();
    eprintln!("rollouts: {steps} steps; oracle process {python_s:.2} s, native {native_s:.4} s");
    assert!(steps > 20_000);
    // Every task ended episodes both ways; count them to be sure the request exercised them.
    for id in native::IDS {
        let (mut term, mut trunc, mut both) = (0, 0, 0);
        for (run, recs) in runs.iter().zip(&theirs) {
            if run.id != *id {
                continue;
            }
            for r in recs {
                if let Rec::Step {
                    term: a, trunc: b, ..
                } = r
                {
                    term += usize::from(*a);
                    trunc += usize::from(*b);
                    both += usize::from(*a && *b);
                }
            }
        }
        eprintln!("{id}: {term} terminated, {trunc} truncated, {both} both");
        assert!(trunc > 0, "{id}: no truncation in the rollouts");
        if *id != "Pendulum-v1" {
            assert!(term > 0 && both > 0, "{id}: no termination in the rollouts");
        }
    }
}

#[test]
fn set_state_steps_match_gymnasium() {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let runs: Vec<Run> = native::IDS
        .iter()
        .flat_map(|id| set_state_runs(id, &mut rng, 160))
        .collect();
    let ans = oracle(&json!({ "runs": runs_json(&runs) }));
    let theirs = parse_runs(&ans["runs"]);
    let ours = run_native(&runs);
    let t = compare_runs(&runs, &ours, &theirs);
    t.report("set-state steps");
    for id in native::IDS {
        let term = runs
            .iter()
            .zip(&theirs)
            .filter(|(r, _)| r.id == *id)
            .flat_map(|(_, recs)| recs)
            .filter(|r| matches!(r, Rec::Step { term: true, .. }))
            .count();
        eprintln!("{id}: {term} of the set-state steps terminated");
    }
}


#[test]
fn oracle_failure_names_bootstrap() {
    let err = run_oracle_with(Path::new("/nonexistent/told-python"), &json!({})).unwrap_err();
    assert!(err.contains("scripts/bootstrap.sh"), "{err}");
}

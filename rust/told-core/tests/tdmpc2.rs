//! TD-MPC2 end to end on a tiny model: resume reproduces an uninterrupted run, the NaN
//! guard names the loss, and the agent's updates reduce its losses.

use std::path::{Path, PathBuf};

use serde_json::json;
use told_core::agent::{Agent, TdMpc2};
use told_core::config::{Config, Resolved, Task};

/// Pendulum-v1's shape: 3 observations, 1 action, 200 steps.
const PENDULUM: Task = Task { obs_dim: 3, action_dim: 1, discrete: false, episode_length: 200 };
use told_core::progress::Progress;
use told_core::results::{RunWriter, read_eval_csv};
use told_core::checkpoint::Which;
use told_core::train::{LoopState, TrainOptions, prepare_resume, train};
use told_envs::{Env, EnvOptions, UnitActions};

/// libtorch's generator is process-wide: tests that draw from it take turns.
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn tiny() -> Config {
    let mut c = Config::preset("1").unwrap();
    let sets = [
        "enc_dim=32", "mlp_dim=32", "latent_dim=16", "batch_size=16", "num_samples=32", "num_elites=4",
        "num_pi_trajs=4", "iterations=2", "seed_steps=200", "eval_every=200", "eval_episodes=2",
        "checkpoint_every=200", "log_every=10",
    ];
    c.apply(&sets).unwrap();
    c
}

fn pendulum() -> Box<dyn Env> {
    Box::new(UnitActions::new(told_envs::make("Pendulum-v1", &EnvOptions::default()).unwrap()).unwrap())
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("told-tdmpc2-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Trains to `steps` (resuming from `dir`'s checkpoint when `resume`) and returns nothing;
/// the rows are in `dir`.
fn run(dir: &Path, cfg: &Config, steps: u64, resume: bool) {
    tch::set_num_threads(1);
    let mut env = pendulum();
    let mut evals: Vec<Box<dyn Env>> = (0..cfg.eval_episodes).map(|_| pendulum()).collect();
    let mut agent = TdMpc2::new(Resolved::new(cfg.clone(), PENDULUM).unwrap(), 7, tch::Device::Cpu).unwrap();
    let state = if resume { prepare_resume(&mut agent, dir, Which::Latest, &serde_json::Value::Null, &[]).unwrap() } else { LoopState::default() };
    let mut w = RunWriter::create(dir, json!({"seed": 7}), resume).unwrap();
    let opts = TrainOptions::new(steps, cfg.eval_every, cfg.eval_episodes, 7, cfg.checkpoint_every);
    let mut p = Progress::new("test", steps, true);
    train(&mut agent, env.as_mut(), &mut evals, &opts, state, &mut w, &mut p).unwrap();
}

fn rows_without_wall_time(dir: &Path) -> Vec<(u64, f64, f64)> {
    read_eval_csv(&dir.join("eval.csv")).unwrap().into_iter().map(|r| (r.step, r.reward, r.reward_std)).collect()
}

#[test]
fn resume_reproduces_an_uninterrupted_run() {
    let _turn = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = tiny();
    let (a, b) = (tmp("a"), tmp("b"));
    run(&a, &cfg, 600, false);
    // B stops at 500 (mid-episode, after the checkpoint at the episode end of step 400),
    // then resumes to 600: the rows past the checkpoint are recomputed.
    run(&b, &cfg, 500, false);
    // As if the machine had died in the middle of writing a row: a last line cut short.
    for (file, partial) in [("eval.csv", "600,-12"), ("train.jsonl", "{\"step\": 6")] {
        use std::io::Write;
        std::fs::OpenOptions::new().append(true).open(b.join(file)).unwrap().write_all(partial.as_bytes()).unwrap();
    }
    run(&b, &cfg, 600, true);
    let (ra, rb) = (rows_without_wall_time(&a), rows_without_wall_time(&b));
    assert_eq!(ra.len(), 4, "{ra:?}");
    assert_eq!(ra, rb);
    // The wall clock goes on across the resume (the resumed rows start from the last kept).
    let wall: Vec<f64> = read_eval_csv(&b.join("eval.csv")).unwrap().iter().map(|r| r.wall_s).collect();
    assert!(wall.windows(2).all(|w| w[1] >= w[0]), "wall_s went back at the resume: {wall:?}");
    let train_a = std::fs::read_to_string(a.join("train.jsonl")).unwrap();
    let train_b = std::fs::read_to_string(b.join("train.jsonl")).unwrap();
    assert!(train_a.contains("value_loss"), "updates were logged");
    assert_eq!(train_a, train_b, "the same losses after the resume");
    // The run learned something: the reward loss fell from its first logged value.
    let losses: Vec<f64> = train_a.lines().filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["reward_loss"].as_f64()).collect();
    assert!(losses.last().unwrap() < &(losses[0] * 0.8), "{losses:?}");
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn resume_without_a_checkpoint_says_so() {
    let _turn = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("none");
    std::fs::create_dir_all(&dir).unwrap();
    let mut agent = TdMpc2::new(Resolved::new(tiny(), PENDULUM).unwrap(), 7, tch::Device::Cpu).unwrap();
    let err = prepare_resume(&mut agent, &dir, Which::Latest, &serde_json::Value::Null, &[]).unwrap_err().to_string();
    assert!(err.contains("has no checkpoint yet"), "{err}");
}

#[test]
fn a_nan_loss_stops_with_the_loss_named() {
    let _turn = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = tiny();
    let mut agent = TdMpc2::new(Resolved::new(cfg, PENDULUM).unwrap(), 7, tch::Device::Cpu).unwrap();
    let mut env = pendulum();
    let mut obs = env.reset(Some(0)).unwrap();
    for t in 0..250u64 {
        let a = agent.act(&[&obs], &[t == 0], false).unwrap().pop().unwrap();
        let s = env.step(&a).unwrap();
        agent.observe(&told_core::agent::Transition { obs: &obs, action: &a, reward: s.reward, next_obs: &s.obs, terminated: s.terminated, truncated: s.truncated }).unwrap();
        obs = if s.truncated { env.reset(None).unwrap() } else { s.obs };
    }
    agent.update_once().unwrap();
    // Poison the reward head: its loss turns NaN.
    tch::no_grad(|| {
        for (name, mut v) in agent.model_mut().vs.variables() {
            if name.starts_with("reward") {
                let _ = v.fill_(f64::NAN);
            }
        }
    });
    let err = agent.update_once().unwrap_err().to_string();
    assert!(err.contains("reward loss is NaN") && err.contains("env step 250"), "{err}");
}

/// Pendulum, except that the observation of env step `at` (counted over the env's life)
/// has a NaN, or its reward is infinite.
struct Poisoned {
    inner: Box<dyn Env>,
    steps: u64,
    at: u64,
    reward: bool,
}

impl Env for Poisoned {
    fn id(&self) -> &str {
        "Poisoned-Pendulum"
    }
    fn observation_space(&self) -> &told_envs::Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &told_envs::Space {
        self.inner.action_space()
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.inner.max_episode_steps()
    }
    fn reset(&mut self, seed: Option<u64>) -> told_envs::Result<Vec<f32>> {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: &told_envs::Action) -> told_envs::Result<told_envs::Step> {
        let mut s = self.inner.step(action)?;
        self.steps += 1;
        if self.steps == self.at {
            if self.reward {
                s.reward = f64::INFINITY;
            } else {
                s.obs[1] = f32::NAN;
            }
        }
        Ok(s)
    }
    fn state(&self) -> told_envs::Result<Vec<f64>> {
        self.inner.state()
    }
    fn set_state(&mut self, state: &[f64]) -> told_envs::Result<()> {
        self.inner.set_state(state)
    }
    fn backend(&self) -> &'static str {
        "native"
    }
}

#[test]
fn a_non_finite_observation_or_reward_stops_the_run_naming_env_step_and_value() {
    let _turn = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::set_num_threads(1);
    for (reward, want) in [(false, "the next observation[1] at env step 37 is NaN"), (true, "the reward at env step 37 is inf")] {
        let cfg = tiny();
        let dir = tmp(if reward { "inf-reward" } else { "nan-obs" });
        let mut env = Poisoned { inner: pendulum(), steps: 0, at: 37, reward };
        let mut evals: Vec<Box<dyn Env>> = (0..cfg.eval_episodes).map(|_| pendulum()).collect();
        let mut agent = TdMpc2::new(Resolved::new(cfg.clone(), PENDULUM).unwrap(), 7, tch::Device::Cpu).unwrap();
        let mut w = RunWriter::create(&dir, json!({"seed": 7}), false).unwrap();
        let opts = TrainOptions::new(100, 100, cfg.eval_episodes, 7, 1000);
        let mut p = Progress::new("test", 100, true);
        let err = train(&mut agent, &mut env, &mut evals, &opts, LoopState::default(), &mut w, &mut p).unwrap_err();
        assert!(matches!(err, told_core::Error::NonFiniteData { .. }), "{err:?}");
        let msg = err.to_string();
        assert!(msg.starts_with("Poisoned-Pendulum: ") && msg.contains(want), "{msg}");
        // Nothing of the bad transition was stored: the buffer holds the 36 steps before it.
        assert_eq!(agent.learner().buffer().len(), 36, "{msg}");
    }
}

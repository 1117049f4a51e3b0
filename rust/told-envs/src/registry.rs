//! Env ids: which backend runs which task, and `make`.

use crate::{Env, EnvError, Result, native};

/// Options that some backends take. Unknown options for a backend are an error.
#[derive(Clone, Debug, Default)]
pub struct EnvOptions {
    /// dm_control: environment steps per agent step (default 2, as TD-MPC2 uses).
    pub action_repeat: Option<usize>,
    /// gymnasium: extra keyword arguments for `gymnasium.make`, as a JSON object.
    pub gym_kwargs: Option<serde_json::Map<String, serde_json::Value>>,
}

/// One named task, as `told envs` lists it.
#[derive(Clone, Debug)]
pub struct EnvInfo {
    pub id: &'static str,
    /// `native`, `gymnasium` or `dm_control`.
    pub backend: &'static str,
}

/// Tasks run through gymnasium that may be named without the `gym:` prefix.
const GYM_NAMED: &[&str] = &["BipedalWalker-v3", "LunarLander-v3", "LunarLanderContinuous-v3"];
/// dm_control tasks named in the spec (any `dmc:<domain>-<task>` works).
const DMC_NAMED: &[&str] = &["dmc:dog-run", "dmc:dog-walk", "dmc:cartpole-balance", "dmc:pendulum-swingup"];

/// Every named task: the native ones first, then the Python-backed ones.
pub fn registry() -> Vec<EnvInfo> {
    let mut v: Vec<EnvInfo> = native::IDS.iter().map(|id| EnvInfo { id, backend: "native" }).collect();
    v.extend(GYM_NAMED.iter().map(|id| EnvInfo { id, backend: "gymnasium" }));
    v.extend(DMC_NAMED.iter().map(|id| EnvInfo { id, backend: "dm_control" }));
    v
}

/// Builds the env for `id`:
/// - a native id (`CartPole-v1`, `Pendulum-v1`, ...) runs in Rust;
/// - `gym:<ID>` (or a named gymnasium task such as `BipedalWalker-v3`) runs gymnasium;
/// - `dmc:<domain>-<task>` runs dm_control with a flattened observation.
pub fn make(id: &str, opts: &EnvOptions) -> Result<Box<dyn Env>> {
    if let Some(env) = native::make(id) {
        if opts.action_repeat.is_some() || opts.gym_kwargs.is_some() {
            return Err(EnvError::BadOption {
                env: id.to_string(),
                msg: "native envs take no options (action_repeat is for dmc:, gym kwargs for gym:)".into(),
            });
        }
        return Ok(env);
    }
    let gym_id = id.strip_prefix("gym:").or_else(|| GYM_NAMED.contains(&id).then_some(id));
    if let Some(gym_id) = gym_id {
        return make_gym(gym_id, opts);
    }
    if let Some(task) = id.strip_prefix("dmc:") {
        return make_dmc(task, opts);
    }
    Err(EnvError::UnknownId { id: id.to_string(), hint: hint(id) })
}

#[cfg(feature = "python")]
fn make_gym(gym_id: &str, opts: &EnvOptions) -> Result<Box<dyn Env>> {
    if opts.action_repeat.is_some() {
        return Err(EnvError::BadOption { env: format!("gym:{gym_id}"), msg: "action_repeat is only for dmc: tasks".into() });
    }
    Ok(Box::new(crate::python::GymEnv::new(gym_id, opts.gym_kwargs.clone())?))
}

#[cfg(feature = "python")]
fn make_dmc(task: &str, opts: &EnvOptions) -> Result<Box<dyn Env>> {
    if opts.gym_kwargs.is_some() {
        return Err(EnvError::BadOption { env: format!("dmc:{task}"), msg: "gym kwargs are only for gym: tasks".into() });
    }
    Ok(Box::new(crate::python::DmcEnv::new(task, opts.action_repeat.unwrap_or(2))?))
}

#[cfg(not(feature = "python"))]
fn make_gym(gym_id: &str, _: &EnvOptions) -> Result<Box<dyn Env>> {
    Err(EnvError::Unsupported { env: format!("gym:{gym_id}"), what: "the Python backend (built without the `python` feature)".into() })
}

#[cfg(not(feature = "python"))]
fn make_dmc(task: &str, _: &EnvOptions) -> Result<Box<dyn Env>> {
    Err(EnvError::Unsupported { env: format!("dmc:{task}"), what: "the Python backend (built without the `python` feature)".into() })
}

fn hint(id: &str) -> String {
    let close = suggest(id);
    if close.is_empty() { String::new() } else { format!(" (did you mean {}?)", close.join(", ")) }
}

/// Named ids close to `id` (case-insensitive edit distance), closest first.
pub fn suggest(id: &str) -> Vec<&'static str> {
    let ids: Vec<&'static str> = registry().into_iter().map(|e| e.id).collect();
    closest(id, ids, |e| 3.max(e.len() / 3))
}

/// The "did you mean" helper: the (at most 4) candidates within `max_distance(candidate)`
/// edits of `word` (case-insensitive edit distance), closest first. [`suggest`] uses it for
/// env ids; told-core for config keys.
pub fn closest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>, max_distance: impl Fn(&str) -> usize) -> Vec<&'a str> {
    let lower = word.to_lowercase();
    let mut scored: Vec<(usize, &'a str)> = candidates
        .into_iter()
        .map(|c| (edit_distance(&lower, &c.to_lowercase()), c))
        .filter(|(d, c)| *d <= max_distance(c))
        .collect();
    scored.sort();
    scored.into_iter().take(4).map(|(_, c)| c).collect()
}

fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut cur = vec![i; b.len() + 1];
        for j in 1..=b.len() {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_id_suggests_close_ids() {
        let err = make("CartPol-v1", &EnvOptions::default()).err().expect("must fail");
        let msg = err.to_string();
        assert!(msg.contains("unknown env id 'CartPol-v1'"), "{msg}");
        assert!(msg.contains("CartPole-v1"), "{msg}");
        assert!(msg.contains("gym:<ID>"), "{msg}");
    }

    #[test]
    fn far_ids_get_no_suggestion() {
        assert!(suggest("SpaceInvadersNoFrameskip-v4").is_empty());
    }

    #[test]
    fn closest_ranks_any_candidates() {
        let keys = ["horizon", "lr", "iterations", "num_elites"];
        assert_eq!(closest("Horizn", keys, |k| 1.max(k.len() / 3)), ["horizon"]);
        assert!(closest("learning_rate", keys, |k| 1.max(k.len() / 3)).is_empty());
    }

    #[test]
    fn native_envs_reject_backend_options() {
        let opts = EnvOptions { action_repeat: Some(2), gym_kwargs: None };
        assert!(matches!(make("Pendulum-v1", &opts), Err(EnvError::BadOption { .. })));
    }
}

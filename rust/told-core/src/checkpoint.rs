//! Checkpoints of a run folder: written whole or not at all, checksummed, tied to the run
//! they belong to, with the previous one kept.
//!
//! A checkpoint is a folder (`checkpoint/` in the run folder) holding the agent's files
//! ([`Agent::save`]), `loop.json` (the [`LoopState`]), `identity.json` (the run's identity:
//! algorithm, env, seed, resolved config, build; see the run header's `identity`) and
//! `checksums.json`, the SHA-256 of every other file, written last. Saving writes a new one
//! into `checkpoint.tmp`, then moves `checkpoint` to `checkpoint.prev` (dropping the older
//! `checkpoint.prev`) and `checkpoint.tmp` to `checkpoint`: at every moment one complete
//! checkpoint exists, and after the first save the previous one too. Loading checks every
//! checksum first, so a truncated or altered file is refused with one line that names it
//! (libtorch never sees it), and then that the checkpoint belongs to the run resuming it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::agent::Agent;
use crate::results::write_atomic;
use crate::train::LoopState;
use crate::{Error, Result};

/// Which of a run folder's checkpoints to load.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    /// The newest complete one (`checkpoint/`, or `checkpoint.prev/` after a crash between
    /// the two renames of a save).
    Latest,
    /// The one before it (`checkpoint.prev/`): for when the newest is damaged.
    Previous,
}

const CHECKSUMS: &str = "checksums.json";
const IDENTITY: &str = "identity.json";
const LOOP: &str = "loop.json";

/// The newest checkpoint folder of a run.
pub fn dir(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoint")
}

/// The previous checkpoint folder of a run.
pub fn prev_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoint.prev")
}

/// The folder [`load`] would read for `which`, if there is one.
pub fn find(run_dir: &Path, which: Which) -> Option<PathBuf> {
    let (latest, prev) = (dir(run_dir), prev_dir(run_dir));
    let usable = |d: &Path| d.join(CHECKSUMS).exists();
    match which {
        Which::Latest if usable(&latest) => Some(latest),
        // A crash between the two renames of a save leaves only the previous one.
        Which::Latest if usable(&prev) => Some(prev),
        Which::Previous if usable(&prev) => Some(prev),
        _ => None,
    }
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::Config(format!("{}: {e}", path.display()))
}

fn sha256(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    Ok(Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect())
}

/// The folder of a run's final state when the run ended in the middle of an episode (the
/// model `told eval` evaluates; `checkpoint/` then stays at the last episode end, where a
/// longer run resumes).
pub fn final_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("final")
}

/// Saves `agent` and `state` as the run's newest checkpoint, tagged with `identity`.
pub fn save(agent: &dyn Agent, run_dir: &Path, state: &LoopState, identity: &Value) -> Result<()> {
    let (latest, prev, tmp) = (dir(run_dir), prev_dir(run_dir), run_dir.join("checkpoint.tmp"));
    write(agent, &tmp, state, identity)?;
    if latest.exists() {
        let _ = std::fs::remove_dir_all(&prev);
        std::fs::rename(&latest, &prev).map_err(io(&latest))?;
    }
    std::fs::rename(&tmp, &latest).map_err(io(&tmp))?;
    sync_dir(run_dir);
    Ok(())
}

/// Saves the run's final state into [`final_dir`] (whole or not at all).
pub fn save_final(agent: &dyn Agent, run_dir: &Path, state: &LoopState, identity: &Value) -> Result<()> {
    let (fin, tmp) = (final_dir(run_dir), run_dir.join("final.tmp"));
    write(agent, &tmp, state, identity)?;
    let _ = std::fs::remove_dir_all(&fin);
    std::fs::rename(&tmp, &fin).map_err(io(&tmp))?;
    sync_dir(run_dir);
    Ok(())
}

/// Writes a checkpoint's files, checksums last, into the fresh folder `tmp`.
fn write(agent: &dyn Agent, tmp: &Path, state: &LoopState, identity: &Value) -> Result<()> {
    let _ = std::fs::remove_dir_all(tmp);
    std::fs::create_dir_all(tmp).map_err(io(tmp))?;
    agent.save(tmp)?;
    write_atomic(&tmp.join(LOOP), serde_json::to_string(state).expect("serialisable").as_bytes())?;
    write_atomic(&tmp.join(IDENTITY), serde_json::to_string_pretty(identity).expect("serialisable").as_bytes())?;
    let mut sums = BTreeMap::new();
    for entry in std::fs::read_dir(tmp).map_err(io(tmp))? {
        let path = entry.map_err(io(tmp))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        if path.is_file() && name != CHECKSUMS && !name.ends_with(".tmp") {
            sums.insert(name, sha256(&path)?);
        }
    }
    write_atomic(&tmp.join(CHECKSUMS), serde_json::to_string_pretty(&sums).expect("serialisable").as_bytes())?;
    sync_dir(tmp);
    Ok(())
}

/// Flushes a folder's entries to disk (best effort: renames inside it survive a power loss).
fn sync_dir(path: &Path) {
    if let Ok(f) = std::fs::File::open(path) {
        let _ = f.sync_all();
    }
}

/// Checks every file of the checkpoint folder `ckpt` against `checksums.json`; the error
/// names the first damaged or missing file.
pub fn verify(ckpt: &Path) -> Result<()> {
    let previous_hint = if ckpt.file_name().is_some_and(|n| n == "checkpoint.prev") {
        "it is the previous checkpoint too: start the run again in a new folder"
    } else {
        "resume from the previous checkpoint with --resume --previous-checkpoint"
    };
    let text = std::fs::read_to_string(ckpt.join(CHECKSUMS)).map_err(|e| Error::Config(format!("{}: no checksums ({e}); {previous_hint}", ckpt.display())))?;
    let sums: BTreeMap<String, String> = serde_json::from_str(&text).map_err(|e| Error::Config(format!("{}: unreadable ({e}); {previous_hint}", ckpt.join(CHECKSUMS).display())))?;
    for (name, want) in &sums {
        let path = ckpt.join(name);
        let got = sha256(&path).map_err(|_| Error::Config(format!("{} is missing; {previous_hint}", path.display())))?;
        if &got != want {
            return Err(Error::Config(format!("{} is damaged (truncated or altered: its SHA-256 is not the one written with it); {previous_hint}", path.display())));
        }
    }
    Ok(())
}

/// The identity a checkpoint folder was written with.
pub fn identity(ckpt: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(ckpt.join(IDENTITY)).map_err(io(&ckpt.join(IDENTITY)))?;
    serde_json::from_str(&text).map_err(|e| Error::Config(format!("{}: {e}", ckpt.join(IDENTITY).display())))
}

/// What differs between two identities, as `key: ours (theirs)` items; empty when equal.
/// `skip` names top-level keys not to compare.
pub fn differences(want: &Value, got: &Value, skip: &[&str]) -> Vec<String> {
    let mut out = Vec::new();
    diff_into(want, got, "", skip, &mut out);
    out
}

fn diff_into(want: &Value, got: &Value, prefix: &str, skip: &[&str], out: &mut Vec<String>) {
    match (want, got) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for k in keys {
                let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                if skip.contains(&path.as_str()) {
                    continue;
                }
                diff_into(a.get(k).unwrap_or(&Value::Null), b.get(k).unwrap_or(&Value::Null), &path, skip, out);
            }
        }
        (a, b) if a != b => out.push(format!("{prefix}: {a} (the folder's: {b})")),
        _ => {}
    }
}

/// Loads the run's checkpoint `which` into `agent` after checking its files and that it was
/// written by the run `identity` (keys in `skip` aside); returns where the loop stood.
pub fn load(agent: &mut dyn Agent, run_dir: &Path, which: Which, identity_want: &Value, skip: &[&str]) -> Result<LoopState> {
    let ckpt = find(run_dir, which).ok_or_else(|| {
        Error::Config(match which {
            Which::Latest => format!("{} has no checkpoint yet", run_dir.display()),
            Which::Previous => format!("{} has no previous checkpoint (checkpoint.prev)", run_dir.display()),
        })
    })?;
    verify(&ckpt)?;
    let diff = differences(identity_want, &identity(&ckpt)?, skip);
    if !diff.is_empty() {
        return Err(Error::Config(format!("{} belongs to another run: {}", ckpt.display(), diff.join("; "))));
    }
    let text = std::fs::read_to_string(ckpt.join(LOOP)).map_err(io(&ckpt.join(LOOP)))?;
    let state: LoopState = serde_json::from_str(&text).map_err(|e| Error::Config(format!("{}: {e}", ckpt.join(LOOP).display())))?;
    agent.load(&ckpt)?;
    Ok(state)
}

/// Loads a run's last state for evaluation: [`final_dir`] when the run ended inside an
/// episode, else its newest checkpoint (files checked; no identity check, since an evaluation
/// may act otherwise, e.g. with more simulations).
pub fn load_last(agent: &mut dyn Agent, run_dir: &Path) -> Result<LoopState> {
    let fin = final_dir(run_dir);
    let ckpt = if fin.join(CHECKSUMS).exists() { fin } else { find(run_dir, Which::Latest).ok_or_else(|| Error::Config(format!("{} has no checkpoint yet", run_dir.display())))? };
    verify(&ckpt)?;
    let text = std::fs::read_to_string(ckpt.join(LOOP)).map_err(io(&ckpt.join(LOOP)))?;
    let state: LoopState = serde_json::from_str(&text).map_err(|e| Error::Config(format!("{}: {e}", ckpt.join(LOOP).display())))?;
    agent.load(&ckpt)?;
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// An agent whose state is one file.
    struct Note(String);

    impl Agent for Note {
        fn name(&self) -> &str {
            "note"
        }
        fn act(&mut self, _: &[&[f32]], _: &[bool], _: bool) -> Result<Vec<told_envs::Action>> {
            Ok(vec![])
        }
        fn save(&self, dir: &Path) -> Result<()> {
            std::fs::write(dir.join("note.bin"), &self.0).map_err(io(dir))
        }
        fn load(&mut self, dir: &Path) -> Result<()> {
            self.0 = std::fs::read_to_string(dir.join("note.bin")).map_err(io(dir))?;
            Ok(())
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("told-ckpt-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_damaged_file_is_refused_naming_it_and_the_previous_checkpoint_loads() {
        let d = tmp("damaged");
        let id = json!({"algo": "note", "seed": 0});
        for (k, text) in ["first", "second"].iter().enumerate() {
            save(&Note(text.to_string()), &d, &LoopState { step: k as u64, episode: 0, evals: 0 }, &id).unwrap();
        }
        let mut a = Note(String::new());
        assert_eq!(load(&mut a, &d, Which::Latest, &id, &[]).unwrap().step, 1);
        assert_eq!(a.0, "second");
        // One byte changed: refused, naming the file and the way out.
        std::fs::write(dir(&d).join("note.bin"), "secxnd").unwrap();
        let e = load(&mut a, &d, Which::Latest, &id, &[]).unwrap_err().to_string();
        assert!(e.contains("checkpoint/note.bin is damaged") && e.contains("--previous-checkpoint") && !e.contains('\n'), "{e}");
        // Truncated: the same.
        std::fs::write(dir(&d).join("note.bin"), "sec").unwrap();
        assert!(load(&mut a, &d, Which::Latest, &id, &[]).unwrap_err().to_string().contains("is damaged"));
        assert_eq!(load(&mut a, &d, Which::Previous, &id, &[]).unwrap().step, 0);
        assert_eq!(a.0, "first");
    }

    #[test]
    fn a_checkpoint_of_another_run_is_refused_saying_what_differs() {
        let d = tmp("identity");
        save(&Note("x".into()), &d, &LoopState::default(), &json!({"algo": "note", "seed": 1, "config": {"lr": 0.1}})).unwrap();
        let mut a = Note(String::new());
        let want = json!({"algo": "note", "seed": 0, "config": {"lr": 0.2}});
        let e = load(&mut a, &d, Which::Latest, &want, &[]).unwrap_err().to_string();
        assert!(e.contains("belongs to another run") && e.contains("seed: 0 (the folder's: 1)") && e.contains("config.lr: 0.2 (the folder's: 0.1)"), "{e}");
        assert!(load(&mut a, &d, Which::Latest, &want, &["seed", "config.lr"]).is_ok());
    }

    #[test]
    fn a_crash_between_the_renames_leaves_the_previous_checkpoint_to_load() {
        let d = tmp("crash");
        let id = json!({});
        save(&Note("one".into()), &d, &LoopState { step: 5, ..LoopState::default() }, &id).unwrap();
        save(&Note("two".into()), &d, &LoopState { step: 9, ..LoopState::default() }, &id).unwrap();
        // As if the process died after moving checkpoint away and before moving tmp in.
        std::fs::remove_dir_all(dir(&d)).unwrap();
        assert_eq!(load(&mut Note(String::new()), &d, Which::Latest, &id, &[]).unwrap().step, 5);
    }
}

//! Checkpoints: a directory `checkpoint/` holding the agent's files (`agent/`, written by
//! [`Agent::save`]) and the loop's state (`state.json`), replaced atomically.
//!
//! Writing goes to `checkpoint.tmp/`, syncs it, moves the old checkpoint to `checkpoint.old/`,
//! renames the new one into place and removes the old one. A run killed at any moment leaves
//! either `checkpoint/` or (between the two renames) `checkpoint.old/`, which
//! [`find`] takes back.

use std::fs;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::agent::Agent;
use crate::error::{io_err, ExperimentError};
use crate::replay_log::sync_dir;

/// Version of `state.json`'s layout; a checkpoint of another version is refused.
pub const FORMAT: u32 = 1;

const STATE: &str = "state.json";
const AGENT: &str = "agent";

/// The checkpoint directory of a run directory, if it has a complete one.
pub fn find(run: &Path) -> Result<Option<PathBuf>, ExperimentError> {
    let current = run.join("checkpoint");
    let old = run.join("checkpoint.old");
    let tmp = run.join("checkpoint.tmp");
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(io_err("cannot remove", &tmp))?;
    }
    if current.join(STATE).exists() {
        if old.exists() {
            fs::remove_dir_all(&old).map_err(io_err("cannot remove", &old))?;
        }
        return Ok(Some(current));
    }
    if old.join(STATE).exists() {
        if current.exists() {
            fs::remove_dir_all(&current).map_err(io_err("cannot remove", &current))?;
        }
        fs::rename(&old, &current).map_err(io_err("cannot rename", &old))?;
        return Ok(Some(current));
    }
    Ok(None)
}

/// The run's newest complete checkpoint, for readers (`maps eval`, a fine-tuning run's
/// source): like [`find`], but it changes nothing in the directory, so it is safe while the
/// run is still being written.
pub fn locate(run: &Path) -> Option<PathBuf> {
    ["checkpoint", "checkpoint.old"]
        .iter()
        .map(|name| run.join(name))
        .find(|dir| dir.join(STATE).exists())
}

/// The agent's directory inside a checkpoint.
pub fn agent_dir(checkpoint: &Path) -> PathBuf {
    checkpoint.join(AGENT)
}

/// Writes a checkpoint of `agent` and `state` into the run directory `run`, atomically.
pub fn write<S: Serialize>(
    run: &Path,
    agent: &dyn Agent,
    state: &S,
) -> Result<PathBuf, ExperimentError> {
    let tmp = run.join("checkpoint.tmp");
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(io_err("cannot remove", &tmp))?;
    }
    let agent_path = tmp.join(AGENT);
    fs::create_dir_all(&agent_path).map_err(io_err("cannot create", &agent_path))?;
    agent
        .save(&agent_path)
        .map_err(|source| ExperimentError::Agent {
            action: "save itself to",
            path: agent_path.clone(),
            source,
        })?;
    sync_dir(&agent_path)?;

    let state_path = tmp.join(STATE);
    let json = serde_json::to_vec_pretty(state).expect("the loop state serialises");
    write_synced(&state_path, &json)?;
    sync_dir(&tmp)?;

    let current = run.join("checkpoint");
    let old = run.join("checkpoint.old");
    if current.exists() {
        if old.exists() {
            fs::remove_dir_all(&old).map_err(io_err("cannot remove", &old))?;
        }
        fs::rename(&current, &old).map_err(io_err("cannot rename", &current))?;
    }
    fs::rename(&tmp, &current).map_err(io_err("cannot rename", &tmp))?;
    sync_dir(run)?;
    if old.exists() {
        fs::remove_dir_all(&old).map_err(io_err("cannot remove", &old))?;
    }
    Ok(current)
}

/// Reads a checkpoint's loop state, checking its format version.
pub fn read_state<S: DeserializeOwned>(checkpoint: &Path) -> Result<S, ExperimentError> {
    let path = checkpoint.join(STATE);
    let bytes = fs::read(&path).map_err(io_err("cannot read", &path))?;
    let bad = |reason: String| {
        ExperimentError::BadCheckpoint {
        path: path.clone(),
        reason,
        hint: "the checkpoint is damaged or from another version of maps; delete the run's checkpoint/ (or the run directory) to start over".into(),
    }
    };
    let value: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|e| bad(format!("it is not valid JSON ({e})")))?;
    match value.get("format").and_then(serde_json::Value::as_u64) {
        Some(v) if v == u64::from(FORMAT) => {}
        Some(v) => {
            return Err(bad(format!(
                "its format is version {v}, this build reads version {FORMAT}"
            )))
        }
        None => return Err(bad("it has no format version".into())),
    }
    serde_json::from_value(value)
        .map_err(|e| bad(format!("its contents do not match this build ({e})")))
}

/// Writes `bytes` to `path` and syncs the file.
pub(crate) fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), ExperimentError> {
    use std::io::Write;
    let mut f = fs::File::create(path).map_err(io_err("cannot create", path))?;
    f.write_all(bytes).map_err(io_err("cannot write", path))?;
    f.sync_all().map_err(io_err("cannot sync", path))
}

/// Writes `bytes` to `path` atomically (a temporary file renamed over it).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ExperimentError> {
    let tmp = path.with_extension("tmp");
    write_synced(&tmp, bytes)?;
    fs::rename(&tmp, path).map_err(io_err("cannot rename", &tmp))?;
    if let Some(parent) = path.parent() {
        sync_dir(parent)?;
    }
    Ok(())
}

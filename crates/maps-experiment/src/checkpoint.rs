//! Checkpoints: a directory `checkpoint/` holding the agent's files (`agent/`, written by
//! [`Agent::save`]), the loop's state (`state.json`) and, written last, `manifest.json`: the
//! size and CRC-32C of every one of those files and of the replay chunks the checkpoint needs.
//! The previous complete checkpoint is kept as `checkpoint.prev/`.
//!
//! Writing goes to `checkpoint.tmp/` (every file and the directory synced), then the previous
//! checkpoint is dropped, `checkpoint/` becomes `checkpoint.prev/` and `checkpoint.tmp/`
//! becomes `checkpoint/` (the run directory synced). A run killed, or a machine losing power,
//! at any moment leaves at least one complete checkpoint that [`find`] takes back.
//!
//! Reading verifies: a checkpoint whose manifest is missing or whose files do not match it is
//! skipped for the previous one (a warning says so); with none left the error names the
//! damaged file.

use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::agent::Agent;
use crate::crc32c::Crc32c;
use crate::error::{io_err, ExperimentError};
use crate::replay_log::sync_dir;

/// Version of `state.json`'s layout; a checkpoint of another version is refused.
pub const FORMAT: u32 = 2;

const STATE: &str = "state.json";
const AGENT: &str = "agent";
const MANIFEST: &str = "manifest.json";
const CURRENT: &str = "checkpoint";
const PREVIOUS: &str = "checkpoint.prev";
const TMP: &str = "checkpoint.tmp";
/// Where a checkpoint that failed verification is put aside (never read again).
const DAMAGED: &str = "checkpoint.damaged";

/// The size and checksum of one file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSum {
    pub bytes: u64,
    pub crc32c: u32,
}

/// `manifest.json`: every file a checkpoint consists of.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    /// Files inside the checkpoint directory, by path relative to it.
    pub files: std::collections::BTreeMap<String, FileSum>,
    /// Replay chunks (in the run's `replay/`) the checkpoint's replay is rebuilt from.
    pub replay: std::collections::BTreeMap<String, FileSum>,
}

/// A checkpoint that verified, and what was skipped on the way to it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Found {
    pub dir: PathBuf,
    /// One line per checkpoint that failed verification (for log.txt).
    pub warnings: Vec<String>,
}

/// The size and CRC-32C of a file, read in 1 MiB pieces.
pub fn file_sum(path: &Path) -> Result<FileSum, ExperimentError> {
    let mut f = fs::File::open(path).map_err(io_err("cannot read", path))?;
    let mut crc = Crc32c::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut bytes = 0u64;
    loop {
        let n = f.read(&mut buf).map_err(io_err("cannot read", path))?;
        if n == 0 {
            break;
        }
        crc.update(&buf[..n]);
        bytes += n as u64;
    }
    Ok(FileSum {
        bytes,
        crc32c: crc.finish(),
    })
}

/// Checks a checkpoint directory against its manifest (the replay chunks too with
/// `replay = true`). Returns the first damaged or missing file and what is wrong with it.
///
/// A checkpoint of format 1 (written before manifests existed) has nothing to verify against:
/// it is accepted as it is when its state file says so.
fn verify(dir: &Path, run: &Path, replay: bool) -> Result<(), (PathBuf, String)> {
    let path = dir.join(MANIFEST);
    if !path.exists() && state_format(dir) == Some(1) {
        return Ok(());
    }
    let text = fs::read(&path).map_err(|_| {
        (
            path.clone(),
            "it has no manifest (an incomplete checkpoint)".to_string(),
        )
    })?;
    let manifest: Manifest = serde_json::from_slice(&text)
        .map_err(|e| (path.clone(), format!("its manifest is not valid ({e})")))?;
    let check = |file: PathBuf, want: &FileSum| -> Result<(), (PathBuf, String)> {
        match file_sum(&file) {
            Ok(got) if got == *want => Ok(()),
            Ok(got) if got.bytes != want.bytes => Err((
                file,
                format!(
                    "it has {} bytes, the manifest says {}",
                    got.bytes, want.bytes
                ),
            )),
            Ok(_) => Err((file, "its checksum does not match the manifest".into())),
            Err(_) => Err((file, "it is missing or unreadable".into())),
        }
    };
    for (name, sum) in &manifest.files {
        check(dir.join(name), sum)?;
    }
    if replay {
        for (name, sum) in &manifest.replay {
            check(run.join("replay").join(name), sum)?;
        }
    }
    Ok(())
}

/// The first of `checkpoint/` and `checkpoint.prev/` that verifies (with its replay chunks when
/// `replay`), with one warning per checkpoint skipped on the way; `Ok(None)` when there is
/// none at all, the first damage found when none verifies.
fn first_verified(run: &Path, replay: bool) -> Result<Option<Found>, ExperimentError> {
    let mut warnings = Vec::new();
    let mut first_damage = None;
    for name in [CURRENT, PREVIOUS] {
        let dir = run.join(name);
        if !dir.exists() {
            continue;
        }
        match verify(&dir, run, replay) {
            Ok(()) => return Ok(Some(Found { dir, warnings })),
            Err((file, reason)) => {
                warnings.push(format!(
                    "{} failed verification: {}: {reason}",
                    dir.display(),
                    file.display()
                ));
                first_damage.get_or_insert((file, reason));
            }
        }
    }
    match first_damage {
        None => Ok(None),
        Some((file, reason)) => Err(ExperimentError::Damaged { file, reason }),
    }
}

/// The newest checkpoint of the run directory `run` that verifies, for a writer resuming the
/// run: the directory layout is repaired on the way (an interrupted rotation finished, a
/// damaged checkpoint put aside as `checkpoint.damaged/` and the previous one made current).
/// `None` when the run has no checkpoint; an error naming the damaged file when it has some
/// but none verifies.
pub fn find(run: &Path) -> Result<Option<Found>, ExperimentError> {
    let current = run.join(CURRENT);
    let previous = run.join(PREVIOUS);
    let tmp = run.join(TMP);
    // A rotation killed after `checkpoint/` moved away: the new checkpoint in `tmp` is
    // complete when its manifest is there.
    if !current.exists() && tmp.join(MANIFEST).exists() {
        rename(&tmp, &current)?;
    }
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(io_err("cannot remove", &tmp))?;
    }
    let Some(found) = first_verified(run, true)? else {
        return Ok(None);
    };
    if found.dir == previous {
        // Falling back: the damaged newest is kept aside, the previous becomes the current
        // one (and the next checkpoint's previous).
        if current.exists() {
            let aside = run.join(DAMAGED);
            if aside.exists() {
                fs::remove_dir_all(&aside).map_err(io_err("cannot remove", &aside))?;
            }
            rename(&current, &aside)?;
        }
        rename(&previous, &current)?;
    }
    Ok(Some(Found {
        dir: current,
        warnings: found.warnings,
    }))
}

/// The newest checkpoint that verifies (its agent and state; not the replay), for readers
/// (`maps eval`, a fine-tuning run's source, `maps reconstruct`): changes nothing, so it is
/// safe while the run is being written.
pub fn open_for_reading(run: &Path) -> Result<Option<Found>, ExperimentError> {
    first_verified(run, false)
}

/// [`open_for_reading`] where a checkpoint is needed: [`ExperimentError::NoCheckpoint`] when
/// the run has none.
pub fn readable(run: &Path) -> Result<Found, ExperimentError> {
    open_for_reading(run)?.ok_or_else(|| ExperimentError::NoCheckpoint {
        dir: run.to_path_buf(),
    })
}

/// The run's newest checkpoint directory with a state file, unverified and read-only (for
/// status displays: "has this run checkpointed?").
pub fn locate(run: &Path) -> Option<PathBuf> {
    [CURRENT, PREVIOUS]
        .iter()
        .map(|name| run.join(name))
        .find(|dir| dir.join(STATE).exists())
}

/// The agent's directory inside a checkpoint.
pub fn agent_dir(checkpoint: &Path) -> PathBuf {
    checkpoint.join(AGENT)
}

/// Writes a checkpoint of `agent` and `state` into the run directory `run`, whose replay is
/// rebuilt from the chunk files `replay` (names in `run/replay/`); see the module docs.
pub fn write<S: Serialize>(
    run: &Path,
    agent: &dyn Agent,
    state: &S,
    replay: &[String],
) -> Result<PathBuf, ExperimentError> {
    let tmp = run.join(TMP);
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
    let json = serde_json::to_vec_pretty(state).expect("the loop state serialises");
    write_synced(&tmp.join(STATE), &json)?;

    let mut manifest = Manifest {
        format: FORMAT,
        files: Default::default(),
        replay: Default::default(),
    };
    for path in files_under(&tmp)? {
        let name = path
            .strip_prefix(&tmp)
            .expect("under the checkpoint")
            .to_string_lossy()
            .replace('\\', "/");
        manifest.files.insert(name, file_sum(&path)?);
    }
    for name in replay {
        manifest
            .replay
            .insert(name.clone(), file_sum(&run.join("replay").join(name))?);
    }
    let json = serde_json::to_vec_pretty(&manifest).expect("the manifest serialises");
    write_synced(&tmp.join(MANIFEST), &json)?;
    sync_dir(&tmp)?;

    let current = run.join(CURRENT);
    let previous = run.join(PREVIOUS);
    if current.exists() {
        if previous.exists() {
            fs::remove_dir_all(&previous).map_err(io_err("cannot remove", &previous))?;
        }
        rename(&current, &previous)?;
    }
    rename(&tmp, &current)?;
    sync_dir(run)?;
    Ok(current)
}

/// Every file under `dir`, sorted.
fn files_under(dir: &Path) -> Result<Vec<PathBuf>, ExperimentError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in fs::read_dir(&d).map_err(io_err("cannot list", &d))? {
            let path = entry.map_err(io_err("cannot list", &d))?.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

fn rename(from: &Path, to: &Path) -> Result<(), ExperimentError> {
    fs::rename(from, to).map_err(io_err("cannot rename", from))
}

/// The format version a checkpoint's state file declares.
fn state_format(dir: &Path) -> Option<u64> {
    let bytes = fs::read(dir.join(STATE)).ok()?;
    let value: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
    value.get("format")?.as_u64()
}

/// Reads a checkpoint's loop state, checking its format version (this build's, or 1: the same
/// state, from before checkpoints had manifests).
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
        Some(v) if v == u64::from(FORMAT) || v == 1 => {}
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

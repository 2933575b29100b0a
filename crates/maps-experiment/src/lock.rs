//! One writer per run directory: an advisory lock (`flock` through `File::try_lock`) on the
//! file `lock` inside it, held for the life of the process. The kernel releases it when the
//! process ends however it ends, so a lock left by a killed run never blocks its resume; the
//! file's contents (pid, host, start time, command) only say who holds it. Readers (`maps
//! eval`, `maps report`) never take it.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde_json::json;

use crate::error::{io_err, ExperimentError};
use crate::time::now_rfc3339;

/// The lock file's name inside a run (or sweep) directory.
pub const LOCK_FILE: &str = "lock";

/// A held lock; dropping it (or the process ending) releases it.
#[derive(Clone, Debug)]
pub struct WriterLock {
    _file: Arc<File>,
    path: PathBuf,
}

impl WriterLock {
    /// Takes the lock of directory `dir` (which must exist) or fails at once, naming the
    /// holder.
    pub fn acquire(dir: &Path) -> Result<Self, ExperimentError> {
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io_err("cannot open", &path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                return Err(ExperimentError::Locked {
                    dir: dir.to_path_buf(),
                    holder: describe(&holder),
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io_err("cannot lock", &path)(e)),
        }
        let about = json!({
            "pid": std::process::id(),
            "host": hostname(),
            "since": now_rfc3339(),
            "command": std::env::args().collect::<Vec<_>>(),
        });
        file.set_len(0).map_err(io_err("cannot write", &path))?;
        file.seek(SeekFrom::Start(0))
            .map_err(io_err("cannot write", &path))?;
        file.write_all(format!("{about}\n").as_bytes())
            .map_err(io_err("cannot write", &path))?;
        Ok(WriterLock {
            _file: Arc::new(file),
            path,
        })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Whether some process holds the lock of `dir` now, as its lock file says (the holder's pid
/// is alive on this host). Reads only; for status displays.
pub fn holder(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join(LOCK_FILE)).ok()?;
    let v: serde_json::Value = serde_json::from_str(text.trim()).ok()?;
    let pid = v.get("pid")?.as_u64()?;
    let host = v.get("host").and_then(|h| h.as_str()).map(str::to_string);
    let alive =
        host.as_deref() == hostname().as_deref() && Path::new(&format!("/proc/{pid}")).exists();
    alive.then(|| describe(&text))
}

/// "pid P on host H since T" from a lock file's contents.
fn describe(text: &str) -> String {
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_default();
    let field = |k: &str| {
        v.get(k)
            .map(|x| x.as_str().map_or_else(|| x.to_string(), str::to_string))
            .unwrap_or_else(|| "?".into())
    };
    format!(
        "pid {} on host {} since {}",
        field("pid"),
        field("host"),
        field("since")
    )
}

/// This machine's host name.
pub(crate) fn hostname() -> Option<String> {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .or_else(|| std::env::var("HOSTNAME").ok())
}

#[cfg(test)]
mod tests {
    use super::*;
    use maps_error::Diagnostic;

    #[test]
    fn a_second_writer_fails_at_once_and_a_released_lock_is_free() {
        let dir = std::env::temp_dir().join(format!("maps-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = WriterLock::acquire(&dir).unwrap();
        let e = WriterLock::acquire(&dir).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains(&format!("pid {}", std::process::id())),
            "{text}"
        );
        assert!(e.hint().is_some_and(|h| h.contains("--run-dir")), "{text}");
        assert!(e.is_usage());
        assert!(holder(&dir).is_some());
        drop(first);
        // Released (as by a process that died): the next writer gets it.
        let again = WriterLock::acquire(&dir).unwrap();
        assert!(again.path().ends_with(LOCK_FILE));
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

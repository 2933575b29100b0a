//! One Python worker process: starting it, talking to it, and noticing when it dies.

use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use maps_env::seed::fnv1a;
use serde::de::DeserializeOwned;

use crate::error::GymError;
use crate::protocol::{ErrorReply, OP_QUIT, STATUS_ERROR, STATUS_OK};

/// The worker script, embedded so that the binary runs without the repository checkout.
pub const WORKER_SCRIPT: &str = include_str!("../../../python/gym_worker.py");

/// How much of a worker's stderr is kept for error messages.
const STDERR_TAIL: usize = 8 * 1024;

/// The interpreter to run workers with: `$MAPS_PYTHON`, else `python3`.
pub fn python_interpreter() -> String {
    std::env::var("MAPS_PYTHON")
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "python3".into())
}

/// Writes the embedded worker script to a per-content file under the temp directory once per
/// process and returns its path (a file, rather than `python -c`, gives readable tracebacks).
fn worker_script() -> Result<&'static Path, std::io::Error> {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    if let Some(p) = PATH.get() {
        return Ok(p);
    }
    let dir =
        std::env::temp_dir().join(format!("maps-gym-{:016x}", fnv1a(WORKER_SCRIPT.as_bytes())));
    let path = dir.join("gym_worker.py");
    let current = std::fs::read_to_string(&path)
        .map(|s| s == WORKER_SCRIPT)
        .unwrap_or(false);
    if !current {
        std::fs::create_dir_all(&dir)?;
        // Written under a unique name and renamed, so concurrent processes never see half a file.
        let tmp = dir.join(format!("gym_worker.{}.tmp", std::process::id()));
        std::fs::write(&tmp, WORKER_SCRIPT)?;
        std::fs::rename(&tmp, &path)?;
    }
    Ok(PATH.get_or_init(|| path))
}

/// A running worker and the pipes to it.
pub(crate) struct Worker {
    /// The Gymnasium id, for error messages.
    id: String,
    python: String,
    child: Child,
    stdin: Option<ChildStdin>,
    /// Buffered so that a reply's status and header cost one system call; frames larger
    /// than the buffer are read straight into their destination.
    stdout: BufReader<ChildStdout>,
    stderr: Arc<Mutex<Vec<u8>>>,
    stderr_reader: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts `python gym_worker.py` for the Gymnasium id `id`.
    pub fn spawn(id: &str) -> Result<Worker, GymError> {
        let python = python_interpreter();
        let script = worker_script().map_err(|source| GymError::Protocol {
            id: id.into(),
            detail: format!("cannot write the worker script to the temp directory: {source}"),
        })?;
        let mut child = Command::new(&python)
            .arg(script)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|source| GymError::PythonNotFound {
                python: python.clone(),
                source,
            })?;
        let stdin = child.stdin.take();
        let stdout =
            BufReader::with_capacity(64 * 1024, child.stdout.take().expect("stdout is piped"));
        let mut err_pipe = child.stderr.take().expect("stderr is piped");
        let stderr = Arc::new(Mutex::new(Vec::new()));
        // The pipe must be drained or a chatty worker would block on a full stderr buffer.
        let tail = Arc::clone(&stderr);
        let stderr_reader = std::thread::Builder::new()
            .name(format!("gym-stderr-{}", child.id()))
            .spawn(move || {
                let mut buf = [0u8; 4096];
                while let Ok(n) = err_pipe.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    let mut t = tail.lock().unwrap_or_else(|e| e.into_inner());
                    t.extend_from_slice(&buf[..n]);
                    if t.len() > 2 * STDERR_TAIL {
                        let cut = t.len() - STDERR_TAIL;
                        t.drain(..cut);
                    }
                }
            })
            .ok();
        Ok(Worker {
            id: id.into(),
            python,
            child,
            stdin,
            stdout,
            stderr,
            stderr_reader,
        })
    }

    pub fn send(&mut self, bytes: &[u8]) -> Result<(), GymError> {
        let stdin = self
            .stdin
            .as_mut()
            .expect("stdin is open while the worker lives");
        match stdin.write_all(bytes) {
            Ok(()) => Ok(()),
            Err(_) => Err(self.crashed()),
        }
    }

    pub fn read_exact(&mut self, buf: &mut [u8]) -> Result<(), GymError> {
        match self.stdout.read_exact(buf) {
            Ok(()) => Ok(()),
            Err(_) => Err(self.crashed()),
        }
    }

    pub fn read_u8(&mut self) -> Result<u8, GymError> {
        let mut b = [0u8; 1];
        self.read_exact(&mut b)?;
        Ok(b[0])
    }

    /// Reads a status byte; on an error status reads the error reply and returns it as a
    /// typed error.
    pub fn read_status(&mut self) -> Result<(), GymError> {
        match self.read_u8()? {
            STATUS_OK => Ok(()),
            STATUS_ERROR => {
                let reply: ErrorReply = self.read_json_body()?;
                Err(self.to_error(reply))
            }
            other => Err(self.protocol(format!("unexpected status byte {other}"))),
        }
    }

    /// A reply of status, u32 length, JSON body.
    pub fn read_json<T: DeserializeOwned>(&mut self) -> Result<T, GymError> {
        self.read_status()?;
        self.read_json_body()
    }

    fn read_json_body<T: DeserializeOwned>(&mut self) -> Result<T, GymError> {
        let mut len = [0u8; 4];
        self.read_exact(&mut len)?;
        let mut body = vec![0u8; u32::from_le_bytes(len) as usize];
        self.read_exact(&mut body)?;
        serde_json::from_slice(&body).map_err(|e| {
            self.protocol(format!(
                "bad JSON reply ({e}): {}",
                String::from_utf8_lossy(&body)
            ))
        })
    }

    pub fn protocol(&self, detail: String) -> GymError {
        GymError::Protocol {
            id: self.id.clone(),
            detail,
        }
    }

    fn to_error(&self, r: ErrorReply) -> GymError {
        let id = r.id.clone().unwrap_or_else(|| self.id.clone());
        match r.kind.as_str() {
            "missing_package" => GymError::MissingPackage {
                python: self.python.clone(),
                package: r.package.unwrap_or_else(|| "gymnasium".into()),
                detail: r.message,
            },
            "unknown_id" => GymError::UnknownId {
                id,
                suggestions: r.suggestions,
            },
            "rom_unavailable" => GymError::RomUnavailable {
                id,
                game: r.game.unwrap_or_default(),
                detail: r.message,
            },
            "unsupported_space" => GymError::UnsupportedSpace {
                id,
                observation: r.observation.unwrap_or_default(),
                action: r.action.unwrap_or_default(),
            },
            "protocol" => GymError::Protocol {
                id,
                detail: r.message,
            },
            _ => GymError::WorkerFailed {
                id,
                message: r.message,
                traceback: r.traceback,
            },
        }
    }

    /// The error for a worker whose pipes broke: waits for it to exit and reports how, with
    /// the end of its stderr.
    pub fn crashed(&mut self) -> GymError {
        let status = match wait_for(&mut self.child, Duration::from_secs(5)) {
            Some(s) => s.to_string(),
            None => {
                let _ = self.child.kill();
                let _ = self.child.wait();
                "stopped answering; killed".into()
            }
        };
        // Once the process is gone its stderr closes; give the reader a moment to finish.
        if let Some(reader) = self.stderr_reader.take() {
            let deadline = Instant::now() + Duration::from_secs(2);
            while !reader.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if reader.is_finished() {
                let _ = reader.join();
            }
        }
        let tail = self.stderr.lock().unwrap_or_else(|e| e.into_inner());
        let text = String::from_utf8_lossy(&tail[tail.len().saturating_sub(STDERR_TAIL)..]);
        let text = text.trim_end();
        GymError::WorkerCrashed {
            id: self.id.clone(),
            pid: self.child.id(),
            status,
            stderr_tail: text.into(),
        }
    }

    /// The worker's process id (tests kill workers to check crash reports).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
}

fn wait_for(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + limit;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return Some(status),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
            _ => return None,
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        if let Some(mut stdin) = self.stdin.take() {
            let _ = stdin.write_all(&[OP_QUIT]);
            // Dropping stdin closes the pipe; the worker also exits on end of input.
        }
        if wait_for(&mut self.child, Duration::from_secs(2)).is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Asks a fresh worker for every registered Gymnasium id (after importing ale-py when present).
pub fn list_ids() -> Result<Vec<String>, GymError> {
    #[derive(serde::Deserialize)]
    struct Ids {
        ids: Vec<String>,
    }
    let mut w = Worker::spawn("(list)")?;
    w.send(&[crate::protocol::OP_LIST])?;
    let ids: Ids = w.read_json()?;
    Ok(ids.ids)
}

//! A run directory: the resolved `config.toml`, provenance in `run.json`, the record files
//! (see [`crate::metrics`]), `checkpoint/` and `replay/`.
//!
//! Opening a directory that already holds a run resumes it: the stored configuration must
//! equal the requested one (except `train.steps`, which may grow to extend a run), else the
//! run is refused with a key-by-key difference.

use std::fs;
use std::path::{Path, PathBuf};

use maps_config::{diff, parse_config_toml, to_toml_string, Config};
use serde_json::json;

use crate::checkpoint::write_atomic;
use crate::error::{io_err, ExperimentError};
use crate::lock::{hostname, WriterLock, LOCK_FILE};
use crate::time::now_rfc3339;

/// Keys that may differ between a run and its resume.
pub const RESUMABLE_KEYS: &[&str] = &["train.steps"];

const CONFIG: &str = "config.toml";
const RUN_JSON: &str = "run.json";

/// Where a run came from, for `run.json`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Provenance {
    /// The command line, program name first.
    pub command: Vec<String>,
    /// Version of the program.
    pub version: String,
    /// The device the agent computes on, in the agent's words (e.g. "cuda:0 (NVIDIA H100)").
    pub device: String,
    /// What the run is: `train`, `pretrain` or `finetune` (reports tell methods apart by it).
    pub kind: String,
    /// The source the program was built from.
    pub build: Build,
}

/// The commit a binary was built from, and whether its tracked files differed from it: read
/// when it was compiled (maps-cli's build script), so that a copy of the binary keeps naming
/// its own source whatever the checkout holds later. `None` where the source was no git
/// checkout.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Build {
    pub commit: Option<String>,
    pub dirty: Option<bool>,
}

impl Provenance {
    /// This process's command line with the given version, build, device and kind of run.
    pub fn current(version: &str, build: Build, device: &str, kind: &str) -> Self {
        Provenance {
            command: std::env::args().collect(),
            version: version.to_string(),
            device: device.to_string(),
            kind: kind.to_string(),
            build,
        }
    }
}

/// Whether [`RunDir::open`] started a new run or found one to resume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStart {
    Fresh,
    Resumed,
}

/// An open run directory, with its writer lock held (see [`crate::lock`]).
#[derive(Clone, Debug)]
pub struct RunDir {
    root: PathBuf,
    start: RunStart,
    _lock: WriterLock,
}

impl RunDir {
    /// Creates the run directory `root` for `config`, or reopens it to resume, and takes its
    /// writer lock: a second writer fails at once (see [`crate::lock`]).
    ///
    /// A missing or empty directory starts a new run (writing `config.toml` and `run.json`);
    /// a directory with a `config.toml` is resumed if its configuration equals `config`
    /// (see [`RESUMABLE_KEYS`]); any other non-empty directory is refused.
    pub fn open(
        root: &Path,
        config: &Config,
        provenance: &Provenance,
    ) -> Result<Self, ExperimentError> {
        let config_path = root.join(CONFIG);
        if root.exists() && !config_path.exists() {
            let mut entries = fs::read_dir(root).map_err(io_err("cannot list", root))?;
            // The lock file alone: a run that was starting (or died starting) here.
            if entries.any(|e| e.is_ok_and(|e| e.file_name() != LOCK_FILE)) {
                return Err(ExperimentError::NotARunDir {
                    dir: root.to_path_buf(),
                });
            }
        }
        fs::create_dir_all(root).map_err(io_err("cannot create", root))?;
        let lock = WriterLock::acquire(root)?;
        if config_path.exists() {
            let (stored, stored_value) = Self::read_config(root)?;
            let requested =
                toml::Value::try_from(config).expect("every Config is representable in TOML");
            let differences: Vec<_> = diff(&stored_value, &requested)
                .into_iter()
                .filter(|d| !RESUMABLE_KEYS.contains(&d.key.as_str()))
                .collect();
            if !differences.is_empty() {
                return Err(ExperimentError::ConfigChanged {
                    dir: root.to_path_buf(),
                    differences,
                });
            }
            if stored != *config {
                write_atomic(&config_path, config_text(config).as_bytes())?;
            }
            let run = RunDir {
                root: root.to_path_buf(),
                start: RunStart::Resumed,
                _lock: lock,
            };
            run.record_resume(provenance)?;
            return Ok(run);
        }
        write_atomic(&config_path, config_text(config).as_bytes())?;
        let run = RunDir {
            root: root.to_path_buf(),
            start: RunStart::Fresh,
            _lock: lock,
        };
        let info = json!({
            "kind": provenance.kind,
            "command": provenance.command,
            "cwd": std::env::current_dir().ok().map(|p| p.display().to_string()),
            "version": provenance.version,
            "git_commit": provenance.build.commit,
            "git_dirty": provenance.build.dirty,
            "device": provenance.device,
            "host": hostname(),
            "start_time": now_rfc3339(),
            "resumes": [],
        });
        write_atomic(
            &run.root.join(RUN_JSON),
            serde_json::to_string_pretty(&info)
                .expect("json")
                .as_bytes(),
        )?;
        Ok(run)
    }

    /// The configuration stored in the run directory `root`.
    pub fn read_config(root: &Path) -> Result<(Config, toml::Value), ExperimentError> {
        let path = root.join(CONFIG);
        if !path.exists() {
            let dir = root.to_path_buf();
            return Err(if root.exists() {
                ExperimentError::NotARunDir { dir }
            } else {
                ExperimentError::NoRunDir { dir }
            });
        }
        let text = fs::read_to_string(&path).map_err(io_err("cannot read", &path))?;
        parse_config_toml(&text, &path.display().to_string()).map_err(|source| {
            ExperimentError::StoredConfig {
                path: path.clone(),
                source: Box::new(source),
            }
        })
    }

    /// The directory itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Whether this opening started the run or resumed it.
    pub fn start(&self) -> RunStart {
        self.start
    }

    /// Appends a timestamped line to `log.txt` (a run that failed says why, after the
    /// loop that owned the file has ended).
    pub fn append_log(&self, line: &str) -> Result<(), ExperimentError> {
        use std::io::Write;
        let path = self.root.join("log.txt");
        let mut f = fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io_err("cannot open", &path))?;
        writeln!(f, "{} {line}", now_rfc3339()).map_err(io_err("cannot write", &path))?;
        f.sync_data().map_err(io_err("cannot sync", &path))
    }

    /// `replay/`, where the replay's chunks live.
    pub fn replay_dir(&self) -> PathBuf {
        self.root.join("replay")
    }

    fn record_resume(&self, provenance: &Provenance) -> Result<(), ExperimentError> {
        let path = self.root.join(RUN_JSON);
        let mut info: serde_json::Value = fs::read(&path)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_else(|| json!({ "resumes": [] }));
        let entry = json!({
            "time": now_rfc3339(),
            "command": provenance.command,
            "version": provenance.version,
            "git_commit": provenance.build.commit,
            "git_dirty": provenance.build.dirty,
            "device": provenance.device,
        });
        match info
            .get_mut("resumes")
            .and_then(serde_json::Value::as_array_mut)
        {
            Some(list) => list.push(entry),
            None => info["resumes"] = json!([entry]),
        }
        write_atomic(
            &path,
            serde_json::to_string_pretty(&info)
                .expect("json")
                .as_bytes(),
        )
    }
}

fn config_text(config: &Config) -> String {
    format!(
        "# The resolved configuration of this run, written by `maps train`.\n\
         # Re-running the same command resumes the run; a different configuration is refused.\n\n{}",
        to_toml_string(config)
    )
}

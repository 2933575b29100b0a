//! Errors of reading run directories and building reports.

use std::path::PathBuf;

use maps_error::{Diagnostic, ExitClass};

/// What a run directory looks like, for hints.
pub const RUN_DIR_SHAPE: &str = "a run directory is a folder with config.toml and metrics.jsonl, as `maps train --run-dir DIR` writes it";

/// Everything that can stop an evaluation, with what the caller needs to explain it. Every
/// variant has a hint ([`Diagnostic::hint`]).
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file or folder could not be read.
    #[error("cannot read {}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A report file could not be written.
    #[error("cannot write {}", .path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A path given to the report does not exist.
    #[error("{} does not exist", .path.display())]
    NoSuchFolder { path: PathBuf },

    /// A path given to the report is not a folder.
    #[error("{} is not a folder", .path.display())]
    NotAFolder { path: PathBuf },

    /// No run directory anywhere under the folders given.
    #[error("no run directories under {}", join_paths(.dirs))]
    NoRuns { dirs: Vec<PathBuf> },

    /// `config.toml` of a run does not parse or lacks a key the evaluation needs.
    #[error("{}: {reason}", .path.display())]
    BadConfig { path: PathBuf, reason: String },

    /// A JSON file of a run (run.json, transfer.json) does not parse.
    #[error("{} is not valid JSON: {reason}", .path.display())]
    BadJson { path: PathBuf, reason: String },

    /// `episodes.csv` does not start with the header the training loop writes.
    #[error("{} starts with `{found}`, not the header `{expected}`", .path.display())]
    BadEpisodesHeader {
        path: PathBuf,
        found: String,
        expected: &'static str,
    },

    /// `--baseline` names a method that no run has.
    #[error("no runs of method `{method}` (the baseline); methods found: {}", .known.join(", "))]
    UnknownBaseline { method: String, known: Vec<String> },

    /// A statistic was asked of no data.
    #[error("{what} needs at least {needed} values, got {got}")]
    TooFewValues {
        what: &'static str,
        needed: usize,
        got: usize,
    },
}

/// A file that cannot be read or written is a failure (exit code 1); every other error is in
/// the folders or flags given (exit code 2).
impl Diagnostic for EvalError {
    fn hint(&self) -> Option<String> {
        Some(match self {
            EvalError::Io { .. } => "check that the path exists and is readable".into(),
            EvalError::Write { .. } => "check that the output folder (--out) is writable".into(),
            EvalError::NoSuchFolder { .. } | EvalError::NotAFolder { .. } => {
                format!("pass folders that contain run directories ({RUN_DIR_SHAPE})")
            }
            EvalError::NoRuns { .. } => {
                format!("{RUN_DIR_SHAPE}; pass that folder or one above it")
            }
            EvalError::BadConfig { .. } => "a run's config.toml is written by `maps train`; \
                 restore it, or move the run out of the folders given"
                .into(),
            EvalError::BadJson { .. } => "the file is written whole by the training loop; \
                 restore it or move the run out of the folders given"
                .into(),
            EvalError::BadEpisodesHeader { .. } => "episodes.csv is written by `maps train`; \
                 restore it or delete it (it is optional)"
                .into(),
            EvalError::UnknownBaseline { .. } => "pass one of them to --baseline, or set \
                 `label` in the baseline runs' config"
                .into(),
            EvalError::TooFewValues { .. } => "add runs (seeds) or evaluation points".into(),
        })
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            EvalError::Io { .. } | EvalError::Write { .. } => ExitClass::Failure,
            _ => ExitClass::Usage,
        }
    }
}

/// The text of a run that could not be read, as [`crate::Discovery::skipped`] keeps it: the
/// message with its causes, then its hint on a line of its own.
pub(crate) fn skipped_reason(e: &EvalError) -> String {
    let text = maps_error::chain_message(e);
    match e.hint() {
        Some(hint) => format!("{text}\nhint: {hint}"),
        None => text,
    }
}

fn join_paths(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

pub(crate) fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> EvalError {
    let path = path.into();
    move |source| EvalError::Io { path, source }
}

pub(crate) fn write_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> EvalError {
    let path = path.into();
    move |source| EvalError::Write { path, source }
}

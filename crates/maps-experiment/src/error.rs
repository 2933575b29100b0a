//! Errors of run directories, checkpoints and the training loop.

use std::path::PathBuf;

use maps_config::Difference;
use maps_error::{io_cause, Diagnostic, DynError, ExitClass};

use crate::pool::PoolError;

/// Everything that can stop an experiment, with what the caller needs to explain it. The
/// message (`Display`) leaves each cause to the error chain, so that it is printed once; the
/// hint ([`Diagnostic::hint`]) is the one of the operation that failed.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A file operation failed.
    #[error("{action} {}", .path.display())]
    Io {
        /// What was being done, e.g. "cannot write".
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The run directory holds a run with a different configuration.
    #[error("{} holds a run with a different configuration:\n{}", .dir.display(), format_diff(.differences))]
    ConfigChanged {
        dir: PathBuf,
        differences: Vec<Difference>,
    },

    /// A run directory that does not exist.
    #[error("there is no run directory at {}", .dir.display())]
    NoRunDir { dir: PathBuf },

    /// Another process is writing the run directory.
    #[error("{} is being written by another process ({holder})", .dir.display())]
    Locked { dir: PathBuf, holder: String },

    /// A non-empty directory that is not a run directory.
    #[error("{} is not empty and is not a maps run directory (it has no config.toml)", .dir.display())]
    NotARunDir { dir: PathBuf },

    /// A run directory whose config.toml does not load.
    #[error("the configuration stored in {} does not load", .path.display())]
    StoredConfig {
        path: PathBuf,
        #[source]
        source: Box<maps_config::ConfigError>,
    },

    /// A checkpoint that is damaged or belongs to something else.
    #[error("checkpoint {} is unusable: {reason}", .path.display())]
    BadCheckpoint {
        path: PathBuf,
        reason: String,
        hint: String,
    },

    /// Every checkpoint of a run fails verification.
    #[error("the run's checkpoints are damaged: {} ({reason})", .file.display())]
    Damaged { file: PathBuf, reason: String },

    /// A run directory without a checkpoint where one is needed (e.g. `maps eval`).
    #[error("{} has no checkpoint yet", .dir.display())]
    NoCheckpoint { dir: PathBuf },

    /// The environment factory failed. Its error decides the class: a usage error when the
    /// user must fix something (an unknown id, a missing Python package or ROM), else a run
    /// failure (a worker that could not start).
    #[error("cannot make environment `{task}`")]
    MakeEnv {
        task: String,
        #[source]
        source: DynError,
    },

    /// An environment rejected a step or failed (e.g. its worker process died).
    #[error("environment `{task}` failed")]
    Env {
        task: String,
        #[source]
        source: PoolError,
    },

    /// The replay rejected a step or a sample.
    #[error(transparent)]
    Replay(#[from] maps_replay::ReplayError),

    /// The agent failed to save or load (the agent's own error, e.g. maps-agent's
    /// `CheckpointError`, is the source).
    #[error("the agent could not {action} {}", .path.display())]
    Agent {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: DynError,
    },

    /// The tasks of a run cannot share one replay and agent.
    #[error("the run's tasks do not fit together: {reason}")]
    Tasks { reason: String },

    /// Pre-training found no full sequence in its replay.
    #[error("the replay holds no sequence of train.length = {length} steps after the prefill ({prefill} steps per task, {envs} environments each)")]
    NoSequences {
        length: usize,
        prefill: u64,
        envs: usize,
    },

    /// The augmentation set or a batch could not be built.
    #[error(transparent)]
    Augment(maps_augment::AugmentError),

    /// An agent operation (Reptile's interpolation) failed.
    #[error("the agent could not {action}")]
    AgentOp {
        action: &'static str,
        #[source]
        source: DynError,
    },

    /// A loss or gradient norm became NaN or infinite.
    #[error("update {update} (step {step}) gave {term} = {value}; the run stopped without writing a checkpoint{}", .last_checkpoint.map(|s| format!(" (its last checkpoint, from step {s}, is intact)")).unwrap_or_default())]
    NonFinite {
        term: String,
        value: f64,
        step: u64,
        update: u64,
        last_checkpoint: Option<u64>,
    },

    /// The agent broke the [`crate::Agent`] contract.
    #[error("the agent returned {got} actions for {expected} environments")]
    AgentContract { got: usize, expected: usize },
}

/// The errors the user causes with arguments or configuration (a changed config, a wrong or
/// busy directory, tasks that do not fit, an augmentation or environment to fix) are usage
/// errors (exit code 2); a run that failed is a failure (exit code 1).
impl Diagnostic for ExperimentError {
    fn hint(&self) -> Option<String> {
        match self {
            ExperimentError::Io { source, .. } => disk_hint(source),
            ExperimentError::ConfigChanged { .. } => Some(
                "re-run with the same presets and --set values to resume, or pass a new \
                 --run-dir to start another run"
                    .into(),
            ),
            ExperimentError::NoRunDir { .. } => {
                Some("pass the --run-dir of a run that `maps train` wrote".into())
            }
            ExperimentError::Locked { .. } => Some(
                "wait for that run to finish, or stop it (Ctrl-C or kill; it checkpoints and \
                 resumes later); pass another --run-dir for a separate run"
                    .into(),
            ),
            ExperimentError::NotARunDir { .. } => {
                Some("pass a new or empty directory as --run-dir".into())
            }
            ExperimentError::StoredConfig { source, .. } => source.hint(),
            ExperimentError::BadCheckpoint { hint, .. } => Some(hint.clone()),
            ExperimentError::Damaged { .. } => Some(
                "restore that file from a copy of the run, or delete the run's checkpoint/ and \
                 checkpoint.prev/ to start it over (its other files are kept)"
                    .into(),
            ),
            ExperimentError::NoCheckpoint { .. } => Some(
                "a run writes its first checkpoint after train.save_every steps; wait for it or \
                 train longer"
                    .into(),
            ),
            ExperimentError::MakeEnv { source, .. } => source.hint(),
            ExperimentError::Env { source, .. } => source.hint(),
            ExperimentError::Replay(e) => e.hint(),
            // A full disk is the run's problem, whatever the agent was writing; any other
            // failure is the agent's to explain.
            ExperimentError::Agent { source, .. } => io_cause(source)
                .and_then(disk_hint)
                .or_else(|| source.hint()),
            ExperimentError::Tasks { .. } => Some(
                "pre-train on tasks with the same observation and action spaces (e.g. all \
                 MicroGrid, or all Atari at one frame size)"
                    .into(),
            ),
            ExperimentError::NoSequences { .. } => Some(
                "raise pretrain.prefill to at least train.length × train.envs, or lower \
                 train.length"
                    .into(),
            ),
            ExperimentError::Augment(e) => e.hint(),
            ExperimentError::AgentOp { source, .. } => source.hint(),
            ExperimentError::NonFinite { .. } => Some(
                "the updates diverged: lower the learning rates (agent.optim.model_lr, \
                 actor_lr, critic_lr) or the gradient clips, or use agent.precision = \"f32\" if \
                 it is \"bf16\"; a changed configuration is a new run (--run-dir), so start one, \
                 e.g. by fine-tuning from this run's checkpoint"
                    .into(),
            ),
            ExperimentError::AgentContract { .. } => None,
        }
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            ExperimentError::ConfigChanged { .. }
            | ExperimentError::Locked { .. }
            | ExperimentError::NoRunDir { .. }
            | ExperimentError::NotARunDir { .. }
            | ExperimentError::NoCheckpoint { .. }
            | ExperimentError::Tasks { .. }
            | ExperimentError::NoSequences { .. } => ExitClass::Usage,
            ExperimentError::MakeEnv { source, .. } => source.exit_class(),
            ExperimentError::Augment(e) => e.exit_class(),
            ExperimentError::Io { .. }
            | ExperimentError::StoredConfig { .. }
            | ExperimentError::BadCheckpoint { .. }
            | ExperimentError::Damaged { .. }
            | ExperimentError::Env { .. }
            | ExperimentError::Replay(_)
            | ExperimentError::Agent { .. }
            | ExperimentError::AgentOp { .. }
            | ExperimentError::NonFinite { .. }
            | ExperimentError::AgentContract { .. } => ExitClass::Failure,
        }
    }
}

/// The hint of a file operation that failed for want of space: the run can go on once there is
/// room. `None` for other failures, whose message and cause say enough.
fn disk_hint(source: &std::io::Error) -> Option<String> {
    (source.kind() == std::io::ErrorKind::StorageFull).then(|| {
        "the disk is full: free space on it (or move the run directory to a disk with room), \
         then run the same command again; it resumes from the last complete checkpoint"
            .into()
    })
}

/// `path` and `source` as an [`ExperimentError::Io`].
pub(crate) fn io_err(
    action: &'static str,
    path: impl Into<PathBuf>,
) -> impl FnOnce(std::io::Error) -> ExperimentError {
    let path = path.into();
    move |source| ExperimentError::Io {
        action,
        path,
        source,
    }
}

fn format_diff(differences: &[Difference]) -> String {
    let mut s = String::from("  key: stored -> requested");
    for d in differences {
        s.push_str("\n  ");
        s.push_str(&d.to_string());
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An agent's write error: its own hint, an I/O error as its cause.
    #[derive(Debug, thiserror::Error)]
    #[error("cannot write agent.bin")]
    struct Write {
        source: std::io::Error,
        hint: &'static str,
    }

    impl Diagnostic for Write {
        fn hint(&self) -> Option<String> {
            Some(self.hint.into())
        }
        fn exit_class(&self) -> ExitClass {
            ExitClass::Failure
        }
    }

    fn save(kind: std::io::ErrorKind, hint: &'static str) -> ExperimentError {
        ExperimentError::Agent {
            action: "save itself to",
            path: "ckpt/agent".into(),
            source: DynError::new(Write {
                source: kind.into(),
                hint,
            }),
        }
    }

    #[test]
    fn a_failed_save_gets_the_disk_hint_on_a_full_disk_and_the_agents_otherwise() {
        let full = save(std::io::ErrorKind::StorageFull, "is this a checkpoint?");
        assert_eq!(
            full.to_string(),
            "the agent could not save itself to ckpt/agent"
        );
        assert_eq!(
            maps_error::chain_message(&full),
            "the agent could not save itself to ckpt/agent: cannot write agent.bin: no storage \
             space"
        );
        assert!(
            full.hint()
                .is_some_and(|h| h.starts_with("the disk is full")),
            "{full:?}"
        );
        assert_eq!(full.exit_class(), ExitClass::Failure);
        let denied = save(
            std::io::ErrorKind::PermissionDenied,
            "check the permissions",
        );
        assert_eq!(denied.hint().as_deref(), Some("check the permissions"));
    }
}

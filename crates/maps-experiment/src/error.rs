//! Errors of run directories, checkpoints and the training loop.

use std::path::PathBuf;

use maps_config::Difference;

use crate::pool::MakePoolError;

/// Everything that can stop an experiment, with what the caller needs to explain it.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A file operation failed.
    #[error("{action} {}: {source}", .path.display())]
    Io {
        /// What was being done, e.g. "cannot write".
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The run directory holds a run with a different configuration.
    #[error("{} holds a run with a different configuration:\n{}\nhint: re-run with the same presets and --set values to resume, or pass a new --run-dir to start another run", .dir.display(), format_diff(.differences))]
    ConfigChanged {
        dir: PathBuf,
        differences: Vec<Difference>,
    },

    /// A run directory that does not exist.
    #[error("there is no run directory at {}\nhint: pass the --run-dir of a run that `maps train` wrote", .dir.display())]
    NoRunDir { dir: PathBuf },

    /// Another process is writing the run directory.
    #[error("{} is being written by another process ({holder})\nhint: wait for that run to finish, or stop it (Ctrl-C or kill; it checkpoints and resumes later); pass another --run-dir for a separate run", .dir.display())]
    Locked { dir: PathBuf, holder: String },

    /// A non-empty directory that is not a run directory.
    #[error("{} is not empty and is not a maps run directory (it has no config.toml)\nhint: pass a new or empty directory as --run-dir", .dir.display())]
    NotARunDir { dir: PathBuf },

    /// A run directory whose config.toml does not load.
    #[error("the configuration stored in {} does not load: {source}", .path.display())]
    StoredConfig {
        path: PathBuf,
        #[source]
        source: Box<maps_config::ConfigError>,
    },

    /// A checkpoint that is damaged or belongs to something else.
    #[error("checkpoint {} is unusable: {reason}\nhint: {hint}", .path.display())]
    BadCheckpoint {
        path: PathBuf,
        reason: String,
        hint: String,
    },

    /// Every checkpoint of a run fails verification.
    #[error("the run's checkpoints are damaged: {} ({reason})\nhint: restore that file from a copy of the run, or delete the run's checkpoint/ and checkpoint.prev/ to start it over (its other files are kept)", .file.display())]
    Damaged { file: PathBuf, reason: String },

    /// A run directory without a checkpoint where one is needed (e.g. `maps eval`).
    #[error("{} has no checkpoint yet\nhint: a run writes its first checkpoint after train.save_every steps; wait for it or train longer", .dir.display())]
    NoCheckpoint { dir: PathBuf },

    /// The environment factory failed: a usage error when the user must fix something
    /// ([`MakePoolError::Setup`], whose message and hint this one repeats), else a run
    /// failure whose cause is left to the error chain.
    #[error("cannot make environment `{task}`{}", setup_detail(.source))]
    MakeEnv {
        task: String,
        #[source]
        source: MakePoolError,
    },

    /// An environment rejected a step or failed (e.g. its worker process died). The message
    /// leaves the cause to the error chain (`{:#}`, or `maps`' "caused by" lines), so that it
    /// is printed once.
    #[error("environment `{task}` failed")]
    Env {
        task: String,
        #[source]
        source: anyhow::Error,
    },

    /// The replay rejected a step or a sample.
    #[error(transparent)]
    Replay(#[from] maps_replay::ReplayError),

    /// The agent failed to save or load.
    #[error("the agent could not {action} {}: {source:#}", .path.display())]
    Agent {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: anyhow::Error,
    },

    /// The tasks of a run cannot share one replay and agent.
    #[error("the run's tasks do not fit together: {reason}\nhint: pre-train on tasks with the same observation and action spaces (e.g. all MicroGrid, or all Atari at one frame size)")]
    Tasks { reason: String },

    /// Pre-training found no full sequence in its replay.
    #[error("the replay holds no sequence of train.length = {length} steps after the prefill ({prefill} steps per task, {envs} environments each)\nhint: raise pretrain.prefill to at least train.length × train.envs, or lower train.length")]
    NoSequences {
        length: usize,
        prefill: u64,
        envs: usize,
    },

    /// The augmentation set or a batch could not be built.
    #[error(transparent)]
    Augment(maps_augment::AugmentError),

    /// An agent operation (Reptile's interpolation) failed.
    #[error("the agent could not {action}: {source:#}")]
    AgentOp {
        action: &'static str,
        #[source]
        source: anyhow::Error,
    },

    /// A loss or gradient norm became NaN or infinite.
    #[error("update {update} (step {step}) gave {term} = {value}; the run stopped without writing a checkpoint{}\nhint: the updates diverged: lower the learning rates (agent.optim.model_lr, actor_lr, critic_lr) or the gradient clips, or use agent.precision = \"f32\" if it is \"bf16\"; a changed configuration is a new run (--run-dir), so start one, e.g. by fine-tuning from this run's checkpoint", .last_checkpoint.map(|s| format!(" (its last checkpoint, from step {s}, is intact)")).unwrap_or_default())]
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

impl ExperimentError {
    /// True for errors the user causes with arguments or configuration (exit code 2), as
    /// opposed to a run that failed.
    pub fn is_usage(&self) -> bool {
        use maps_augment::AugmentError as A;
        if let ExperimentError::Augment(e) = self {
            return matches!(
                e,
                A::UnknownAugmentation { .. }
                    | A::Unsupported { .. }
                    | A::BadSet { .. }
                    | A::BadParam { .. }
            );
        }
        matches!(
            self,
            ExperimentError::ConfigChanged { .. }
                | ExperimentError::Locked { .. }
                | ExperimentError::NoRunDir { .. }
                | ExperimentError::NotARunDir { .. }
                | ExperimentError::NoCheckpoint { .. }
                | ExperimentError::MakeEnv {
                    source: MakePoolError::Setup { .. },
                    ..
                }
                | ExperimentError::Tasks { .. }
                | ExperimentError::NoSequences { .. }
        )
    }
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

/// The part of [`ExperimentError::MakeEnv`]'s message after the task: the setup problem and
/// its hint, or nothing for a failure (its cause follows in the chain).
fn setup_detail(source: &MakePoolError) -> String {
    match source {
        MakePoolError::Setup { message, hint } => format!(": {message}\nhint: {hint}"),
        MakePoolError::Failed(_) => String::new(),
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

//! What can go wrong between the Rust side and a Python worker.

use std::io;

use maps_env::env::stderr_block;
use maps_env::EnvError;
use maps_error::{Diagnostic, ExitClass};

use crate::id::task_id_of;

/// The pinned packages the bridge is tested with (python/requirements-atari.txt).
pub const PIP_INSTALL: &str = "pip install gymnasium==1.4.0 ale-py==0.12.1";

/// Errors of the Gymnasium bridge. Each has a hint saying what to do ([`Diagnostic::hint`]);
/// the message (`Display`) is what went wrong.
#[derive(Debug, thiserror::Error)]
pub enum GymError {
    /// The interpreter could not be started.
    PythonNotFound {
        python: String,
        #[source]
        source: io::Error,
    },
    /// A Python package the environment needs is not installed.
    MissingPackage {
        python: String,
        package: String,
        detail: String,
    },
    /// No Gymnasium environment has this id.
    UnknownId {
        id: String,
        suggestions: Vec<String>,
    },
    /// ALE does not have the game's ROM.
    RomUnavailable {
        id: String,
        game: String,
        detail: String,
    },
    /// The environment's spaces are not ones the bridge carries.
    UnsupportedSpace {
        id: String,
        observation: String,
        action: String,
    },
    /// The worker process died (or stopped answering and was killed).
    WorkerCrashed {
        id: String,
        /// The worker's process id.
        pid: u32,
        /// How it ended, e.g. `signal: 9 (SIGKILL)` or `exit status: 1`.
        status: String,
        /// The end of what it wrote to stderr (empty when it wrote nothing).
        stderr_tail: String,
    },
    /// An exception inside the Gymnasium environment or the worker script.
    WorkerFailed {
        id: String,
        message: String,
        traceback: String,
    },
    /// The worker and this side disagree about the protocol.
    Protocol { id: String, detail: String },
    /// A task id that is not `gym:<id>`.
    InvalidTask { task: String },
    /// An `[env.atari]` setting out of range.
    InvalidConfig { detail: String },
    /// An action outside the environment's action space.
    InvalidAction { id: String, action: usize, n: usize },
    /// A step before the first reset or after the episode ended.
    NotReset { id: String },
    /// A vector of environments called with the wrong number of actions, or built from tasks
    /// with different spaces.
    VecMismatch { detail: String },
}

impl std::fmt::Display for GymError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text())
    }
}

/// What the user must fix before the environment can be made (a missing interpreter, package
/// or ROM, an unknown id, unsupported spaces, a bad setting or task list) is a usage error
/// (exit code 2); failures of a running or starting worker (a crash, an exception, a protocol
/// error) and refused calls are failures (exit code 1).
impl Diagnostic for GymError {
    fn hint(&self) -> Option<String> {
        Some(self.hint_text())
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            GymError::PythonNotFound { .. }
            | GymError::MissingPackage { .. }
            | GymError::UnknownId { .. }
            | GymError::RomUnavailable { .. }
            | GymError::UnsupportedSpace { .. }
            | GymError::InvalidTask { .. }
            | GymError::InvalidConfig { .. }
            | GymError::VecMismatch { .. } => ExitClass::Usage,
            GymError::WorkerCrashed { .. }
            | GymError::WorkerFailed { .. }
            | GymError::Protocol { .. }
            | GymError::InvalidAction { .. }
            | GymError::NotReset { .. } => ExitClass::Failure,
        }
    }
}

impl GymError {
    /// What went wrong (one or more lines, without the hint): the `Display` text.
    fn text(&self) -> String {
        match self {
            GymError::PythonNotFound { python, source } => {
                format!("cannot start the Python interpreter `{python}`: {source}")
            }
            GymError::MissingPackage {
                python,
                package,
                detail,
            } => {
                format!("Python package `{package}` is missing for `{python}` ({detail})")
            }
            GymError::UnknownId { id, .. } => {
                format!("no Gymnasium environment is registered as `{id}`")
            }
            GymError::RomUnavailable { id, game, detail } => {
                format!("the ROM of `{id}` (`{game}`) is not available: {detail}")
            }
            GymError::UnsupportedSpace {
                id,
                observation,
                action,
            } => format!(
                "`{id}` cannot be bridged: observation space {observation}, action space {action}"
            ),
            GymError::WorkerCrashed {
                id,
                pid,
                status,
                stderr_tail,
            } => format!(
                "the Python worker for `{id}` (pid {pid}) died ({status}){}",
                stderr_block(Some(stderr_tail))
            ),
            GymError::WorkerFailed {
                id,
                message,
                traceback,
            } => {
                let mut text = format!("the Python worker for `{id}` failed: {message}");
                if !traceback.trim().is_empty() {
                    text.push('\n');
                    text.push_str(traceback.trim_end());
                }
                text
            }
            GymError::Protocol { id, detail } => {
                format!("protocol error with the worker for `{id}`: {detail}")
            }
            GymError::InvalidTask { task } => format!("`{task}` is not a Gymnasium task id"),
            GymError::InvalidConfig { detail } => format!("invalid [env.atari] setting: {detail}"),
            GymError::InvalidAction { id, action, n } => {
                format!("action {action} is out of range for `{id}`'s {n} actions")
            }
            GymError::NotReset { id } => {
                format!("step called on `{id}` before reset, or after the episode ended")
            }
            GymError::VecMismatch { detail } => detail.clone(),
        }
    }

    /// What to do about it (every variant knows).
    fn hint_text(&self) -> String {
        match self {
            GymError::PythonNotFound { .. } => format!(
                "install Python 3.10 or newer and then `{PIP_INSTALL}`, or set MAPS_PYTHON to an \
                 interpreter that has them"
            ),
            GymError::MissingPackage {
                python, package, ..
            } => match package.as_str() {
                "gymnasium" | "ale-py" | "ale_py" | "numpy" => {
                    format!("`{python} -m {PIP_INSTALL}` (or `-r python/requirements-atari.txt`)")
                }
                other => format!(
                    "install the Python package that provides the module `{other}` for \
                     `{python}` (for a user-registered environment, the package that registers it)"
                ),
            },
            GymError::UnknownId { suggestions, .. } if suggestions.is_empty() => {
                "list the registered ids with `maps_gym::list_ids` or \
                 `python3 -c \"import gymnasium, ale_py; gymnasium.pprint_registry()\"`; an id of \
                 your own package is written `gym:my_pkg:MyEnv-v0`"
                    .into()
            }
            GymError::UnknownId { suggestions, .. } => {
                let list: Vec<String> = suggestions.iter().map(|s| format!("gym:{s}")).collect();
                format!("did you mean {}?", list.join(", "))
            }
            GymError::RomUnavailable { .. } => {
                "ALE runs only the ROMs it supports, and ale-py bundles them all (list them with \
                 `python3 -c \"from ale_py import roms; print(roms.get_all_rom_ids())\"`); a game \
                 ALE lacks needs a Gymnasium environment of its own (docs/atari.md)"
                    .into()
            }
            GymError::UnsupportedSpace { .. } => {
                "the bridge takes discrete actions and uint8 image observations of shape [H, W], \
                 [H, W, 1] or [H, W, 3]; wrap the environment (e.g. gymnasium's \
                 AddRenderObservation) and register the wrapped id"
                    .into()
            }
            GymError::WorkerCrashed { id, .. } => format!(
                "a signal (the OOM killer, a scheduler) or the environment itself ended the \
                 worker; run the same id directly in Python to see the failure, e.g. \
                 `python3 -c \"import gymnasium as g, ale_py; g.make('{id}').reset()\"`; \
                 a training command run again resumes from its last checkpoint"
            ),
            GymError::WorkerFailed { .. } => {
                "this is an exception inside the Gymnasium environment or the worker script".into()
            }
            GymError::Protocol { .. } => {
                "the worker script and the Rust side disagree; this is a bug in maps-gym".into()
            }
            GymError::InvalidTask { .. } => "Gymnasium task ids look like \
                 `gym:ALE/SpaceInvaders-v5` or `gym:my_pkg:MyEnv-v0`"
                .into(),
            GymError::InvalidConfig { .. } => {
                "see docs/atari.md for every key and its default".into()
            }
            GymError::InvalidAction { n, .. } => {
                format!("valid actions are 0..={}", n.saturating_sub(1))
            }
            GymError::NotReset { .. } => "call reset() first".into(),
            GymError::VecMismatch { .. } => "a vector of environments takes one action per \
                 environment and tasks that share one observation and action space"
                .into(),
        }
    }

    /// True for the errors that mean "Python, gymnasium or ale-py is not installed", which
    /// gated tests turn into a skip.
    pub fn is_missing_dependency(&self) -> bool {
        matches!(
            self,
            GymError::PythonNotFound { .. } | GymError::MissingPackage { .. }
        )
    }
}

/// The [`maps_env::Env`] form of a bridge error: refused calls stay refused calls, and every
/// failure of the worker becomes [`EnvError::Failed`] with its cause, the worker's stderr tail
/// when it died, and the hint.
impl From<GymError> for EnvError {
    fn from(e: GymError) -> EnvError {
        match e {
            GymError::InvalidAction { action, n, .. } => EnvError::InvalidAction { action, n },
            GymError::NotReset { .. } => EnvError::NotReset,
            GymError::WorkerCrashed {
                ref id,
                pid,
                ref status,
                ref stderr_tail,
            } => EnvError::Failed {
                id: task_id_of(id),
                cause: format!("the Python worker for `{id}` (pid {pid}) died ({status})"),
                stderr_tail: Some(stderr_tail.clone()),
                hint: e.hint_text(),
            },
            other => EnvError::Failed {
                id: other.task_id(),
                cause: other.text(),
                stderr_tail: None,
                hint: other.hint_text(),
            },
        }
    }
}

impl GymError {
    /// The task id (`gym:<id>`) the error is about, or a placeholder for errors of no task.
    fn task_id(&self) -> String {
        match self {
            GymError::UnknownId { id, .. }
            | GymError::RomUnavailable { id, .. }
            | GymError::UnsupportedSpace { id, .. }
            | GymError::WorkerCrashed { id, .. }
            | GymError::WorkerFailed { id, .. }
            | GymError::Protocol { id, .. }
            | GymError::InvalidAction { id, .. }
            | GymError::NotReset { id } => task_id_of(id),
            GymError::InvalidTask { task } => task.clone(),
            GymError::PythonNotFound { .. }
            | GymError::MissingPackage { .. }
            | GymError::InvalidConfig { .. }
            | GymError::VecMismatch { .. } => "gym:".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_error_has_a_hint_apart_from_its_message() {
        let errors = [
            GymError::UnknownId {
                id: "ALE/SpaceInvader-v5".into(),
                suggestions: vec![],
            },
            GymError::MissingPackage {
                python: "python3".into(),
                package: "ale-py".into(),
                detail: "No module named 'ale_py'".into(),
            },
            GymError::InvalidTask {
                task: "pong".into(),
            },
            GymError::WorkerCrashed {
                id: "x".into(),
                pid: 1,
                status: "signal: 9".into(),
                stderr_tail: "boom".into(),
            },
        ];
        for e in errors {
            assert!(!e.to_string().contains("hint:"), "{e}");
            assert!(e.hint().is_some_and(|h| !h.is_empty()), "{e}");
        }
    }

    #[test]
    fn suggestions_are_written_as_task_ids() {
        let e = GymError::UnknownId {
            id: "ALE/SpaceInvader-v5".into(),
            suggestions: vec!["ALE/SpaceInvaders-v5".into()],
        };
        assert_eq!(
            e.hint().as_deref(),
            Some("did you mean gym:ALE/SpaceInvaders-v5?"),
            "{e}"
        );
    }

    #[test]
    fn missing_ale_names_the_pinned_pip_command() {
        let e = GymError::MissingPackage {
            python: "python3".into(),
            package: "ale-py".into(),
            detail: String::new(),
        };
        assert!(e
            .hint()
            .unwrap()
            .contains("python3 -m pip install gymnasium==1.4.0 ale-py==0.12.1"));
        assert!(e.is_missing_dependency() && e.is_usage());
    }
}

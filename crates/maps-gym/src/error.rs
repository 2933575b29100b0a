//! What can go wrong between the Rust side and a Python worker.

use std::io;

/// The pinned packages the bridge is tested with (python/requirements-atari.txt).
pub const PIP_INSTALL: &str = "pip install gymnasium==1.4.0 ale-py==0.12.1";

/// Errors of the Gymnasium bridge. Each message ends with a `hint:` line saying what to do.
#[derive(Debug, thiserror::Error)]
pub enum GymError {
    #[error(
        "cannot start the Python interpreter `{python}`: {source}\n\
         hint: install Python 3.10 or newer and then `{PIP_INSTALL}`, or set MAPS_PYTHON to an \
         interpreter that has them"
    )]
    PythonNotFound {
        python: String,
        #[source]
        source: io::Error,
    },

    #[error("{}", missing_package(.python, .package, .detail))]
    MissingPackage {
        python: String,
        package: String,
        detail: String,
    },

    #[error("{}", unknown_id(.id, .suggestions))]
    UnknownId {
        id: String,
        suggestions: Vec<String>,
    },

    #[error(
        "the ROM of `{id}` (`{game}`) is not available: {detail}\n\
         hint: ALE runs only the ROMs it supports, and ale-py bundles them all (list them with \
         `python3 -c \"from ale_py import roms; print(roms.get_all_rom_ids())\"`); a game ALE \
         lacks needs a Gymnasium environment of its own (docs/atari.md)"
    )]
    RomUnavailable {
        id: String,
        game: String,
        detail: String,
    },

    #[error(
        "`{id}` cannot be bridged: observation space {observation}, action space {action}\n\
         hint: the bridge takes discrete actions and uint8 image observations of shape [H, W], \
         [H, W, 1] or [H, W, 3]; wrap the environment (e.g. gymnasium's AddRenderObservation) \
         and register the wrapped id"
    )]
    UnsupportedSpace {
        id: String,
        observation: String,
        action: String,
    },

    #[error(
        "the Python worker for `{id}` died ({status}); the end of its stderr:\n{stderr_tail}\n\
         hint: run the same id directly in Python to see the failure, e.g. \
         `python3 -c \"import gymnasium as g, ale_py; g.make('{id}').reset()\"`"
    )]
    WorkerCrashed {
        id: String,
        status: String,
        stderr_tail: String,
    },

    #[error(
        "the Python worker for `{id}` failed: {message}\n{traceback}\
         hint: this is an exception inside the Gymnasium environment or the worker script"
    )]
    WorkerFailed {
        id: String,
        message: String,
        traceback: String,
    },

    #[error(
        "protocol error with the worker for `{id}`: {detail}\n\
         hint: the worker script and the Rust side disagree; this is a bug in maps-gym"
    )]
    Protocol { id: String, detail: String },

    #[error(
        "`{task}` is not a Gymnasium task id\n\
         hint: Gymnasium task ids look like `gym:ALE/SpaceInvaders-v5` or `gym:my_pkg:MyEnv-v0`"
    )]
    InvalidTask { task: String },

    #[error("invalid [env.atari] setting: {detail}\nhint: see docs/atari.md for every key and its default")]
    InvalidConfig { detail: String },

    #[error(
        "action {action} is out of range for `{id}`'s {n} actions\n\
         hint: valid actions are 0..={max}",
        max = .n.saturating_sub(1)
    )]
    InvalidAction { id: String, action: usize, n: usize },

    #[error(
        "step called on `{id}` before reset, or after the episode ended\nhint: call reset() first"
    )]
    NotReset { id: String },

    #[error(
        "{detail}\nhint: a vector of environments takes one action per environment and tasks \
         that share one observation and action space"
    )]
    VecMismatch { detail: String },
}

fn missing_package(python: &str, package: &str, detail: &str) -> String {
    let hint = match package {
        "gymnasium" | "ale-py" | "ale_py" | "numpy" => {
            format!("`{python} -m {PIP_INSTALL}` (or `-r python/requirements-atari.txt`)")
        }
        other => format!(
            "install the Python package that provides the module `{other}` for `{python}` \
             (for a user-registered environment, the package that registers it)"
        ),
    };
    format!("Python package `{package}` is missing for `{python}` ({detail})\nhint: {hint}")
}

fn unknown_id(id: &str, suggestions: &[String]) -> String {
    let hint = if suggestions.is_empty() {
        "list the registered ids with `maps_gym::list_ids` or \
         `python3 -c \"import gymnasium, ale_py; gymnasium.pprint_registry()\"`; an id of your \
         own package is written `gym:my_pkg:MyEnv-v0`"
            .to_string()
    } else {
        let list: Vec<String> = suggestions.iter().map(|s| format!("gym:{s}")).collect();
        format!("did you mean {}?", list.join(", "))
    };
    format!("no Gymnasium environment is registered as `{id}`\nhint: {hint}")
}

impl GymError {
    /// True for the errors that mean "Python, gymnasium or ale-py is not installed", which
    /// gated tests turn into a skip.
    pub fn is_missing_dependency(&self) -> bool {
        matches!(
            self,
            GymError::PythonNotFound { .. } | GymError::MissingPackage { .. }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_has_a_hint() {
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
                status: "signal: 9".into(),
                stderr_tail: "boom".into(),
            },
        ];
        for e in errors {
            assert!(e.to_string().contains("\nhint: "), "{e}");
        }
    }

    #[test]
    fn suggestions_are_written_as_task_ids() {
        let e = GymError::UnknownId {
            id: "ALE/SpaceInvader-v5".into(),
            suggestions: vec!["ALE/SpaceInvaders-v5".into()],
        };
        assert!(
            e.to_string()
                .contains("did you mean gym:ALE/SpaceInvaders-v5?"),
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
            .to_string()
            .contains("python3 -m pip install gymnasium==1.4.0 ale-py==0.12.1"));
        assert!(e.is_missing_dependency());
    }
}

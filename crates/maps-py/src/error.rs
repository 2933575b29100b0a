//! Errors of the Python API, and which Python exception each one raises.
//!
//! Every error is a typed library error with a message, a hint and an exit class
//! ([`Diagnostic`]); the bindings turn it into a [`PyFailure`] — an exception class chosen by
//! the error's type (never by its text), the message of every error in its cause chain once,
//! and the hint — and raise that. A Rust panic is caught at the boundary and raised as a
//! `RuntimeError` ([`PyFailure::panic`]); it never unwinds into Python.

use maps_augment::{AugmentError, TaskError};
use maps_env::EnvError;
use maps_error::{chain_message, Diagnostic, ExitClass};

/// What the Python API refuses or fails on.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// A task id the registry or the augmentation catalog does not know, or augmentations that
    /// do not fit its base environment (the CLI's own error, "did you mean" included).
    #[error(transparent)]
    Task(Box<TaskError>),
    /// A `gym:` task: the package wraps the native worlds only.
    #[error("`{task}` is a Gymnasium task, which the maps package does not wrap")]
    GymTask { task: String },
    /// An observation mode that is not one of `known` (the task module's modes).
    #[error("unknown observation `{name}`{}", .suggestion.map(|s| format!("; did you mean `{s}`?")).unwrap_or_default())]
    UnknownObs {
        name: String,
        suggestion: Option<&'static str>,
        known: &'static [&'static str],
    },
    /// A vector environment of no environments.
    #[error("num_envs must be at least 1, not {0}")]
    NoEnvs(usize),
    /// A list of per-environment values (seeds, actions, a reset mask) of the wrong length.
    #[error("{what} has {got} entries for {want} environments")]
    Count {
        what: &'static str,
        got: usize,
        want: usize,
    },
    /// An action outside the task's action space (or negative).
    #[error("action {action} at {at} is out of range for the task's {n} actions")]
    Action { at: String, action: i64, n: usize },
    /// An array of the wrong shape.
    #[error("{what} has shape {got:?}, expected {want}")]
    Shape {
        what: &'static str,
        got: Vec<usize>,
        want: String,
    },
    /// An array of the wrong element type.
    #[error("{what} has dtype {got}, expected {want}")]
    Dtype {
        what: &'static str,
        got: String,
        want: &'static str,
    },
    /// An augmentation that redraws grid frames, asked for without the grid records.
    #[error("augmentation `{aug}` redraws the frames of `{task}` from each step's grid record, and no aux was given")]
    NoAux { aug: &'static str, task: String },
    /// An augmentation set (an id or a group) that does not parse or fit the task.
    #[error("in augmentation `{spec}` for task `{task}`: {error}")]
    Augment {
        spec: String,
        task: String,
        error: Box<AugmentError>,
    },
    /// A weight of the identity that is not finite and >= 0.
    #[error("identity_weight must be finite and >= 0, not {0}")]
    IdentityWeight(f64),
    /// An environment refused a call or broke.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// An object that panicked in an earlier call (its lock is poisoned).
    #[error("this {0} broke in an earlier call (an internal error) and cannot be used again")]
    Broken(&'static str),
}

impl From<TaskError> for ApiError {
    fn from(e: TaskError) -> Self {
        ApiError::Task(Box::new(e))
    }
}

impl Diagnostic for ApiError {
    fn hint(&self) -> Option<String> {
        Some(match self {
            ApiError::Task(e) => return e.hint(),
            ApiError::Augment { error, .. } => return error.hint(),
            ApiError::Env(e) => return e.hint(),
            ApiError::GymTask { task } => format!(
                "make it with gymnasium directly, e.g. gymnasium.make(\"{}\"); maps' native \
                 ids are {}",
                task.trim_start_matches("gym:")
                    .split('+')
                    .next()
                    .unwrap_or_default(),
                maps_env::registry::ids().join(", ")
            ),
            ApiError::UnknownObs { known, .. } => format!(
                "use one of {} (or None for the task's own)",
                known.join(", ")
            ),
            ApiError::NoEnvs(_) => "ask for one environment or more, e.g. num_envs=16".into(),
            ApiError::Action { n, .. } => {
                format!("actions are integers 0..={}", n.saturating_sub(1))
            }
            ApiError::Count { .. } => "give one value per environment, or a single value".into(),
            ApiError::Shape { .. } => {
                "arrays are [T, ...] for one sequence or [B, T, ...] for a batch, with the \
                 task's observation shape last (maps.make(task).observation_space.shape)"
                    .into()
            }
            ApiError::Dtype { .. } => {
                "convert it first (observations stay uint8 and are never converted here, so \
                 that nothing larger than the batch is copied)"
                    .into()
            }
            ApiError::NoAux { .. } => {
                "record aux with the observations (maps.make(task, aux=True) or \
                 maps.make_vec(..., aux=True) put each step's record in info[\"aux\"]) and pass \
                 it as aux=, or name augmentations that need none"
                    .into()
            }
            ApiError::Broken(_) => {
                "make a new one (and please report the call that broke it)".into()
            }
            ApiError::IdentityWeight(_) => {
                "leave it None for the builder's default (the mean weight of the set: the \
                 identity is drawn with probability 1/(n+1)), or 0 to never draw it"
                    .into()
            }
        })
    }

    /// Refused calls are usage errors; a broken environment or an augmentation that failed on
    /// its data is a failure.
    fn exit_class(&self) -> ExitClass {
        match self {
            ApiError::Task(e) => e.exit_class(),
            ApiError::Augment { error, .. } => error.exit_class(),
            ApiError::Env(e) => e.exit_class(),
            ApiError::Broken(_) => ExitClass::Failure,
            _ => ExitClass::Usage,
        }
    }
}

/// The Python exception an error raises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PyKind {
    /// `ValueError`: a bad id, key, value or action.
    Value,
    /// `TypeError`: an array of the wrong shape or dtype.
    Type,
    /// `gymnasium.error.ResetNeeded`: a step before the first reset.
    ResetNeeded,
    /// `RuntimeError`: the environment or the library broke.
    Runtime,
}

/// An error on its way to Python: the exception class, the message and the hint.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PyFailure {
    pub kind: PyKind,
    /// Every message of the error's cause chain, once.
    pub message: String,
    pub hint: Option<String>,
}

impl PyFailure {
    /// The exception `error` raises, chosen by its type: shapes and dtypes are `TypeError`s,
    /// every other refused call a `ValueError` (a step before reset: `ResetNeeded`), a broken
    /// environment or a failed augmentation a `RuntimeError`.
    pub fn of(error: &ApiError) -> PyFailure {
        let kind = match error {
            ApiError::Shape { .. } | ApiError::Dtype { .. } => PyKind::Type,
            ApiError::Env(EnvError::NotReset) => PyKind::ResetNeeded,
            ApiError::Env(EnvError::InvalidAction { .. }) => PyKind::Value,
            ApiError::Env(EnvError::Failed { .. }) => PyKind::Runtime,
            // A grid record that does not decode is the caller's data, like a bad value.
            ApiError::Augment { error, .. }
                if matches!(
                    **error,
                    AugmentError::Aux(_) | AugmentError::MissingAux { .. }
                ) =>
            {
                PyKind::Value
            }
            e if e.is_usage() => PyKind::Value,
            _ => PyKind::Runtime,
        };
        PyFailure {
            kind,
            message: chain_message(error),
            hint: error.hint(),
        }
    }

    /// A panic caught at the boundary: a bug, raised as a `RuntimeError`.
    pub fn panic(payload: &(dyn std::any::Any + Send)) -> PyFailure {
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".into());
        PyFailure {
            kind: PyKind::Runtime,
            message: format!("internal error in maps: {what}"),
            hint: Some(
                "this is a bug in maps, not in the call; the object that raised it may be in \
                 any state, so make a new one (and please report the call)"
                    .into(),
            ),
        }
    }

    /// The exception's text: the message, then `hint: …` on its own line, as the CLI prints
    /// them.
    pub fn text(&self) -> String {
        match &self.hint {
            Some(h) => format!("{}\nhint: {h}", self.message),
            None => self.message.clone(),
        }
    }
}

impl From<ApiError> for PyFailure {
    fn from(e: ApiError) -> Self {
        PyFailure::of(&e)
    }
}

/// Runs `f`, turning a panic into [`PyFailure::panic`] and an error into its [`PyFailure`].
pub fn guarded<T>(f: impl FnOnce() -> Result<T, ApiError>) -> Result<T, PyFailure> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r.map_err(PyFailure::from),
        Err(payload) => Err(PyFailure::panic(payload.as_ref())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_ids_are_value_errors_with_the_clis_did_you_mean() {
        let e = crate::task::make("microgird", 0, None).err().unwrap();
        let f = PyFailure::of(&e);
        assert_eq!(f.kind, PyKind::Value);
        assert_eq!(f.message, "unknown environment id `microgird`");
        assert!(
            f.text().contains("\nhint: did you mean `microgrid`?"),
            "{}",
            f.text()
        );
        let e = crate::task::make("microgrid+hflp", 0, None).err().unwrap();
        let f = PyFailure::of(&e);
        assert_eq!(f.kind, PyKind::Value);
        assert!(f.message.contains("did you mean `hflip`?"), "{}", f.message);
    }

    #[test]
    fn shapes_and_dtypes_are_type_errors() {
        let shape = ApiError::Shape {
            what: "obs",
            got: vec![3, 4],
            want: "[B, T, 7, 7, 3]".into(),
        };
        assert_eq!(PyFailure::of(&shape).kind, PyKind::Type);
        let dtype = ApiError::Dtype {
            what: "obs",
            got: "float32".into(),
            want: "uint8",
        };
        assert_eq!(PyFailure::of(&dtype).kind, PyKind::Type);
        assert!(PyFailure::of(&dtype).hint.unwrap().contains("convert"));
    }

    #[test]
    fn env_errors_map_to_their_gymnasium_exceptions() {
        let kind = |e: EnvError| PyFailure::of(&ApiError::Env(e)).kind;
        assert_eq!(kind(EnvError::NotReset), PyKind::ResetNeeded);
        assert_eq!(
            kind(EnvError::InvalidAction { action: 9, n: 7 }),
            PyKind::Value
        );
        let failed = EnvError::Failed {
            id: "x".into(),
            cause: "gone".into(),
            stderr_tail: None,
            hint: "h".into(),
        };
        assert_eq!(kind(failed), PyKind::Runtime);
    }

    #[test]
    fn panics_are_caught_and_become_runtime_errors() {
        let r: Result<(), PyFailure> = guarded(|| panic!("boom {}", 7));
        let f = r.unwrap_err();
        assert_eq!(f.kind, PyKind::Runtime);
        assert_eq!(f.message, "internal error in maps: boom 7");
        assert!(f.hint.is_some());
        assert_eq!(guarded(|| Ok(3)), Ok(3));
    }
}

//! Errors of the augmentation crate.

use maps_env::grid_aux::AuxError;
use maps_error::{Diagnostic, ExitClass};

/// What can go wrong naming, configuring or applying augmentations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AugmentError {
    #[error("unknown augmentation `{name}`{}", .suggestion.map(|s| format!("; did you mean `{s}`?")).unwrap_or_default())]
    UnknownAugmentation {
        name: String,
        suggestion: Option<&'static str>,
        /// Every augmentation id, for the hint.
        known: Vec<&'static str>,
    },
    #[error("augmentation `{aug}` cannot be applied to a {target}: {reason}")]
    Unsupported {
        aug: &'static str,
        target: String,
        reason: &'static str,
    },
    #[error("augmentation set `{spec}` is not valid: {reason}")]
    BadSet { spec: String, reason: String },
    #[error("parameter `{aug}.{param}` = {value} is out of range: {reason}")]
    BadParam {
        aug: &'static str,
        param: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("augmentation `{aug}` needs the grid world's auxiliary record, which this step lacks")]
    MissingAux { aug: &'static str },
    #[error(transparent)]
    Aux(#[from] AuxError),
    #[error("a fixed batch plan is not valid: {reason}")]
    BadPlan { reason: String },
    #[error(transparent)]
    Replay(#[from] maps_replay::ReplayError),
    /// The environment an augmentation was shown on failed (the gallery's episodes).
    #[error(transparent)]
    Env(#[from] maps_env::EnvError),
}

/// Naming, weighting or parameterising augmentations wrongly is a usage error (exit code 2);
/// a record, plan, replay or environment that fails while augmenting is a failure (exit code 1).
impl Diagnostic for AugmentError {
    fn hint(&self) -> Option<String> {
        match self {
            AugmentError::UnknownAugmentation { known, .. } => {
                Some(format!("known augmentations: {}", known.join(", ")))
            }
            AugmentError::Unsupported { .. } => Some(
                "pick augmentations that fit this observation (`maps augment list` says which \
                 fit what), or use a group (P, D, S, P+D, P+D+S), which keeps only the ones \
                 that fit"
                    .into(),
            ),
            AugmentError::BadSet { .. } => Some(
                "write a comma-separated list of augmentation ids or groups (P, D, S, P+D, \
                 P+D+S, none), each optionally weighted as `id:weight`, e.g. `P+D+S` or \
                 `hflip:2,random-noop:1`"
                    .into(),
            ),
            AugmentError::BadParam { .. } => {
                Some("see docs/augmentations.md for each parameter's range and default".into())
            }
            AugmentError::MissingAux { aug } => Some(format!(
                "fill the replay from a grid world with aux_len = the length of env.aux(), or \
                 drop `{aug}` for this task"
            )),
            AugmentError::BadPlan { .. } => Some(
                "a plan names a task of the builder and an augmentation of that task's set".into(),
            ),
            AugmentError::Aux(e) => e.hint(),
            AugmentError::Replay(e) => e.hint(),
            AugmentError::Env(e) => e.hint(),
        }
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            AugmentError::UnknownAugmentation { .. }
            | AugmentError::Unsupported { .. }
            | AugmentError::BadSet { .. }
            | AugmentError::BadParam { .. } => ExitClass::Usage,
            AugmentError::MissingAux { .. }
            | AugmentError::Aux(_)
            | AugmentError::BadPlan { .. }
            | AugmentError::Replay(_)
            | AugmentError::Env(_) => ExitClass::Failure,
        }
    }
}

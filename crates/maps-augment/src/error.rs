//! Errors of the augmentation crate.

use maps_env::grid_aux::AuxError;

/// What can go wrong naming, configuring or applying augmentations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AugmentError {
    #[error("unknown augmentation `{name}`{}\nhint: known augmentations: {}", .suggestion.map(|s| format!("; did you mean `{s}`?")).unwrap_or_default(), crate::catalog::AugId::ALL.map(|a| a.name()).join(", "))]
    UnknownAugmentation {
        name: String,
        suggestion: Option<&'static str>,
    },
    #[error("augmentation `{aug}` cannot be applied to a {target}: {reason}\nhint: pick augmentations that fit this observation (`maps augment list` says which fit what), or use a group (P, D, S, P+D, P+D+S), which keeps only the ones that fit")]
    Unsupported {
        aug: &'static str,
        target: String,
        reason: &'static str,
    },
    #[error("augmentation set `{spec}` is not valid: {reason}\nhint: write a comma-separated list of augmentation ids or groups (P, D, S, P+D, P+D+S, none), each optionally weighted as `id:weight`, e.g. `P+D+S` or `hflip:2,random-noop:1`")]
    BadSet { spec: String, reason: String },
    #[error("parameter `{aug}.{param}` = {value} is out of range: {reason}\nhint: see docs/augmentations.md for each parameter's range and default")]
    BadParam {
        aug: &'static str,
        param: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("augmentation `{aug}` needs the grid world's auxiliary record, which this step lacks\nhint: fill the replay from a grid world with aux_len = the length of env.aux(), or drop `{aug}` for this task")]
    MissingAux { aug: &'static str },
    #[error("{0}")]
    Aux(#[from] AuxError),
    #[error("a fixed batch plan is not valid: {reason}\nhint: a plan names a task of the builder and an augmentation of that task's set")]
    BadPlan { reason: String },
    #[error(transparent)]
    Replay(#[from] maps_replay::ReplayError),
    /// The environment an augmentation was shown on failed (the gallery's episodes).
    #[error(transparent)]
    Env(#[from] maps_env::EnvError),
}

//! Augmented task ids: `base+aug1+aug2…`, accepted wherever a task id is (every training
//! command resolves task ids through [`make_task`]).

use maps_env::registry::{self, RegistryError};
use maps_env::Env;
use maps_error::{Diagnostic, ExitClass};

use crate::augmentation::{Augmentation, TaskInfo};
use crate::catalog::AugId;
use crate::error::AugmentError;
use crate::params::AugmentParams;
use crate::wrapper::AugmentedEnv;

/// Why a task id could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error(transparent)]
    Base(#[from] RegistryError),
    #[error("in task `{task}`: {error}")]
    Augment { task: String, error: AugmentError },
}

/// The hint and class of the registry's or the augmentation's error.
impl Diagnostic for TaskError {
    fn hint(&self) -> Option<String> {
        match self {
            TaskError::Base(e) => e.hint(),
            TaskError::Augment { error, .. } => error.hint(),
        }
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            TaskError::Base(e) => e.exit_class(),
            TaskError::Augment { error, .. } => error.exit_class(),
        }
    }
}

/// A task id split into its base environment and augmentation ids.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TaskId {
    pub base: String,
    pub augs: Vec<AugId>,
}

impl TaskId {
    /// Parses `base+aug1+aug2…`; the base is everything before the first `+`.
    pub fn parse(id: &str) -> Result<TaskId, AugmentError> {
        let mut parts = id.split('+');
        let base = parts.next().unwrap_or_default().to_string();
        let augs = parts
            .map(|p| AugId::parse(p.trim()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(TaskId { base, augs })
    }
}

/// Makes task `id` with the default augmentation parameters.
pub fn make_task(id: &str, seed: u64) -> Result<Box<dyn Env>, TaskError> {
    make_task_with(id, seed, &AugmentParams::default())
}

/// Makes task `id`: the base environment from the registry, wrapped in its augmentations (in
/// the order written) with `params`. A plain base id returns the base environment.
pub fn make_task_with(
    id: &str,
    seed: u64,
    params: &AugmentParams,
) -> Result<Box<dyn Env>, TaskError> {
    let parsed = TaskId::parse(id).map_err(|error| TaskError::Augment {
        task: id.to_string(),
        error,
    })?;
    let base = registry::make(&parsed.base, seed)?;
    wrap_task(id, base, seed, params)
}

/// The augmented task ids over the native environment `base`: `base+aug` for every
/// augmentation that fits it (in catalog order), then the chain of all of them
/// (`base+aug1+aug2+…`). The fuzz and the conformance check run over these.
pub fn augmented_ids(base: &str) -> Result<Vec<String>, TaskError> {
    let env = registry::make(base, 0)?;
    let fitting = Augmentation::fitting(&TaskInfo::of_env(env.as_ref()), &AugmentParams::default());
    let names: Vec<&str> = fitting.iter().map(|a| a.id.name()).collect();
    let mut ids: Vec<String> = names.iter().map(|n| format!("{base}+{n}")).collect();
    if names.len() > 1 {
        ids.push(format!("{base}+{}", names.join("+")));
    }
    Ok(ids)
}

/// Wraps `base`, an environment already made for the base part of task `id` (by the registry,
/// or by another source such as the Gymnasium bridge), in the augmentations that `id` names.
pub fn wrap_task(
    id: &str,
    base: Box<dyn Env>,
    seed: u64,
    params: &AugmentParams,
) -> Result<Box<dyn Env>, TaskError> {
    let wrap = |error| TaskError::Augment {
        task: id.to_string(),
        error,
    };
    let parsed = TaskId::parse(id).map_err(wrap)?;
    params.validate().map_err(wrap)?;
    if parsed.augs.is_empty() {
        return Ok(base);
    }
    let chain = parsed
        .augs
        .iter()
        .map(|&a| Augmentation::new(a, params))
        .collect();
    Ok(Box::new(
        AugmentedEnv::new(base, id.to_string(), chain, seed).map_err(wrap)?,
    ))
}

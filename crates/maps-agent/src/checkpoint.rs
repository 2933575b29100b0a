//! Checkpoint files: named tensors in safetensors, written atomically, read back with every
//! name and shape checked; loading a subset of components into a fresh agent (spec §6).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use maps_config::Component;
use maps_error::{Diagnostic, ExitClass};
use tch::Tensor;

/// Errors reading or writing checkpoints. The message names the file; the cause (an
/// [`std::io::Error`], a safetensors error) follows in the error chain.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file system refused: a missing file, no permission, a full disk.
    #[error("cannot {action} {}", .path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// A file that is not a safetensors file (reading), or tensors safetensors cannot hold
    /// (writing).
    #[error("cannot {action} {}", .path.display())]
    Format {
        action: &'static str,
        path: PathBuf,
        source: tch::TchError,
    },
    #[error("{} has no tensor {name}", .path.display())]
    Missing { path: PathBuf, name: String },
    #[error("tensor {name} in {} has shape {found:?}, but this agent's has shape {expected:?}", .path.display())]
    Shape {
        path: PathBuf,
        name: String,
        expected: Vec<i64>,
        found: Vec<i64>,
    },
    #[error("{} has tensor {name} that this agent does not know", .path.display())]
    Unexpected { path: PathBuf, name: String },
    #[error("no parameter of this agent starts with {prefix:?}")]
    UnknownPrefix { prefix: String },
}

/// A checkpoint that is not this agent's and a file that does not exist are the user's to fix (exit code 2); a file system that fails otherwise
/// (a full disk, no permission) is a failure (exit code 1). The hints belong to the
/// operation: a write never gets a hint about what is being read.
impl Diagnostic for CheckpointError {
    fn hint(&self) -> Option<String> {
        match self {
            CheckpointError::Io { source, .. } => match source.kind() {
                std::io::ErrorKind::StorageFull => {
                    Some("the disk is full: free space on it".into())
                }
                _ => None,
            },
            CheckpointError::Format { action, .. } => {
                (*action == "read").then(|| "is this a maps agent checkpoint (safetensors)?".into())
            }
            CheckpointError::Missing { .. } => Some(
                "the checkpoint was written by an agent with another architecture or version; \
                 compare the configs"
                    .into(),
            ),
            CheckpointError::Shape { .. } => Some(
                "the source run used another architecture; its config must match (agent.rssm, \
                 agent.encoder, ...)"
                    .into(),
            ),
            CheckpointError::Unexpected { .. } => Some(
                "the checkpoint was written by an agent with another architecture or version"
                    .into(),
            ),
            CheckpointError::UnknownPrefix { .. } => {
                Some("component prefixes look like \"world_model.rssm.gru.\" or \"actor.\"".into())
            }
        }
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            CheckpointError::Io { source, .. } if source.kind() != std::io::ErrorKind::NotFound => {
                ExitClass::Failure
            }
            CheckpointError::Format { action, .. } if *action != "read" => ExitClass::Failure,
            _ => ExitClass::Usage,
        }
    }
}

/// A tch error of `action` on `path` as a checkpoint error: the file system's own error (a full
/// disk, a missing file) as [`CheckpointError::Io`], with the [`std::io::Error`] that
/// safetensors wraps taken out; anything else as [`CheckpointError::Format`].
fn tch_error(action: &'static str, path: &Path, error: tch::TchError) -> CheckpointError {
    let path = path.to_owned();
    match error {
        tch::TchError::Io(source)
        | tch::TchError::SafeTensorError {
            err: safetensors::SafeTensorError::IoError(source),
            ..
        } => CheckpointError::Io {
            action,
            path,
            source,
        },
        source => CheckpointError::Format {
            action,
            path,
            source,
        },
    }
}

/// Writes `tensors` to `path` through a temporary file in the same directory and a rename, so
/// that `path` is either the old file or the complete new one.
pub fn write_atomic(path: &Path, tensors: &[(String, Tensor)]) -> Result<(), CheckpointError> {
    let tmp = path.with_extension("safetensors.tmp");
    // safetensors wants contiguous CPU tensors.
    let cpu: Vec<(String, Tensor)> = tensors
        .iter()
        .map(|(n, t)| {
            (
                n.clone(),
                t.detach().to_device(tch::Device::Cpu).contiguous(),
            )
        })
        .collect();
    Tensor::write_safetensors(&cpu, &tmp).map_err(|e| tch_error("write", &tmp, e))?;
    let file = std::fs::File::open(&tmp).map_err(|source| CheckpointError::Io {
        action: "open",
        path: tmp.clone(),
        source,
    })?;
    file.sync_all().map_err(|source| CheckpointError::Io {
        action: "sync",
        path: tmp.clone(),
        source,
    })?;
    std::fs::rename(&tmp, path).map_err(|source| CheckpointError::Io {
        action: "rename into",
        path: path.to_owned(),
        source,
    })
}

/// Reads every tensor of a safetensors file.
pub fn read(path: &Path) -> Result<BTreeMap<String, Tensor>, CheckpointError> {
    if !path.exists() {
        return Err(CheckpointError::Io {
            action: "read",
            path: path.to_owned(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        });
    }
    let tensors = Tensor::read_safetensors(path).map_err(|e| tch_error("read", path, e))?;
    Ok(tensors.into_iter().collect())
}

/// The prefix of an agent parameter's name in a checkpoint file (`param.<name>`).
pub const PARAM_PREFIX: &str = "param.";

/// The parameters of an agent checkpoint file, by their names without [`PARAM_PREFIX`]
/// (optimizer state and other tensors left out).
pub fn read_params(path: &Path) -> Result<BTreeMap<String, Tensor>, CheckpointError> {
    Ok(read(path)?
        .into_iter()
        .filter_map(|(k, v)| Some((k.strip_prefix(PARAM_PREFIX)?.to_string(), v)))
        .collect())
}

/// Copies `source[prefix + name]` into every `targets[name]`, after checking all of them: a
/// missing tensor or a shape mismatch fails before anything is changed.
pub fn copy_checked(
    path: &Path,
    source: &BTreeMap<String, Tensor>,
    prefix: &str,
    targets: &[(String, Tensor)],
) -> Result<(), CheckpointError> {
    for (name, t) in targets {
        let key = format!("{prefix}{name}");
        let src = source.get(&key).ok_or_else(|| CheckpointError::Missing {
            path: path.to_owned(),
            name: key.clone(),
        })?;
        if src.size() != t.size() {
            return Err(CheckpointError::Shape {
                path: path.to_owned(),
                name: key,
                expected: t.size(),
                found: src.size(),
            });
        }
    }
    tch::no_grad(|| {
        for (name, t) in targets {
            let src = &source[&format!("{prefix}{name}")];
            t.shallow_clone()
                .copy_(&src.to_device(t.device()).to_kind(t.kind()));
        }
    });
    Ok(())
}

/// What [`load_components`] did (the experiment crate's type: the fine-tuning run records it
/// in `transfer.json`).
pub use maps_experiment::component::LoadReport;

/// Loads the parameters (`param.<name>` in the file) whose names start with one of `prefixes`
/// into `vars`, and leaves the others fresh. Fails with the tensor's name when a selected
/// parameter is missing or mis-shaped in the source, or when a prefix selects nothing.
pub fn load_components(
    path: &Path,
    vars: &HashMap<String, Tensor>,
    prefixes: &[&str],
) -> Result<LoadReport, CheckpointError> {
    let source = read(path)?;
    for prefix in prefixes {
        if !vars.keys().any(|n| n.starts_with(prefix)) {
            return Err(CheckpointError::UnknownPrefix {
                prefix: prefix.to_string(),
            });
        }
    }
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    let mut report = LoadReport::default();
    let mut targets = vec![];
    for name in names {
        if prefixes.iter().any(|p| name.starts_with(p)) {
            targets.push((name.clone(), vars[name].shallow_clone()));
            report.loaded.push(name.clone());
        } else {
            report.fresh.push(name.clone());
        }
    }
    copy_checked(path, &source, PARAM_PREFIX, &targets)?;
    Ok(report)
}

/// The component table: which parameters make up each component of spec §6
/// ([`maps_config::Component`]: named, parsed and held by the config), by the prefixes of their
/// names (the module tree of [`crate::agent::Dreamer`]).
pub trait ComponentPrefixes {
    /// Parameter-name prefixes of this component.
    fn prefixes(self) -> &'static [&'static str];
}

impl ComponentPrefixes for Component {
    fn prefixes(self) -> &'static [&'static str] {
        match self {
            Component::Representation => &["world_model.encoder.", "world_model.rssm.posterior."],
            Component::Transition => &[
                "world_model.rssm.img_in.",
                "world_model.rssm.gru.",
                "world_model.rssm.prior.",
            ],
            Component::Reward => &["world_model.reward."],
            Component::Decoder => &["world_model.decoder."],
            Component::Discount => &["world_model.discount."],
            Component::Actor => &["actor."],
            Component::Critic => &["critic.", "slow_critic."],
        }
    }
}

/// The parameter prefixes of `components`, in order.
pub fn prefixes_of(components: &[Component]) -> Vec<&'static str> {
    components
        .iter()
        .flat_map(|c| c.prefixes())
        .copied()
        .collect()
}

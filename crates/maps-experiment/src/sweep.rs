//! Experiment files (`configs/experiments/*.toml`) and their expansion into runs: one file
//! per thesis experiment declares runs (sources, pre-training, fine-tuning arms) × seeds at a
//! named scale (`smoke`, `cpu`, `paper`), with the pre-train → fine-tune chains between them.
//! `maps sweep` prints, runs or submits the expanded list; every run is an ordinary `maps train
//! | pretrain | finetune` command line with its own run directory, so skipping finished runs
//! and resuming interrupted ones is what re-running a command already does.
//!
//! # File format
//! ```toml
//! name = "ablation-same-task"
//! description = "…"
//! [scales.cpu]
//! presets = ["microgrid-cpu"]
//! seeds = [0, 1]
//! sets = []                       # --set values of every run at this scale
//! [[runs]]
//! name = "source"                 # run directory <root>/<name>/<run name>-seed<seed>
//! command = "train"               # train | pretrain | finetune
//! task = "microgrid"
//! steps = { cpu = 80000, paper = 225000 }    # any field may be a table keyed by scale
//! seeds = "all"                   # "all" (default), "first", or a list
//! scales = ["cpu", "paper"]       # the scales the entry runs at (default: all)
//! [[runs]]
//! name = "S+P"
//! command = "finetune"
//! from = "source"                 # the run it transfers from
//! components = "S+P"
//! task = "microgrid"
//! steps = { cpu = 40000, paper = 225000 }
//! [[runs]]
//! each = { aug = ["hflip", "random-noop"] }  # one entry per value, `{aug}` replaced in every string
//! name = "{aug}-S+P"
//! label = "S+P"                   # the method name of reports (default: the name)
//! command = "finetune"
//! from = "source"
//! components = "S+P"
//! task = "microgrid+{aug}"
//! ```
//! A fine-tuning run transfers from the source run of its own seed (paired, spec §5), or from
//! the one run of a source with a single seed.
//! `each` with several variables expands to every combination, the variable used first in the
//! name outermost.
//! configs/experiments/README.md describes every field.
//!
//! # How a file is read
//! serde reads the file as a `FileSpec` (`schema.rs`), its `[[runs]]` entries kept as written
//! so that `each` can rewrite their strings (`each.rs`); each expanded entry is then read as a
//! `RunSpec` and made into runs (`expansion.rs`). Any field of a run may be written per scale
//! (`PerScale`). A value that does not have its field's type is kept as written (`Written`),
//! so that the message names the run, shows the value and gives the field written right
//! (`FieldType`). A run's status comes from its directory (`status.rs`); the listing quotes
//! its command line for a shell (`quoting.rs`); [`slurm`] writes its job arrays as scripts.

mod each;
mod expansion;
mod quoting;
mod schema;
pub mod slurm;
mod status;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use maps_error::{Diagnostic, ExitClass};

pub use quoting::shell_words;
pub use schema::{Command, SLURM_KEYS};
pub use status::{status, RunStatus};

/// Errors in an experiment file: the user's to fix (exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("cannot read experiment file {}", .path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A mistake in the file: `reason` names the run, field or key, `hint` the fix.
    #[error("experiment file {} is not valid: {reason}", .path.display())]
    Invalid {
        path: PathBuf,
        reason: String,
        hint: String,
    },
}

impl Diagnostic for SweepError {
    fn hint(&self) -> Option<String> {
        match self {
            SweepError::Read { .. } => Some(
                "check the path; the thesis' experiment files are configs/experiments/*.toml"
                    .into(),
            ),
            SweepError::Invalid { hint, .. } => Some(hint.clone()),
        }
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Usage
    }
}

/// A mistake in a file, before [`Sweep::parse`] adds the file's path: what is wrong (naming
/// the run) and how to fix it.
#[derive(Debug)]
struct Invalid {
    reason: String,
    hint: String,
}

fn invalid(reason: impl Into<String>, hint: impl Into<String>) -> Invalid {
    Invalid {
        reason: reason.into(),
        hint: hint.into(),
    }
}

/// `"; did you mean `x`?"` where one of `candidates` is close to `word`, else nothing.
fn did_you_mean<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> String {
    maps_env::suggest::closest(word, candidates)
        .map(|s| format!("; did you mean `{s}`?"))
        .unwrap_or_default()
}

/// One run of an expanded experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRun {
    /// Position in the expanded list (the `--index` of `maps sweep`, a Slurm array index).
    pub index: usize,
    /// `<run name>-seed<seed>`, also the run directory's name.
    pub id: String,
    /// The run entry's name (after `each` substitution).
    pub name: String,
    /// The method label of reports (`--label`): the entry's `label`, else its name.
    pub label: String,
    pub seed: u64,
    pub command: Command,
    pub run_dir: PathBuf,
    /// Index of the run it transfers from.
    pub depends_on: Option<usize>,
    /// The budget the file sets (agent steps, or updates for `pretrain`), if it sets one.
    pub budget: Option<u64>,
    /// The `maps` arguments, subcommand first.
    pub args: Vec<String>,
}

/// An experiment file expanded at one scale.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    pub name: String,
    pub description: String,
    pub scale: String,
    /// `<root>/<name>`: where every run directory goes.
    pub dir: PathBuf,
    pub runs: Vec<SweepRun>,
    /// The file's `[slurm]` resources at this scale, keyed as in the file ([`SLURM_KEYS`]).
    pub slurm: BTreeMap<String, String>,
}

impl Sweep {
    /// Reads `path` and expands it at `scale` with run directories under `root`.
    pub fn load(path: &Path, scale: &str, root: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|source| SweepError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path, scale, root)
    }

    /// Expands the experiment file `text` (read from `path`, for messages).
    pub fn parse(text: &str, path: &Path, scale: &str, root: &Path) -> Result<Self, SweepError> {
        expansion::expand(text, scale, root).map_err(|Invalid { reason, hint }| {
            SweepError::Invalid {
                path: path.to_path_buf(),
                reason,
                hint,
            }
        })
    }
}

impl Sweep {
    /// The expanded list as the dry run of `maps sweep` prints it: a header, then per run its
    /// index, id, `status(run)` when that gives one, the run it waits for, and its command.
    /// Without statuses it is the expansion alone (the golden files of the shipped
    /// experiments, `crates/maps-experiment/tests/golden/experiments/`).
    pub fn listing(&self, status: &dyn Fn(&SweepRun) -> Option<String>) -> String {
        let mut text = format!(
            "# {} at scale {}: {} runs under {}\n",
            self.name,
            self.scale,
            self.runs.len(),
            self.dir.display()
        );
        if !self.description.is_empty() {
            text.push_str(&format!("# {}\n", self.description));
        }
        for run in &self.runs {
            let status = status(run).map(|s| format!(" {s}")).unwrap_or_default();
            let after = run
                .depends_on
                .map(|d| format!(" (after {})", self.runs[d].id))
                .unwrap_or_default();
            text.push_str(&format!(
                "[{}] {}{status}{after}\n    maps {}\n",
                run.index,
                run.id,
                shell_words(&run.args)
            ));
        }
        text
    }
}

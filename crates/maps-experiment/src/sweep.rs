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
//! serde reads the file as a [`FileSpec`], its `[[runs]]` entries kept as written so that
//! `each` can rewrite their strings ([`expand_each`]); each expanded entry is then read as a
//! [`RunSpec`]. Any field of a run may be written per scale ([`PerScale`]). A value that does
//! not have its field's type is kept as written ([`Written`]), so that the message names the
//! run, shows the value and gives the field written right ([`FieldType`]).

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};

use maps_error::{Diagnostic, ExitClass};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer};
use toml::Value;

use crate::checkpoint::locate;
use crate::error::ExperimentError;
use crate::run_dir::RunDir;
use crate::state::LoopState;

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

// ---------------------------------------------------------------------------------------------
// The file as written.

/// The file as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    name: String,
    #[serde(default)]
    description: String,
    scales: BTreeMap<String, ScaleSpec>,
    /// Resources of every Slurm array task. Its keys are checked against [`SLURM_KEYS`] when
    /// the file is expanded, so that the message can list them and suggest one.
    #[serde(default)]
    slurm: BTreeMap<String, PerScale<Word>>,
    /// The `[[runs]]` entries as written: [`expand_each`] rewrites their strings, then each
    /// is read as a [`RunSpec`].
    runs: Vec<BTreeMap<String, Value>>,
}

/// One `[scales.<name>]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScaleSpec {
    presets: Vec<String>,
    seeds: Vec<u64>,
    #[serde(default)]
    sets: Vec<String>,
}

/// The name and command of a `[[runs]]` entry after `each`, read before its other fields
/// ([`RunSpec`]) so that every later message can name the run and say what its command takes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunHead {
    name: Option<PerScale<Text>>,
    command: Option<PerScale<Command>>,
}

/// The other fields of a `[[runs]]` entry after `each` (configs/experiments/README.md, "Fields
/// of a run"). Every field is optional to serde: which commands take which field is
/// [`RUN_FIELDS`], and what a run needs is checked where it is expanded, so that every
/// message names the run.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunSpec {
    label: Option<PerScale<Text>>,
    /// Not per scale: it says at which scales the entry exists.
    scales: Option<Written<Vec<String>>>,
    seeds: Option<PerScale<Seeds>>,
    sets: Option<PerScale<Sets>>,
    task: Option<PerScale<Text>>,
    steps: Option<PerScale<Budget>>,
    tasks: Option<PerScale<Text>>,
    method: Option<PerScale<Text>>,
    augment: Option<PerScale<Text>>,
    holdout: Option<PerScale<Text>>,
    updates: Option<PerScale<Budget>>,
    from: Option<PerScale<Text>>,
    components: Option<PerScale<Text>>,
    freeze: Option<PerScale<Text>>,
}

/// Fields a run entry may have, per command: the fields of [`RunHead`] and [`RunSpec`].
const RUN_FIELDS: &[(&str, &[Command])] = &[
    ("name", ALL_COMMANDS),
    ("label", ALL_COMMANDS),
    ("command", ALL_COMMANDS),
    ("scales", ALL_COMMANDS),
    ("seeds", ALL_COMMANDS),
    ("sets", ALL_COMMANDS),
    ("task", &[Command::Train, Command::Finetune]),
    ("steps", &[Command::Train, Command::Finetune]),
    ("tasks", &[Command::Pretrain]),
    ("method", &[Command::Pretrain]),
    ("augment", &[Command::Pretrain]),
    ("holdout", &[Command::Pretrain]),
    ("updates", &[Command::Pretrain]),
    ("from", &[Command::Finetune]),
    ("components", &[Command::Finetune]),
    ("freeze", &[Command::Finetune]),
];

const ALL_COMMANDS: &[Command] = &[Command::Train, Command::Pretrain, Command::Finetune];

// ---------------------------------------------------------------------------------------------
// Values.

/// A field's value for every scale (`steps = 200`) or per scale (`steps = { smoke = 200, cpu =
/// 80000 }`). A table is always read as per scale: no field's own value is a table.
#[derive(Clone, Debug)]
enum PerScale<T> {
    All(Written<T>),
    ByScale(BTreeMap<String, Written<T>>),
}

impl<T> PerScale<T> {
    /// The value at `scale`, `None` where a table has none for it; `Err` names a key of the
    /// table that is not one of the file's `scales` (a misspelt scale).
    fn at<'a>(
        &'a self,
        scale: &str,
        scales: &BTreeMap<String, ScaleSpec>,
    ) -> Result<Option<&'a Written<T>>, &'a str> {
        match self {
            PerScale::All(value) => Ok(Some(value)),
            PerScale::ByScale(by) => match by.keys().find(|s| !scales.contains_key(*s)) {
                Some(unknown) => Err(unknown),
                None => Ok(by.get(scale)),
            },
        }
    }
}

impl<'de, T: DeserializeOwned> Deserialize<'de> for PerScale<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(match Value::deserialize(d)? {
            Value::Table(by) => PerScale::ByScale(
                by.into_iter()
                    .map(|(scale, v)| (scale, Written::new(v)))
                    .collect(),
            ),
            value => PerScale::All(Written::new(value)),
        })
    }
}

/// A value as written: of its field's type `T`, or else kept as the TOML it was, so that the
/// message about it can show it (serde would stop at it with a message that names no run).
#[derive(Clone, Debug)]
struct Written<T>(Result<T, Value>);

impl<T: DeserializeOwned> Written<T> {
    fn new(value: Value) -> Self {
        Written(value.clone().try_into().map_err(|_| value))
    }
}

impl<'de, T: DeserializeOwned> Deserialize<'de> for Written<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Value::deserialize(d).map(Written::new)
    }
}

/// The type of a run's field, and what a message about a value of another type says: "run
/// `x` has steps = -5, not a whole number", with the hint.
trait FieldType: DeserializeOwned {
    /// What a value of the field is.
    const EXPECTED: &'static str;
    /// The hint: the field written right.
    const EXAMPLE: &'static str;
}

/// A string, a number or a list of them: the one string a flag takes (`tasks = ["a", "b"]` is
/// `--task a,b`).
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
enum Text {
    One(Word),
    List(Vec<Word>),
}

impl FieldType for Text {
    const EXPECTED: &'static str = "a string, a number or a list of them";
    const EXAMPLE: &'static str =
        "e.g. task = \"microgrid\", tasks = [\"microgrid\", \"microgrid+hflip\"]";
}

impl fmt::Display for Text {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Text::One(word) => word.fmt(f),
            Text::List(words) => {
                let words: Vec<String> = words.iter().map(Word::to_string).collect();
                f.write_str(&words.join(","))
            }
        }
    }
}

/// A string or a whole number, as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
enum Word {
    Str(String),
    Int(i64),
}

impl fmt::Display for Word {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Word::Str(s) => f.write_str(s),
            Word::Int(i) => i.fmt(f),
        }
    }
}

/// `seeds`: the scale's (`"all"`), the scale's first (`"first"`), or a list.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
enum Seeds {
    OfScale(SeedsOfScale),
    List(Vec<u64>),
}

#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(rename_all = "lowercase")]
enum SeedsOfScale {
    All,
    First,
}

impl FieldType for Seeds {
    const EXPECTED: &'static str = "\"all\", \"first\" or a list of non-negative integers";
    const EXAMPLE: &'static str = "seeds = [0, 1, 2]";
}

/// `sets`: `--set KEY=VALUE` values, after the scale's.
#[derive(Clone, Debug, Deserialize)]
#[serde(transparent)]
struct Sets(Vec<String>);

impl FieldType for Sets {
    const EXPECTED: &'static str = "a list of KEY=VALUE strings";
    const EXAMPLE: &'static str = "sets = [\"train.prefill=5000\"]";
}

/// `steps` (agent steps) or `updates` (world-model updates).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(transparent)]
struct Budget(u64);

impl FieldType for Budget {
    const EXPECTED: &'static str = "a whole number";
    const EXAMPLE: &'static str = "a budget is a whole number, e.g. steps = 80000";
}

// ---------------------------------------------------------------------------------------------
// The expansion.

/// The command of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Command {
    Train,
    Pretrain,
    Finetune,
}

impl Command {
    pub fn name(self) -> &'static str {
        match self {
            Command::Train => "train",
            Command::Pretrain => "pretrain",
            Command::Finetune => "finetune",
        }
    }
}

impl FieldType for Command {
    const EXPECTED: &'static str = "train, pretrain or finetune";
    const EXAMPLE: &'static str = "command is one of train, pretrain, finetune";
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

/// The keys of a file's `[slurm]` table: resources of every array task, each the `sbatch`
/// option of that name (`cpus_per_task` is `--cpus-per-task`).
pub const SLURM_KEYS: &[&str] = &[
    "partition",
    "time",
    "cpus_per_task",
    "mem",
    "gres",
    "account",
    "qos",
    "constraint",
];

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
        Self::expand(text, scale, root).map_err(|Invalid { reason, hint }| SweepError::Invalid {
            path: path.to_path_buf(),
            reason,
            hint,
        })
    }

    /// [`Sweep::parse`] before the file's path is added to the error.
    fn expand(text: &str, scale: &str, root: &Path) -> Result<Self, Invalid> {
        let file: FileSpec = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        let Some(at) = file.scales.get(scale) else {
            return Err(invalid(
                format!(
                    "it has no scale `{scale}`{}",
                    did_you_mean(scale, file.scales.keys().map(String::as_str))
                ),
                format!("pick one of: {}", scale_names(&file.scales)),
            ));
        };
        let dir = root.join(&file.name);
        let mut expansion = Expansion {
            scale,
            scales: &file.scales,
            at,
            dir: dir.clone(),
            runs: Vec::new(),
            by_name: BTreeMap::new(),
            skipped: BTreeSet::new(),
        };
        for entry in expand_each(&file.runs)? {
            expansion.add(entry)?;
        }
        let runs = expansion.runs;
        let slurm = slurm_at(&file.slurm, scale, &file.scales)?;
        Ok(Sweep {
            name: file.name,
            description: file.description,
            scale: scale.to_string(),
            dir,
            runs,
            slurm,
        })
    }
}

/// A TOML or schema error in one line: where, and what (toml's own text spans several lines,
/// with the line quoted).
fn toml_error(text: &str, e: &toml::de::Error) -> Invalid {
    let at = e
        .span()
        .map(|span| {
            let before = &text[..span.start.min(text.len())];
            let line_start = before.rfind('\n').map_or(0, |i| i + 1);
            let line = before.matches('\n').count() + 1;
            let column = before[line_start..].chars().count() + 1;
            format!("line {line}, column {column}: ")
        })
        .unwrap_or_default();
    let message = e.message().trim().replace('\n', "; ");
    invalid(
        format!("{at}{message}"),
        "see configs/experiments/README.md for the format",
    )
}

/// The file's scale names, for hints.
fn scale_names(scales: &BTreeMap<String, ScaleSpec>) -> String {
    scales.keys().cloned().collect::<Vec<_>>().join(", ")
}

/// `what` (a field of a run, a `[slurm]` key) has a value for a scale the file lacks.
fn unknown_scale(what: &str, unknown: &str, scales: &BTreeMap<String, ScaleSpec>) -> Invalid {
    invalid(
        format!(
            "{what} has a value for scale `{unknown}`, which the file does not have{}",
            did_you_mean(unknown, scales.keys().map(String::as_str))
        ),
        format!("its scales are: {}", scale_names(scales)),
    )
}

/// The runs expanded so far, and what later entries look up in them.
struct Expansion<'a> {
    scale: &'a str,
    /// The file's scales.
    scales: &'a BTreeMap<String, ScaleSpec>,
    /// The scale being expanded.
    at: &'a ScaleSpec,
    dir: PathBuf,
    runs: Vec<SweepRun>,
    /// Entry name → its runs' seeds and indices, in seed order.
    by_name: BTreeMap<String, Vec<(u64, usize)>>,
    /// Entries left out at this scale (their `scales` lacks it).
    skipped: BTreeSet<String>,
}

/// An entry's values at the scale being expanded, ready to make one run per seed.
struct Entry {
    name: String,
    label: String,
    command: Command,
    seeds: Vec<u64>,
    /// A fine-tuning run's source: the seeds and indices of its runs.
    source: Option<Vec<(u64, usize)>>,
    budget: Option<u64>,
    /// The command's own flags, in order (a fine-tuning run's `--from` apart: it depends on
    /// the seed).
    flags: Vec<(&'static str, String)>,
    /// The scale's `--set` values, then the entry's.
    sets: Vec<String>,
}

impl Expansion<'_> {
    /// Adds the runs of one expanded entry, or records it as left out at this scale.
    fn add(&mut self, mut entry: BTreeMap<String, Value>) -> Result<(), Invalid> {
        let head = ["name", "command"]
            .into_iter()
            .filter_map(|key| entry.remove_entry(key))
            .collect();
        let (name, command) = self.identify(head)?;
        for key in entry.keys() {
            check_field(&name, command, key)?;
        }
        // Every key is one of RUN_FIELDS (checked above), so serde refuses none.
        let spec: RunSpec = typed(entry).map_err(|e| {
            invalid(
                format!("run `{name}`: {}", e.message()),
                "see configs/experiments/README.md for the fields",
            )
        })?;
        self.check_name(&name)?;
        if !self.runs_here(&name, &spec)? {
            self.skipped.insert(name);
            return Ok(());
        }
        let entry = self.read(name, command, &spec)?;
        self.push_runs(entry)
    }

    /// A reader of an entry's fields at this scale whose messages name `run` ("run `x`", or
    /// "a run" while the name is not known).
    fn fields(&self, run: String) -> Fields<'_> {
        Fields {
            run,
            scale: self.scale,
            scales: self.scales,
        }
    }

    /// The entry's name and command from its `name` and `command` fields.
    fn identify(&self, head: BTreeMap<String, Value>) -> Result<(String, Command), Invalid> {
        // Only `name` and `command` are here, and any value is kept as written: serde refuses
        // nothing.
        let head: RunHead =
            typed(head).map_err(|e| invalid(e.message(), "see configs/experiments/README.md"))?;
        let name = self
            .fields("a run".into())
            .text("name", &head.name)?
            .ok_or_else(|| invalid("a run has no `name`", "name every [[runs]] entry"))?;
        let command = *self
            .fields(format!("run `{name}`"))
            .get("command", &head.command)?
            .ok_or_else(|| invalid(format!("run `{name}` has no `command`"), Command::EXAMPLE))?;
        Ok((name, command))
    }

    /// A new name, unique in the file, that can name a directory.
    fn check_name(&self, name: &str) -> Result<(), Invalid> {
        if self.by_name.contains_key(name) || self.skipped.contains(name) {
            return Err(invalid(
                format!("two runs are named `{name}`"),
                "give every run its own name (with `each`, put its variables in the name: name = \"{task}-S+P\")",
            ));
        }
        if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
            return Err(invalid(
                format!("run name `{name}` cannot name a directory"),
                "use letters, digits and - _ + . (no slashes)",
            ));
        }
        Ok(())
    }

    /// Whether the entry runs at this scale: its `scales` names it (default: every scale).
    fn runs_here(&self, name: &str, spec: &RunSpec) -> Result<bool, Invalid> {
        let Some(Written(scales)) = &spec.scales else {
            return Ok(true);
        };
        let names = scales.as_ref().map_err(|v| {
            invalid(
                format!("run `{name}` has scales = {v}, not a list of scale names"),
                "scales = [\"smoke\", \"paper\"]",
            )
        })?;
        if let Some(unknown) = names.iter().find(|n| !self.scales.contains_key(*n)) {
            return Err(invalid(
                format!(
                    "run `{name}` names scale `{unknown}`, which the file does not have{}",
                    did_you_mean(unknown, self.scales.keys().map(String::as_str))
                ),
                format!("its scales are: {}", scale_names(self.scales)),
            ));
        }
        Ok(names.iter().any(|n| n == self.scale))
    }

    /// The entry's values at this scale.
    fn read(&self, name: String, command: Command, spec: &RunSpec) -> Result<Entry, Invalid> {
        let at = self.fields(format!("run `{name}`"));
        let label = at
            .text("label", &spec.label)?
            .unwrap_or_else(|| name.clone());
        let seeds = match at.get("seeds", &spec.seeds)? {
            None | Some(Seeds::OfScale(SeedsOfScale::All)) => self.at.seeds.clone(),
            Some(Seeds::OfScale(SeedsOfScale::First)) => {
                self.at.seeds.iter().take(1).copied().collect()
            }
            Some(Seeds::List(seeds)) => seeds.clone(),
        };
        let source = match command {
            Command::Finetune => Some(self.source(&name, at.text("from", &spec.from)?)?),
            _ => None,
        };
        let mut sets = self.at.sets.clone();
        if let Some(Sets(more)) = at.get("sets", &spec.sets)? {
            sets.extend(more.iter().cloned());
        }
        let budget = match command {
            Command::Pretrain => at.get("updates", &spec.updates)?,
            _ => at.get("steps", &spec.steps)?,
        };
        let budget = budget.map(|b| b.0);
        let flags = command_flags(&at, command, spec, budget)?;
        Ok(Entry {
            name,
            label,
            command,
            seeds,
            source,
            budget,
            flags,
            sets,
        })
    }

    /// The runs of the entry a fine-tuning run transfers from (`from`), declared above it.
    fn source(&self, name: &str, from: Option<String>) -> Result<Vec<(u64, usize)>, Invalid> {
        let from = from.ok_or_else(|| {
            invalid(
                format!("fine-tuning run `{name}` has no `from`"),
                "name the run it transfers from, declared above it",
            )
        })?;
        if self.skipped.contains(&from) {
            return Err(invalid(
                format!(
                    "run `{name}` transfers from `{from}`, which does not run at scale `{}`",
                    self.scale
                ),
                "give both runs the same `scales`",
            ));
        }
        self.by_name.get(&from).cloned().ok_or_else(|| {
            invalid(
                format!("run `{name}` transfers from `{from}`, which is not declared above it"),
                "declare source runs before the runs that fine-tune from them",
            )
        })
    }

    /// One run per seed of the entry.
    fn push_runs(&mut self, entry: Entry) -> Result<(), Invalid> {
        let mut indices = Vec::new();
        for &seed in &entry.seeds {
            let index = self.runs.len();
            let id = format!("{}-seed{seed}", entry.name);
            let run_dir = self.dir.join(&id);
            let depends_on = match &entry.source {
                Some(source) => Some(source_of_seed(&entry.name, source, seed)?),
                None => None,
            };
            let from = depends_on.map(|d| self.runs[d].run_dir.as_path());
            let args = entry.args(seed, from, &self.at.presets, &run_dir);
            self.runs.push(SweepRun {
                index,
                id,
                name: entry.name.clone(),
                label: entry.label.clone(),
                seed,
                command: entry.command,
                run_dir,
                depends_on,
                budget: entry.budget,
                args,
            });
            indices.push((seed, index));
        }
        self.by_name.insert(entry.name, indices);
        Ok(())
    }
}

/// A table of values as the type `T`.
fn typed<T: DeserializeOwned>(table: BTreeMap<String, Value>) -> Result<T, toml::de::Error> {
    Value::Table(table.into_iter().collect()).try_into()
}

/// Checks that runs of `command` take the field `key`; a misspelt or misplaced one gets a
/// "did you mean" and the fields the command takes.
fn check_field(name: &str, command: Command, key: &str) -> Result<(), Invalid> {
    let takes: Vec<&str> = RUN_FIELDS
        .iter()
        .filter(|(_, commands)| commands.contains(&command))
        .map(|(field, _)| *field)
        .collect();
    if takes.contains(&key) {
        return Ok(());
    }
    let owners: Vec<&str> = RUN_FIELDS
        .iter()
        .filter(|(field, _)| *field == key)
        .flat_map(|(_, commands)| commands.iter().map(|c| c.name()))
        .collect();
    let (what, whose) = if owners.is_empty() {
        ("unknown field", String::new())
    } else {
        (
            "field",
            format!("`{key}` is for {} runs; ", owners.join(" and ")),
        )
    };
    Err(invalid(
        format!(
            "run `{name}` ({}) has {what} `{key}`{}",
            command.name(),
            did_you_mean(key, takes.iter().copied())
        ),
        format!("{whose}{} runs take: {}", command.name(), takes.join(", ")),
    ))
}

/// The index of the run a fine-tuning run of `seed` transfers from: the source's run of the
/// same seed, or the one run of a source with one seed.
fn source_of_seed(name: &str, source: &[(u64, usize)], seed: u64) -> Result<usize, Invalid> {
    if let [(_, only)] = source {
        return Ok(*only);
    }
    source
        .iter()
        .find(|(s, _)| *s == seed)
        .map(|&(_, index)| index)
        .ok_or_else(|| {
            invalid(
                format!("run `{name}` seed {seed} has no source run of that seed"),
                "give the source one seed (seeds = \"first\") or the same seeds",
            )
        })
}

/// The command's own flags, in the order the command line has them (a fine-tuning run's
/// `--from` apart).
fn command_flags(
    at: &Fields,
    command: Command,
    spec: &RunSpec,
    budget: Option<u64>,
) -> Result<Vec<(&'static str, String)>, Invalid> {
    let mut flags = Vec::new();
    let required = |key: &str, value: Option<String>, example: &str| {
        value.ok_or_else(|| invalid(format!("{} has no {key}", at.run), example))
    };
    match command {
        Command::Train => {}
        Command::Pretrain => {
            let tasks = at.text("tasks", &spec.tasks)?;
            flags.push(("task", required("tasks", tasks, "tasks = [\"microgrid\"]")?));
            for (key, field) in [
                ("method", &spec.method),
                ("augment", &spec.augment),
                ("holdout", &spec.holdout),
            ] {
                if let Some(value) = at.text(key, field)? {
                    flags.push((key, value));
                }
            }
            if let Some(updates) = budget {
                flags.push(("updates", updates.to_string()));
            }
        }
        Command::Finetune => {
            let components = at.text("components", &spec.components)?;
            flags.push(("components", components.unwrap_or_else(|| "none".into())));
            if let Some(freeze) = at.text("freeze", &spec.freeze)? {
                flags.push(("freeze", freeze));
            }
        }
    }
    // Training and fine-tuning runs: the task and the budget in agent steps.
    if command != Command::Pretrain {
        let task = at.text("task", &spec.task)?;
        flags.push(("task", required("task", task, "task = \"microgrid\"")?));
        if let Some(steps) = budget {
            flags.push(("steps", steps.to_string()));
        }
    }
    Ok(flags)
}

impl Entry {
    /// The `maps` arguments of the entry's run of `seed`, subcommand first.
    fn args(
        &self,
        seed: u64,
        from: Option<&Path>,
        presets: &[String],
        run_dir: &Path,
    ) -> Vec<String> {
        let mut args = vec![self.command.name().to_string()];
        let mut flag = |k: &str, v: String| {
            args.push(format!("--{k}"));
            args.push(v);
        };
        if let Some(from) = from {
            flag("from", from.display().to_string());
        }
        for (k, v) in &self.flags {
            flag(k, v.clone());
        }
        if !presets.is_empty() {
            flag("preset", presets.join(","));
        }
        flag("seed", seed.to_string());
        flag("label", self.label.clone());
        for s in &self.sets {
            flag("set", s.clone());
        }
        flag("run-dir", run_dir.display().to_string());
        args
    }
}

/// Reads a run's fields at the scale being expanded; every message names the run.
struct Fields<'a> {
    /// "run `name`", or "a run" while the name is not known.
    run: String,
    scale: &'a str,
    scales: &'a BTreeMap<String, ScaleSpec>,
}

impl Fields<'_> {
    /// Field `key` at this scale, if the entry has it.
    fn get<'v, T: FieldType>(
        &self,
        key: &str,
        field: &'v Option<PerScale<T>>,
    ) -> Result<Option<&'v T>, Invalid> {
        let Some(field) = field else {
            return Ok(None);
        };
        let what = format!("field `{key}` of {}", self.run);
        let written = field
            .at(self.scale, self.scales)
            .map_err(|unknown| unknown_scale(&what, unknown, self.scales))?
            .ok_or_else(|| {
                invalid(
                    format!("{what} has no value for scale `{}`", self.scale),
                    "give every scale a value, e.g. steps = { cpu = 40000, paper = 225000 }",
                )
            })?;
        match &written.0 {
            Ok(value) => Ok(Some(value)),
            Err(v) => Err(invalid(
                format!("{} has {key} = {v}, not {}", self.run, T::EXPECTED),
                T::EXAMPLE,
            )),
        }
    }

    /// A text field at this scale, as its flag takes it.
    fn text(&self, key: &str, field: &Option<PerScale<Text>>) -> Result<Option<String>, Invalid> {
        Ok(self.get(key, field)?.map(Text::to_string))
    }
}

/// The file's `[slurm]` resources at `scale`; a table keyed by scale without this scale leaves
/// its option out.
fn slurm_at(
    slurm: &BTreeMap<String, PerScale<Word>>,
    scale: &str,
    scales: &BTreeMap<String, ScaleSpec>,
) -> Result<BTreeMap<String, String>, Invalid> {
    let mut resources = BTreeMap::new();
    for (key, value) in slurm {
        if !SLURM_KEYS.contains(&key.as_str()) {
            return Err(invalid(
                format!(
                    "[slurm] has key `{key}`{}",
                    did_you_mean(key, SLURM_KEYS.iter().copied())
                ),
                format!(
                    "keys: {} (other sbatch options: maps sweep --slurm-option)",
                    SLURM_KEYS.join(", ")
                ),
            ));
        }
        let written = value
            .at(scale, scales)
            .map_err(|unknown| unknown_scale(&format!("[slurm] {key}"), unknown, scales))?;
        let Some(Written(written)) = written else {
            continue;
        };
        let word = written.as_ref().map_err(|v| {
            invalid(
                format!("[slurm] {key} = {v} is not a string or a number"),
                "e.g. time = \"24:00:00\", cpus_per_task = 2",
            )
        })?;
        resources.insert(key.clone(), word.to_string());
    }
    Ok(resources)
}

// ---------------------------------------------------------------------------------------------
// `each`: runs of an entry per combination of values, before the entries are typed.

/// Expands every entry with an `each` table into one entry per combination of the values of
/// its variables, with `{variable}` replaced in every string value (nested ones included), in
/// file order. A `{word}` left in a string after that is an error: a misspelt variable.
fn expand_each(
    entries: &[BTreeMap<String, Value>],
) -> Result<Vec<BTreeMap<String, Value>>, Invalid> {
    let mut out = Vec::new();
    for entry in entries {
        let mut entry = entry.clone();
        let name = entry
            .get("name")
            .and_then(Value::as_str)
            .map(str::to_string);
        let combos = match entry.remove("each") {
            Some(each) => combinations(each, name.as_deref().unwrap_or(""))?,
            None => vec![Vec::new()],
        };
        for combo in combos {
            let mut expanded = BTreeMap::new();
            for (key, value) in &entry {
                let value = substitute(value, &combo);
                if let Some(word) = placeholder_in(&value) {
                    return Err(invalid(
                        format!(
                            "run `{}` has `{{{word}}}` in `{key}` but no such `each` variable",
                            name.as_deref().unwrap_or("(unnamed)")
                        ),
                        "declare it: each = { word = [\"a\", \"b\"] }, or fix the spelling",
                    ));
                }
                expanded.insert(key.clone(), value);
            }
            out.push(expanded);
        }
    }
    Ok(out)
}

/// Every combination of the values of an `each` table's variables, as (variable, value)
/// pairs. The outermost loop is the variable that comes first in the entry's `name`, so that
/// runs come out in the order of their names.
fn combinations(each: Value, name: &str) -> Result<Vec<Vec<(String, String)>>, Invalid> {
    const EXAMPLE: &str = "each = { task = [\"hflip\", \"random-noop\"] }";
    let Value::Table(vars) = each else {
        return Err(invalid(format!("`each` is {each}, not a table"), EXAMPLE));
    };
    let mut vars: Vec<(String, Value)> = vars.into_iter().collect();
    vars.sort_by_key(|(var, _)| name.find(&format!("{{{var}}}")).unwrap_or(usize::MAX));
    let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for (var, values) in vars {
        let values = match values.try_into::<Vec<Word>>() {
            Ok(values) if !values.is_empty() => values,
            _ => {
                return Err(invalid(
                    format!("`each.{var}` is not a list of strings"),
                    EXAMPLE,
                ))
            }
        };
        let mut next = Vec::new();
        for combo in &combos {
            for v in &values {
                let mut combo = combo.clone();
                combo.push((var.clone(), v.to_string()));
                next.push(combo);
            }
        }
        combos = next;
    }
    Ok(combos)
}

fn substitute(value: &Value, vars: &[(String, String)]) -> Value {
    match value {
        Value::String(s) => {
            let mut s = s.clone();
            for (var, v) in vars {
                s = s.replace(&format!("{{{var}}}"), v);
            }
            Value::String(s)
        }
        Value::Array(items) => Value::Array(items.iter().map(|v| substitute(v, vars)).collect()),
        Value::Table(t) => Value::Table(
            t.iter()
                .map(|(k, v)| (k.clone(), substitute(v, vars)))
                .collect(),
        ),
        other => other.clone(),
    }
}

/// The first `{word}` (letters, digits, `_`, `-`) in a string of `value`.
fn placeholder_in(value: &Value) -> Option<String> {
    match value {
        Value::String(s) => {
            let mut rest = s.as_str();
            while let Some(open) = rest.find('{') {
                let after = &rest[open + 1..];
                let close = after.find('}')?;
                let word = &after[..close];
                if !word.is_empty()
                    && word
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                {
                    return Some(word.to_string());
                }
                rest = after;
            }
            None
        }
        Value::Array(items) => items.iter().find_map(placeholder_in),
        Value::Table(t) => t.values().find_map(placeholder_in),
        _ => None,
    }
}

/// Where a run stands, read from its directory (never changed by reading).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// No run directory yet.
    New,
    /// Started (a directory, perhaps a checkpoint), not finished: re-running resumes it.
    Partial,
    /// Its last checkpoint was written at the end of its budget.
    Finished,
}

/// The status of the run in `dir` that must reach `budget` (agent steps, or updates for a
/// pre-training run; `None`: the budget its configuration has).
pub fn status(dir: &Path, budget: Option<u64>) -> RunStatus {
    if !dir.join("config.toml").exists() {
        return RunStatus::New;
    }
    let finished = (|| -> Result<bool, ExperimentError> {
        let Some(ckpt) = locate(dir) else {
            return Ok(false);
        };
        let state = LoopState::read(&ckpt)?;
        let (config, _) = RunDir::read_config(dir)?;
        let (reached, configured) = match state.phase.as_str() {
            "pretrain" => (state.updates, config.pretrain.updates),
            _ => (state.step, config.train.steps),
        };
        Ok(state.finished && reached >= budget.unwrap_or(configured))
    })();
    match finished {
        Ok(true) => RunStatus::Finished,
        _ => RunStatus::Partial,
    }
}

impl SweepRun {
    /// Where this run stands (see [`status`]).
    pub fn status(&self) -> RunStatus {
        status(&self.run_dir, self.budget)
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

/// The arguments quoted for a shell where needed.
pub fn shell_words(args: &[String]) -> String {
    args.iter()
        .map(|a| {
            if !a.is_empty()
                && a.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+".contains(c))
            {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
name = "demo"
[scales.cpu]
presets = ["microgrid-cpu"]
seeds = [0, 1]
sets = ["train.eval_every=1000"]
[scales.paper]
presets = ["microgrid"]
seeds = [0, 1, 2]
[slurm]
cpus_per_task = 2
time = "1:00:00"
gres = { paper = "gpu:1" }
[[runs]]
name = "source"
command = "train"
task = "microgrid"
steps = { cpu = 100, paper = 225000 }
seeds = "first"
[[runs]]
name = "pre"
command = "pretrain"
tasks = ["microgrid", "microgrid+hflip"]
method = "maps"
augment = "P+D"
holdout = ["hflip"]
updates = 10
[[runs]]
name = "S+P"
command = "finetune"
from = "source"
components = "S+P"
freeze = "S"
task = "microgrid+hflip"
steps = { cpu = 50, paper = 1000 }
sets = { cpu = ["train.prefill=10"], paper = [] }
[[runs]]
name = "wm"
command = "finetune"
from = "pre"
components = "world-model"
task = "microgrid"
"#;

    fn parse(text: &str, scale: &str) -> Result<Sweep, SweepError> {
        Sweep::parse(text, Path::new("demo.toml"), scale, Path::new("/r"))
    }

    #[test]
    fn runs_expand_per_seed_with_their_sources_and_scale_values() {
        let s = parse(FILE, "cpu").unwrap();
        let ids: Vec<&str> = s.runs.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "source-seed0",
                "pre-seed0",
                "pre-seed1",
                "S+P-seed0",
                "S+P-seed1",
                "wm-seed0",
                "wm-seed1"
            ]
        );
        assert_eq!(s.dir, Path::new("/r/demo"));
        assert_eq!(s.slurm["time"], "1:00:00");
        assert_eq!(s.slurm["cpus_per_task"], "2");
        assert!(!s.slurm.contains_key("gres"));
        // One source seed: every fine-tuning seed transfers from it; several: the same seed.
        let deps: Vec<Option<usize>> = s.runs.iter().map(|r| r.depends_on).collect();
        assert_eq!(deps, [None, None, None, Some(0), Some(0), Some(1), Some(2)]);
        assert_eq!(
            s.runs[4].args.join(" "),
            "finetune --from /r/demo/source-seed0 --components S+P --freeze S --task microgrid+hflip \
             --steps 50 --preset microgrid-cpu --seed 1 --label S+P --set train.eval_every=1000 \
             --set train.prefill=10 --run-dir /r/demo/S+P-seed1"
        );
        assert_eq!(
            s.runs[1].args.join(" "),
            "pretrain --task microgrid,microgrid+hflip --method maps --augment P+D --holdout hflip \
             --updates 10 --preset microgrid-cpu --seed 0 --label pre --set train.eval_every=1000 \
             --run-dir /r/demo/pre-seed0"
        );
        let paper = parse(FILE, "paper").unwrap();
        assert_eq!(paper.runs.len(), 1 + 3 + 3 + 3);
        assert!(paper.runs[0].args.contains(&"225000".to_string()));
        assert_eq!(paper.slurm["gres"], "gpu:1");
    }

    #[test]
    fn mistakes_in_experiment_files_name_the_run_and_the_fix() {
        let e = parse(FILE, "laptop").unwrap_err();
        let (e, hint) = (e.to_string(), e.hint().unwrap());
        assert!(
            e.contains("no scale `laptop`") && hint.contains("cpu, paper"),
            "{e}"
        );
        let bad = FILE.replace("from = \"pre\"", "from = \"later\"");
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(e.contains("`later`, which is not declared above it"), "{e}");
        let bad = FILE.replace("method = \"maps\"", "method = \"maps\"\ncomponents = \"S\"");
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(
            e.contains("run `pre` (pretrain) has field `components`"),
            "{e}"
        );
        let bad = FILE.replace(
            "steps = { cpu = 50, paper = 1000 }",
            "steps = { paper = 1000 }",
        );
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(e.contains("no value for scale `cpu`"), "{e}");
        let bad = FILE.replace(
            "components = \"world-model\"",
            "components = \"wm\"\nseeds = [2]",
        );
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(e.contains("run `wm` seed 2 has no source run"), "{e}");
        let bad = FILE.replace("time = \"1:00:00\"", "walltime = \"1:00:00\"");
        let e = parse(&bad, "cpu").unwrap_err();
        let (e, hint) = (e.to_string(), e.hint().unwrap());
        assert!(
            e.contains("[slurm] has key `walltime`") && hint.contains("--slurm-option"),
            "{e}"
        );
    }

    /// `each` gives one entry per value (and per combination of several variables), its
    /// variables replaced in every string, sources included; `label` names the method.
    #[test]
    fn each_expands_an_entry_per_value_and_label_names_the_method() {
        let file = r#"
name = "demo"
[scales.cpu]
presets = ["microgrid-cpu"]
seeds = [0, 1]
[[runs]]
each = { aug = ["hflip", "random-noop"] }
name = "pre-{aug}"
label = "pre"
command = "pretrain"
tasks = ["microgrid"]
holdout = ["{aug}"]
updates = { cpu = 10 }
seeds = "first"
[[runs]]
each = { part = ["S", "S+P"], aug = ["hflip", "random-noop"] }
name = "{aug}-{part}"
label = "{part}"
command = "finetune"
from = "pre-{aug}"
components = "{part}"
task = "microgrid+{aug}"
sets = { cpu = ["label_of={aug}"] }
"#;
        let s = parse(file, "cpu").unwrap();
        let ids: Vec<&str> = s.runs.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "pre-hflip-seed0",
                "pre-random-noop-seed0",
                "hflip-S-seed0",
                "hflip-S-seed1",
                "hflip-S+P-seed0",
                "hflip-S+P-seed1",
                "random-noop-S-seed0",
                "random-noop-S-seed1",
                "random-noop-S+P-seed0",
                "random-noop-S+P-seed1",
            ]
        );
        let deps: Vec<Option<usize>> = s.runs.iter().map(|r| r.depends_on).collect();
        assert_eq!(
            deps,
            [
                None,
                None,
                Some(0),
                Some(0),
                Some(0),
                Some(0),
                Some(1),
                Some(1),
                Some(1),
                Some(1)
            ]
        );
        assert_eq!(s.runs[1].label, "pre");
        assert!(s.runs[1].args.join(" ").contains("--holdout random-noop"));
        let run = &s.runs[9];
        assert_eq!(
            (run.name.as_str(), run.label.as_str()),
            ("random-noop-S+P", "S+P")
        );
        let args = run.args.join(" ");
        assert!(
            args.contains("--components S+P --task microgrid+random-noop")
                && args.contains("--label S+P --set label_of=random-noop"),
            "{args}"
        );

        let bad = file.replace("task = \"microgrid+{aug}\"", "task = \"microgrid+{agu}\"");
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(
            e.contains("`{agu}` in `task` but no such `each` variable"),
            "{e}"
        );
        let bad = file.replace("name = \"{aug}-{part}\"", "name = \"{aug}\"");
        let e = parse(&bad, "cpu").unwrap_err();
        let (e, hint) = (e.to_string(), e.hint().unwrap());
        assert!(
            e.contains("two runs are named `hflip`")
                && hint.contains("put its variables in the name"),
            "{e}"
        );
        let bad = file.replace("part = [\"S\", \"S+P\"]", "part = \"S\"");
        assert!(bad != file);
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(e.contains("`each.part` is not a list"), "{e}");
        let bad = file.replace("name = \"pre-{aug}\"", "name = \"pre/{aug}\"");
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(e.contains("cannot name a directory"), "{e}");
    }

    /// Paired sources (spec §5): a source with several seeds serves each fine-tuning seed from
    /// the run of that seed (`--from` names it, the run waits for it); a one-seed source
    /// serves every seed; a seed the source lacks is an error.
    #[test]
    fn fine_tuning_seeds_pair_with_the_source_of_their_own_seed() {
        let file = r#"
name = "paired"
[scales.cpu]
presets = []
seeds = [3, 5, 7]
[[runs]]
name = "pre"
command = "pretrain"
tasks = ["microgrid"]
[[runs]]
name = "shared"
command = "train"
task = "microgrid"
seeds = [3]
[[runs]]
name = "ft"
command = "finetune"
from = "pre"
components = "world-model"
task = "microgrid+hflip"
[[runs]]
name = "ft-shared"
command = "finetune"
from = "shared"
task = "microgrid"
"#;
        let s = parse(file, "cpu").unwrap();
        let row = |r: &SweepRun| {
            let arg = |flag: &str| {
                let at = r.args.iter().position(|a| a == flag).unwrap();
                r.args[at + 1].clone()
            };
            (
                r.id.clone(),
                r.depends_on.map(|d| s.runs[d].id.clone()),
                arg("--from"),
                arg("--seed"),
            )
        };
        let rows: Vec<_> = s.runs[4..].iter().map(row).collect();
        let want = |id: &str, src: &str, seed: &str| {
            (
                id.to_string(),
                Some(src.to_string()),
                format!("/r/paired/{src}"),
                seed.to_string(),
            )
        };
        assert_eq!(
            rows,
            [
                want("ft-seed3", "pre-seed3", "3"),
                want("ft-seed5", "pre-seed5", "5"),
                want("ft-seed7", "pre-seed7", "7"),
                want("ft-shared-seed3", "shared-seed3", "3"),
                want("ft-shared-seed5", "shared-seed3", "5"),
                want("ft-shared-seed7", "shared-seed3", "7"),
            ]
        );
        let bad = file.replace(
            "components = \"world-model\"",
            "components = \"world-model\"\nseeds = [3, 9]",
        );
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(
            e.contains("run `ft` seed 9 has no source run of that seed"),
            "{e}"
        );
    }

    /// `scales` leaves an entry out at the scales it does not name; what transfers from it
    /// must be left out too; a scale the file lacks is an error.
    #[test]
    fn scales_leave_an_entry_out_at_the_other_scales() {
        let bad_scales = FILE.replace("updates = 10", "updates = 10\nscales = [\"paper\"]");
        let e = parse(&bad_scales, "cpu").unwrap_err().to_string();
        assert!(
            e.contains("run `wm` transfers from `pre`, which does not run at scale `cpu`"),
            "{e}"
        );
        let file = bad_scales.replace(
            "components = \"world-model\"",
            "components = \"world-model\"\nscales = [\"paper\"]",
        );
        let cpu = parse(&file, "cpu").unwrap();
        let ids: Vec<&str> = cpu.runs.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(ids, ["source-seed0", "S+P-seed0", "S+P-seed1"]);
        let indices: Vec<usize> = cpu.runs.iter().map(|r| r.index).collect();
        assert_eq!(indices, [0, 1, 2]);
        assert_eq!(parse(&file, "paper").unwrap().runs.len(), 10);
        let e = parse(&file.replace("[\"paper\"]", "[\"gpu\"]"), "cpu").unwrap_err();
        let (e, hint) = (e.to_string(), e.hint().unwrap());
        assert!(
            e.contains("run `pre` names scale `gpu`, which the file does not have")
                && hint.contains("cpu, paper"),
            "{e}"
        );
        let e = parse(&file.replace("[\"paper\"]", "\"paper\""), "cpu")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a list of scale names"), "{e}");
    }

    fn shipped_files() -> Vec<(PathBuf, FileSpec)> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/experiments");
        let mut files: Vec<(PathBuf, FileSpec)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .map(|p| {
                let spec = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
                (p, spec)
            })
            .collect();
        files.sort_by(|a, b| a.0.cmp(&b.0));
        files
    }

    /// The value after `flag` in a run's arguments, every one if repeated.
    fn flag_values(run: &SweepRun, flag: &str) -> Vec<String> {
        run.args
            .windows(2)
            .filter(|w| w[0] == flag)
            .map(|w| w[1].clone())
            .collect()
    }

    /// The thesis' protocol in every shipped file at every scale (docs/experiments.md): paired
    /// sources, no holdout but in an arm named for it, the same fine-tuning settings for
    /// every arm of a file (scratch too), and the Ŝ+P̂+R̂ arm is the complete world model.
    #[test]
    fn the_shipped_experiment_files_follow_the_thesis_protocol() {
        for (path, spec) in shipped_files() {
            for scale in spec.scales.keys() {
                let s = Sweep::load(&path, scale, Path::new("runs")).unwrap();
                let at = format!("{} at {scale}", spec.name);
                let sources: std::collections::BTreeSet<usize> =
                    s.runs.iter().filter_map(|r| r.depends_on).collect();
                let mut settings = BTreeMap::new();
                for run in &s.runs {
                    if let Some(d) = run.depends_on {
                        assert_eq!(s.runs[d].seed, run.seed, "{at}: {} is not paired", run.id);
                    }
                    if !flag_values(run, "--holdout").is_empty() {
                        assert!(
                            run.label.contains("holdout"),
                            "{at}: {} holds out by default",
                            run.id
                        );
                    }
                    if run.label == "S+P+R" {
                        assert_eq!(flag_values(run, "--components"), ["world-model"], "{at}");
                    }
                    // An arm: a fine-tuning run, or a training run nothing transfers from.
                    let arm = run.command == Command::Finetune
                        || (run.command == Command::Train && !sources.contains(&run.index));
                    if arm {
                        let these = (flag_values(run, "--steps"), flag_values(run, "--set"));
                        settings
                            .entry(these)
                            .or_insert_with(Vec::new)
                            .push(run.id.clone());
                    }
                }
                assert_eq!(
                    settings.len(),
                    1,
                    "{at}: arms differ in settings: {settings:?}"
                );
            }
        }
    }

    /// Issue 16's evidence run, the cpu scales of ablation-same-task and microgrid-maps: five
    /// paired seeds, 80k-step sources (pre-training matched to them), 80k fine-tuning steps with
    /// a 5k prefill for every arm, the preset's evaluations every 2.5k.
    #[test]
    fn the_cpu_scale_is_the_evidence_run() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/experiments");
        let load = |name: &str| {
            Sweep::load(&dir.join(format!("{name}.toml")), "cpu", Path::new("runs")).unwrap()
        };
        let labels = |s: &Sweep| {
            let mut l: Vec<String> = Vec::new();
            for r in &s.runs {
                if !l.contains(&r.label) {
                    l.push(r.label.clone());
                }
            }
            l
        };
        for s in [load("ablation-same-task"), load("microgrid-maps")] {
            for run in &s.runs {
                assert_eq!(flag_values(run, "--preset"), ["microgrid-cpu"]);
                let set = flag_values(run, "--set");
                match run.command {
                    Command::Pretrain => {
                        assert_eq!(flag_values(run, "--updates"), ["12000"], "{}", run.id);
                        assert_eq!(set, ["pretrain.prefill=80000"], "{}", run.id);
                    }
                    _ if run.name == "source" => {
                        assert_eq!(flag_values(run, "--steps"), ["80000"]);
                        // The prefill the committed sources were trained with (the preset's
                        // until it took the thesis' 5k).
                        assert_eq!(set, ["train.prefill=20000"], "{}", run.id);
                    }
                    _ => {
                        assert_eq!(flag_values(run, "--steps"), ["80000"], "{}", run.id);
                        assert_eq!(set, ["train.prefill=5000"], "{}", run.id);
                    }
                }
            }
            let seeds: std::collections::BTreeSet<u64> = s.runs.iter().map(|r| r.seed).collect();
            assert_eq!(seeds.into_iter().collect::<Vec<_>>(), [0, 1, 2, 3, 4]);
        }
        let ablation = load("ablation-same-task");
        assert_eq!(
            labels(&ablation),
            [
                "source",
                "none",
                "S",
                "P",
                "R",
                "S+P",
                "S+P+R",
                "S+P+R-fresh-decoder-discount"
            ]
        );
        assert_eq!(ablation.runs.len(), 5 + 7 * 5);
        assert_eq!(
            flag_values(ablation.runs.last().unwrap(), "--components"),
            ["S+P+R"]
        );
        let maps = load("microgrid-maps");
        assert_eq!(
            labels(&maps),
            [
                "scratch",
                "pre-naive",
                "pre-maps",
                "pre-reptile",
                "naive",
                "maps",
                "reptile",
                "pre-maps-P",
                "maps-P",
                "pre-maps-holdout",
                "maps-holdout"
            ]
        );
        assert_eq!(maps.runs.len(), 11 * 5);
        for run in &maps.runs {
            let holdout = flag_values(run, "--holdout");
            let want: &[&str] = if run.name == "pre-maps-holdout" {
                &["exterior-noisy-color-swap"]
            } else {
                &[]
            };
            assert_eq!(holdout, want, "{}", run.id);
            if run.command == Command::Pretrain && run.name != "pre-naive" {
                let aug = if run.name == "pre-maps-P" { "P" } else { "P+D" };
                assert_eq!(flag_values(run, "--augment"), [aug], "{}", run.id);
            }
            if run.command != Command::Pretrain {
                assert_eq!(
                    flag_values(run, "--task"),
                    ["microgrid+exterior-noisy-color-swap"]
                );
            }
        }
    }

    /// Every shipped file at every scale expands to its golden listing (the dry run of `maps
    /// sweep FILE --scale S` without statuses), so that a changed expansion is a visible diff.
    /// After an intended change: `MAPS_BLESS=1 cargo test -p maps-experiment golden`.
    #[test]
    fn the_shipped_experiment_files_expand_as_their_golden_listings() {
        let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/experiments");
        let bless = std::env::var_os("MAPS_BLESS").is_some();
        let mut expected = Vec::new();
        for (path, spec) in shipped_files() {
            for scale in spec.scales.keys() {
                let s = Sweep::load(&path, scale, Path::new("runs")).unwrap();
                let text = s.listing(&|_| None);
                let name = format!("{}.{scale}.txt", spec.name);
                let file = golden.join(&name);
                expected.push(name.clone());
                if bless {
                    std::fs::create_dir_all(&golden).unwrap();
                    std::fs::write(&file, &text).unwrap();
                    continue;
                }
                let want = std::fs::read_to_string(&file)
                    .unwrap_or_else(|e| panic!("{}: {e} (MAPS_BLESS=1 writes it)", file.display()));
                assert!(
                    text == want,
                    "{} expands differently from {} (MAPS_BLESS=1 rewrites the golden files):\n{}",
                    path.display(),
                    file.display(),
                    first_difference(&want, &text)
                );
            }
        }
        let mut present: Vec<String> = std::fs::read_dir(&golden)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        present.sort();
        expected.sort();
        if bless {
            for stale in present.iter().filter(|p| !expected.contains(p)) {
                std::fs::remove_file(golden.join(stale)).unwrap();
            }
        } else {
            assert_eq!(
                present, expected,
                "golden files without an experiment scale"
            );
        }
    }

    /// The first line where two listings differ, for a readable failure.
    fn first_difference(want: &str, got: &str) -> String {
        let (w, g): (Vec<&str>, Vec<&str>) = (want.lines().collect(), got.lines().collect());
        let n = w.len().max(g.len());
        (0..n)
            .find(|&i| w.get(i) != g.get(i))
            .map(|i| {
                format!(
                    "line {}:\n  golden: {}\n  now:    {}",
                    i + 1,
                    w.get(i).unwrap_or(&"(none)"),
                    g.get(i).unwrap_or(&"(none)")
                )
            })
            .unwrap_or_default()
    }

    #[test]
    fn the_shipped_experiment_files_expand_at_every_scale() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/experiments");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|x| x != "toml") {
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let spec: FileSpec = toml::from_str(&text).unwrap();
            assert_eq!(
                path.file_stem().unwrap().to_str().unwrap(),
                spec.name,
                "the file is named after its experiment"
            );
            for scale in spec.scales.keys() {
                let s = Sweep::load(&path, scale, Path::new("runs"))
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                assert!(!s.runs.is_empty());
            }
            for scale in ["cpu", "paper"] {
                assert!(
                    spec.scales.contains_key(scale),
                    "{} lacks scale {scale}",
                    path.display()
                );
            }
            n += 1;
        }
        assert!(n >= 2);
    }

    /// Unknown and misplaced fields name the run, its command and the closest field it takes
    /// (issue 17: the format is typed, the messages stay).
    #[test]
    fn a_misspelt_or_misplaced_field_gets_a_did_you_mean() {
        let bad = FILE.replace("steps = { cpu = 100", "step = { cpu = 100");
        let e = parse(&bad, "cpu").unwrap_err();
        let (e, hint) = (e.to_string(), e.hint().unwrap());
        assert!(
            e.contains("run `source` (train) has unknown field `step`; did you mean `steps`?")
                && hint.contains(
                    "train runs take: name, label, command, scales, seeds, sets, task, steps"
                ),
            "{e}"
        );
        let bad = FILE.replace(
            "task = \"microgrid\"\nsteps",
            "tasks = [\"microgrid\"]\nsteps",
        );
        let e = parse(&bad, "cpu").unwrap_err();
        let (e, hint) = (e.to_string(), e.hint().unwrap());
        assert!(
            e.contains("run `source` (train) has field `tasks`; did you mean `task`?")
                && hint.contains("`tasks` is for pretrain runs"),
            "{e}"
        );
        let bad = FILE.replace("name = \"demo\"", "name = \"demo\"\ndescripton = \"x\"");
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(
            e.contains("line 3, column 1: unknown field `descripton`"),
            "{e}"
        );
    }

    /// A value of the wrong type is shown with its run, what the field takes and an example;
    /// a per-scale table names the scale it lacks or the one it misspells.
    #[test]
    fn values_of_the_wrong_type_or_scale_name_the_run_and_the_value() {
        let cases = [
            (
                "steps = { cpu = 100, paper = 225000 }",
                "steps = { cpu = 100, papr = 225000 }",
                "field `steps` of run `source` has a value for scale `papr`, which the file does \
                 not have; did you mean `paper`?",
            ),
            (
                "steps = { cpu = 100, paper = 225000 }",
                "steps = -5",
                "run `source` has steps = -5, not a whole number",
            ),
            (
                "seeds = \"first\"",
                "seeds = [1, -2]",
                "run `source` has seeds = [1, -2], not \"all\", \"first\" or a list",
            ),
            (
                "seeds = \"first\"",
                "seeds = \"last\"",
                "run `source` has seeds = \"last\", not \"all\", \"first\"",
            ),
            (
                "command = \"train\"",
                "command = \"trian\"",
                "run `source` has command = \"trian\", not train, pretrain or finetune",
            ),
            ("command = \"train\"", "", "run `source` has no `command`"),
            (
                "task = \"microgrid\"\nsteps",
                "task = true\nsteps",
                "run `source` has task = true, not a string, a number or a list of them",
            ),
            (
                "sets = { cpu = [\"train.prefill=10\"], paper = [] }",
                "sets = { cpu = [\"train.prefill=10\"] }",
                "field `sets` of run `S+P` has no value for scale `paper`",
            ),
            (
                "gres = { paper = \"gpu:1\" }",
                "gres = { papr = \"gpu:1\" }",
                "[slurm] gres has a value for scale `papr`",
            ),
            (
                "cpus_per_task = 2",
                "cpus_per_task = 2.5",
                "[slurm] cpus_per_task = 2.5 is not a string or a number",
            ),
        ];
        for (from, to, want) in cases {
            let bad = FILE.replacen(from, to, 1);
            assert!(bad != FILE, "{from}");
            let e = parse(&bad, "paper").unwrap_err().to_string();
            assert!(e.contains(want), "{to}: {e}");
        }
        let e = parse(FILE, "papr").unwrap_err().to_string();
        assert!(e.contains("no scale `papr`; did you mean `paper`?"), "{e}");
    }

    /// Every field `check_field` lets through is one serde reads, so that the typed entry
    /// never refuses a key the check passed.
    #[test]
    fn every_run_field_is_a_field_of_the_typed_entry() {
        for (key, _) in RUN_FIELDS {
            let table = BTreeMap::from([(key.to_string(), Value::from("x"))]);
            let read = if ["name", "command"].contains(key) {
                typed::<RunHead>(table).map(|_| ())
            } else {
                typed::<RunSpec>(table).map(|_| ())
            };
            assert!(read.is_ok(), "{key}: {read:?}");
        }
    }
}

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

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Value;

use crate::checkpoint::{locate, read_state};
use crate::error::ExperimentError;
use crate::run_dir::RunDir;
use crate::session::LoopState;

/// Errors in an experiment file.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("cannot read experiment file {}: {source}", .path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("experiment file {} is not valid: {reason}\nhint: {hint}", .path.display())]
    Invalid {
        path: PathBuf,
        reason: String,
        hint: String,
    },
}

/// The file as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    name: String,
    #[serde(default)]
    description: String,
    scales: BTreeMap<String, ScaleSpec>,
    #[serde(default)]
    slurm: BTreeMap<String, Value>,
    runs: Vec<BTreeMap<String, Value>>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScaleSpec {
    presets: Vec<String>,
    seeds: Vec<u64>,
    #[serde(default)]
    sets: Vec<String>,
}

/// The command of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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

/// Fields a run entry may have, per command.
const FIELDS: &[(&str, &[Command])] = &[
    (
        "name",
        &[Command::Train, Command::Pretrain, Command::Finetune],
    ),
    (
        "command",
        &[Command::Train, Command::Pretrain, Command::Finetune],
    ),
    (
        "seeds",
        &[Command::Train, Command::Pretrain, Command::Finetune],
    ),
    (
        "sets",
        &[Command::Train, Command::Pretrain, Command::Finetune],
    ),
    (
        "label",
        &[Command::Train, Command::Pretrain, Command::Finetune],
    ),
    (
        "scales",
        &[Command::Train, Command::Pretrain, Command::Finetune],
    ),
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
        let invalid = |reason: String, hint: &str| SweepError::Invalid {
            path: path.to_path_buf(),
            reason,
            hint: hint.to_string(),
        };
        let spec: FileSpec = toml::from_str(text).map_err(|e| {
            invalid(
                e.to_string().lines().next().unwrap_or("").to_string(),
                "see configs/experiments/README.md for the format",
            )
        })?;
        let Some(sc) = spec.scales.get(scale) else {
            let known: Vec<&str> = spec.scales.keys().map(String::as_str).collect();
            return Err(invalid(
                format!("it has no scale `{scale}`"),
                &format!("pick one of: {}", known.join(", ")),
            ));
        };
        let dir = root.join(&spec.name);
        let mut runs: Vec<SweepRun> = Vec::new();
        // Entry name → indices of its runs, in seed order, with their seeds.
        let mut by_name: BTreeMap<String, Vec<(u64, usize)>> = BTreeMap::new();
        // Entries left out at this scale (their `scales` lacks it).
        let mut skipped: std::collections::BTreeSet<String> = Default::default();
        let entries = expand_each(&spec.runs).map_err(|(reason, hint)| invalid(reason, hint))?;
        for entry in &entries {
            let field = |key: &str| -> Result<Option<Value>, SweepError> {
                match entry.get(key) {
                    None => Ok(None),
                    // A table keyed by scale names picks this scale's value.
                    Some(Value::Table(t)) if key != "sets" || t.contains_key(scale) => {
                        match t.get(scale) {
                            Some(v) => Ok(Some(v.clone())),
                            None => Err(invalid(
                                format!("field `{key}` has no value for scale `{scale}`"),
                                "give every scale a value, e.g. steps = { cpu = 40000, paper = 225000 }",
                            )),
                        }
                    }
                    Some(v) => Ok(Some(v.clone())),
                }
            };
            let text_of = |key: &str| -> Result<Option<String>, SweepError> {
                Ok(match field(key)? {
                    None => None,
                    Some(Value::String(s)) => Some(s),
                    Some(Value::Integer(i)) => Some(i.to_string()),
                    Some(Value::Array(items)) => Some(
                        items
                            .iter()
                            .map(|v| {
                                v.as_str()
                                    .map(str::to_string)
                                    .unwrap_or_else(|| v.to_string())
                            })
                            .collect::<Vec<_>>()
                            .join(","),
                    ),
                    Some(other) => Some(other.to_string()),
                })
            };
            let name = text_of("name")?.ok_or_else(|| {
                invalid("a run has no `name`".into(), "name every [[runs]] entry")
            })?;
            let command = match text_of("command")?.as_deref() {
                Some("train") => Command::Train,
                Some("pretrain") => Command::Pretrain,
                Some("finetune") => Command::Finetune,
                other => {
                    return Err(invalid(
                        format!("run `{name}` has command {other:?}"),
                        "command is one of train, pretrain, finetune",
                    ))
                }
            };
            for key in entry.keys() {
                let allowed = FIELDS
                    .iter()
                    .find(|(k, _)| k == key)
                    .is_some_and(|(_, cmds)| cmds.contains(&command));
                if !allowed {
                    return Err(invalid(
                        format!("run `{name}` ({}) has field `{key}`", command.name()),
                        "fields: name, label, command, scales, seeds, sets; train: task, steps; pretrain: tasks, method, augment, holdout, updates; finetune: from, components, freeze, task, steps",
                    ));
                }
            }
            if by_name.contains_key(&name) || skipped.contains(&name) {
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
            // `scales`: the scales the entry runs at (default: all of the file's).
            if let Some(v) = entry.get("scales") {
                let names: Option<Vec<&str>> = match v {
                    Value::Array(items) => items.iter().map(Value::as_str).collect(),
                    _ => None,
                };
                let Some(names) = names else {
                    return Err(invalid(
                        format!("run `{name}` has scales = {v}, not a list of scale names"),
                        "scales = [\"smoke\", \"paper\"]",
                    ));
                };
                if let Some(unknown) = names.iter().find(|n| !spec.scales.contains_key(**n)) {
                    let known: Vec<&str> = spec.scales.keys().map(String::as_str).collect();
                    return Err(invalid(
                        format!(
                            "run `{name}` names scale `{unknown}`, which the file does not have"
                        ),
                        &format!("its scales are: {}", known.join(", ")),
                    ));
                }
                if !names.contains(&scale) {
                    skipped.insert(name);
                    continue;
                }
            }
            let label = text_of("label")?.unwrap_or_else(|| name.clone());
            let seeds: Vec<u64> = match field("seeds")? {
                None => sc.seeds.clone(),
                Some(Value::String(s)) if s == "all" => sc.seeds.clone(),
                Some(Value::String(s)) if s == "first" => {
                    sc.seeds.iter().take(1).copied().collect()
                }
                Some(Value::Array(items)) => items
                    .iter()
                    .map(|v| v.as_integer().filter(|i| *i >= 0).map(|i| i as u64))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| {
                        invalid(
                            format!("run `{name}` has seeds that are not non-negative integers"),
                            "seeds = [0, 1, 2]",
                        )
                    })?,
                Some(other) => {
                    return Err(invalid(
                        format!("run `{name}` has seeds = {other}"),
                        "seeds is \"all\", \"first\" or a list of integers",
                    ))
                }
            };
            let source = match command {
                Command::Finetune => {
                    let from = text_of("from")?.ok_or_else(|| {
                        invalid(
                            format!("fine-tuning run `{name}` has no `from`"),
                            "name the run it transfers from, declared above it",
                        )
                    })?;
                    if skipped.contains(&from) {
                        return Err(invalid(
                            format!("run `{name}` transfers from `{from}`, which does not run at scale `{scale}`"),
                            "give both runs the same `scales`",
                        ));
                    }
                    let Some(list) = by_name.get(&from) else {
                        return Err(invalid(
                            format!("run `{name}` transfers from `{from}`, which is not declared above it"),
                            "declare source runs before the runs that fine-tune from them",
                        ));
                    };
                    Some(list.clone())
                }
                _ => None,
            };
            let mut sets: Vec<String> = sc.sets.clone();
            if let Some(v) = field("sets")? {
                let Value::Array(items) = v else {
                    return Err(invalid(
                        format!("run `{name}` has sets that are not a list"),
                        "sets = [\"train.prefill=5000\"]",
                    ));
                };
                sets.extend(items.iter().map(|i| {
                    i.as_str()
                        .map(str::to_string)
                        .unwrap_or_else(|| i.to_string())
                }));
            }
            let mut indices = Vec::new();
            for &seed in &seeds {
                let index = runs.len();
                let id = format!("{name}-seed{seed}");
                let run_dir = dir.join(&id);
                let mut args = vec![command.name().to_string()];
                let mut flag = |k: &str, v: String| {
                    args.push(format!("--{k}"));
                    args.push(v);
                };
                let mut depends_on = None;
                let budget_key = if command == Command::Pretrain {
                    "updates"
                } else {
                    "steps"
                };
                let budget = match text_of(budget_key)? {
                    Some(b) => Some(b.parse::<u64>().map_err(|_| {
                        invalid(
                            format!("run `{name}` has {budget_key} = {b}"),
                            "a budget is a whole number",
                        )
                    })?),
                    None => None,
                };
                match command {
                    Command::Train => {}
                    Command::Pretrain => {
                        flag(
                            "task",
                            text_of("tasks")?.ok_or_else(|| {
                                invalid(
                                    format!("run `{name}` has no tasks"),
                                    "tasks = [\"microgrid\"]",
                                )
                            })?,
                        );
                        for key in ["method", "augment", "holdout", "updates"] {
                            if let Some(v) = text_of(key)? {
                                flag(key, v);
                            }
                        }
                    }
                    Command::Finetune => {
                        let list = source.as_ref().expect("checked above");
                        let &(_, source_index) = if list.len() == 1 {
                            &list[0]
                        } else {
                            list.iter().find(|(s, _)| *s == seed).ok_or_else(|| {
                                invalid(
                                    format!("run `{name}` seed {seed} has no source run of that seed"),
                                    "give the source one seed (seeds = \"first\") or the same seeds",
                                )
                            })?
                        };
                        depends_on = Some(source_index);
                        flag("from", runs[source_index].run_dir.display().to_string());
                        flag(
                            "components",
                            text_of("components")?.unwrap_or_else(|| "none".into()),
                        );
                        if let Some(v) = text_of("freeze")? {
                            flag("freeze", v);
                        }
                    }
                }
                // Training and fine-tuning runs: the task and the budget in agent steps.
                if command != Command::Pretrain {
                    let task = text_of("task")?.ok_or_else(|| {
                        invalid(format!("run `{name}` has no task"), "task = \"microgrid\"")
                    })?;
                    flag("task", task);
                    if let Some(s) = text_of("steps")? {
                        flag("steps", s);
                    }
                }
                if !sc.presets.is_empty() {
                    flag("preset", sc.presets.join(","));
                }
                flag("seed", seed.to_string());
                flag("label", label.clone());
                for s in &sets {
                    flag("set", s.clone());
                }
                flag("run-dir", run_dir.display().to_string());
                runs.push(SweepRun {
                    index,
                    id,
                    name: name.clone(),
                    label: label.clone(),
                    seed,
                    command,
                    run_dir,
                    depends_on,
                    budget,
                    args,
                });
                indices.push((seed, index));
            }
            by_name.insert(name, indices);
        }
        let mut slurm = BTreeMap::new();
        for (key, value) in &spec.slurm {
            if !SLURM_KEYS.contains(&key.as_str()) {
                return Err(invalid(
                    format!("[slurm] has key `{key}`"),
                    &format!(
                        "keys: {} (other sbatch options: maps sweep --slurm-option)",
                        SLURM_KEYS.join(", ")
                    ),
                ));
            }
            // A table keyed by scale names: this scale's value, or none at this scale.
            let value = match value {
                Value::Table(t) => match t.get(scale) {
                    Some(v) => v,
                    None => continue,
                },
                v => v,
            };
            let text = match value {
                Value::String(s) => s.clone(),
                Value::Integer(i) => i.to_string(),
                other => {
                    return Err(invalid(
                        format!("[slurm] {key} = {other} is not a string or a number"),
                        "e.g. time = \"24:00:00\", cpus_per_task = 2",
                    ))
                }
            };
            slurm.insert(key.clone(), text);
        }
        Ok(Sweep {
            name: spec.name,
            description: spec.description,
            scale: scale.to_string(),
            dir,
            runs,
            slurm,
        })
    }
}

/// Expands every entry with an `each` table into one entry per combination of the values of
/// its variables, with `{variable}` replaced in every string value (nested ones included), in
/// file order. A `{word}` left in a string after that is an error: a misspelt variable.
fn expand_each(
    entries: &[BTreeMap<String, Value>],
) -> Result<Vec<BTreeMap<String, Value>>, (String, &'static str)> {
    let mut out = Vec::new();
    for entry in entries {
        let mut entry = entry.clone();
        let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
        if let Some(each) = entry.remove("each") {
            let Value::Table(vars) = each else {
                return Err((
                    format!("`each` is {each}, not a table"),
                    "each = { task = [\"hflip\", \"random-noop\"] }",
                ));
            };
            // Outermost first: the variables in the order the name uses them, so that runs
            // come out in the order of their names.
            let name = entry
                .get("name")
                .and_then(Value::as_str)
                .unwrap_or("")
                .to_string();
            let mut vars: Vec<(String, Value)> = vars.into_iter().collect();
            vars.sort_by_key(|(var, _)| name.find(&format!("{{{var}}}")).unwrap_or(usize::MAX));
            for (var, values) in vars {
                let values: Option<Vec<String>> = match &values {
                    Value::Array(items) if !items.is_empty() => items
                        .iter()
                        .map(|v| match v {
                            Value::String(s) => Some(s.clone()),
                            Value::Integer(i) => Some(i.to_string()),
                            _ => None,
                        })
                        .collect(),
                    _ => None,
                };
                let Some(values) = values else {
                    return Err((
                        format!("`each.{var}` is not a list of strings"),
                        "each = { task = [\"hflip\", \"random-noop\"] }",
                    ));
                };
                let mut next = Vec::new();
                for c in &combos {
                    for v in &values {
                        let mut c = c.clone();
                        c.push((var.clone(), v.clone()));
                        next.push(c);
                    }
                }
                combos = next;
            }
        }
        for combo in combos {
            let mut expanded = BTreeMap::new();
            for (key, value) in &entry {
                let value = substitute(value, &combo);
                if let Some(word) = placeholder_in(&value) {
                    let name = entry
                        .get("name")
                        .and_then(Value::as_str)
                        .unwrap_or("(unnamed)");
                    return Err((
                        format!(
                            "run `{name}` has `{{{word}}}` in `{key}` but no such `each` variable"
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
        let state: LoopState = read_state(&ckpt)?;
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
        let e = parse(FILE, "laptop").unwrap_err().to_string();
        assert!(
            e.contains("no scale `laptop`") && e.contains("cpu, paper"),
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
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(
            e.contains("[slurm] has key `walltime`") && e.contains("--slurm-option"),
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
        let e = parse(&bad, "cpu").unwrap_err().to_string();
        assert!(
            e.contains("two runs are named `hflip`") && e.contains("put its variables in the name"),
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
        let e = parse(&file.replace("[\"paper\"]", "[\"gpu\"]"), "cpu")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("run `pre` names scale `gpu`, which the file does not have")
                && e.contains("cpu, paper"),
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
                        assert!(set.is_empty(), "{}", run.id);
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
}

//! The experiment file's schema: the file as written ([`FileSpec`], its `[[runs]]` entries
//! kept as written for `each`), what each command's runs take ([`RUN_FIELDS`], checked by
//! [`check_field`]), the values a field may hold, each per scale ([`PerScale`]) or kept as
//! written where it has another type ([`Written`], so that the message can show it), and the
//! keys of the `[slurm]` table ([`SLURM_KEYS`]).

use std::collections::BTreeMap;
use std::fmt;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer};
use toml::Value;

use super::{did_you_mean, invalid, Invalid};

/// The file as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FileSpec {
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: String,
    pub(super) scales: BTreeMap<String, ScaleSpec>,
    /// Resources of every Slurm array task. Its keys are checked against [`SLURM_KEYS`] when
    /// the file is expanded, so that the message can list them and suggest one.
    #[serde(default)]
    pub(super) slurm: BTreeMap<String, PerScale<Word>>,
    /// The `[[runs]]` entries as written: [`expand_each`] rewrites their strings, then each
    /// is read as a [`RunSpec`].
    pub(super) runs: Vec<BTreeMap<String, Value>>,
}

/// One `[scales.<name>]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ScaleSpec {
    pub(super) presets: Vec<String>,
    pub(super) seeds: Vec<u64>,
    #[serde(default)]
    pub(super) sets: Vec<String>,
}

/// The name and command of a `[[runs]]` entry after `each`, read before its other fields
/// ([`RunSpec`]) so that every later message can name the run and say what its command takes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RunHead {
    pub(super) name: Option<PerScale<Text>>,
    pub(super) command: Option<PerScale<Command>>,
}

/// The other fields of a `[[runs]]` entry after `each` (configs/experiments/README.md, "Fields
/// of a run"). Every field is optional to serde: which commands take which field is
/// [`RUN_FIELDS`], and what a run needs is checked where it is expanded, so that every
/// message names the run.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RunSpec {
    pub(super) label: Option<PerScale<Text>>,
    /// Not per scale: it says at which scales the entry exists.
    pub(super) scales: Option<Written<Vec<String>>>,
    pub(super) seeds: Option<PerScale<Seeds>>,
    pub(super) sets: Option<PerScale<Sets>>,
    pub(super) task: Option<PerScale<Text>>,
    pub(super) steps: Option<PerScale<Budget>>,
    pub(super) tasks: Option<PerScale<Text>>,
    pub(super) method: Option<PerScale<Text>>,
    pub(super) augment: Option<PerScale<Text>>,
    pub(super) holdout: Option<PerScale<Text>>,
    pub(super) updates: Option<PerScale<Budget>>,
    pub(super) from: Option<PerScale<Text>>,
    pub(super) components: Option<PerScale<Text>>,
    pub(super) freeze: Option<PerScale<Text>>,
}

/// Fields a run entry may have, per command: the fields of [`RunHead`] and [`RunSpec`].
pub(super) const RUN_FIELDS: &[(&str, &[Command])] = &[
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

pub(super) const ALL_COMMANDS: &[Command] = &[Command::Train, Command::Pretrain, Command::Finetune];

// Values.

/// A field's value for every scale (`steps = 200`) or per scale (`steps = { smoke = 200, cpu =
/// 80000 }`). A table is always read as per scale: no field's own value is a table.
#[derive(Clone, Debug)]
pub(super) enum PerScale<T> {
    All(Written<T>),
    ByScale(BTreeMap<String, Written<T>>),
}

impl<T> PerScale<T> {
    /// The value at `scale`, `None` where a table has none for it; `Err` names a key of the
    /// table that is not one of the file's `scales` (a misspelt scale).
    pub(super) fn at<'a>(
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
pub(super) struct Written<T>(pub(super) Result<T, Value>);

impl<T: DeserializeOwned> Written<T> {
    pub(super) fn new(value: Value) -> Self {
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
pub(super) trait FieldType: DeserializeOwned {
    /// What a value of the field is.
    const EXPECTED: &'static str;
    /// The hint: the field written right.
    const EXAMPLE: &'static str;
}

/// A string, a number or a list of them: the one string a flag takes (`tasks = ["a", "b"]` is
/// `--task a,b`).
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub(super) enum Text {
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
pub(super) enum Word {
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
pub(super) enum Seeds {
    OfScale(SeedsOfScale),
    List(Vec<u64>),
}

#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(super) enum SeedsOfScale {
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
pub(super) struct Sets(pub(super) Vec<String>);

impl FieldType for Sets {
    const EXPECTED: &'static str = "a list of KEY=VALUE strings";
    const EXAMPLE: &'static str = "sets = [\"train.prefill=5000\"]";
}

/// `steps` (agent steps) or `updates` (world-model updates).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(transparent)]
pub(super) struct Budget(pub(super) u64);

impl FieldType for Budget {
    const EXPECTED: &'static str = "a whole number";
    const EXAMPLE: &'static str = "a budget is a whole number, e.g. steps = 80000";
}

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

/// A table of values as the type `T`.
pub(super) fn typed<T: DeserializeOwned>(
    table: BTreeMap<String, Value>,
) -> Result<T, toml::de::Error> {
    Value::Table(table.into_iter().collect()).try_into()
}

/// Checks that runs of `command` take the field `key`; a misspelt or misplaced one gets a
/// "did you mean" and the fields the command takes.
pub(super) fn check_field(name: &str, command: Command, key: &str) -> Result<(), Invalid> {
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

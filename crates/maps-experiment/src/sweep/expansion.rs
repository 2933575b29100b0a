//! The expansion of an experiment file at one scale: every entry (after `each`) read at the
//! scale, checked as it is read (every message names the run), and made into one run per seed
//! with its command line, its run directory and the run it transfers from.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use toml::Value;

use super::each::expand_each;
use super::schema::{
    check_field, typed, Command, FieldType, FileSpec, PerScale, RunHead, RunSpec, ScaleSpec, Seeds,
    SeedsOfScale, Sets, Text, Word, Written, SLURM_KEYS,
};
use super::{did_you_mean, invalid, Invalid, Sweep, SweepRun};

/// [`Sweep::parse`] before the file's path is added to the error: the file read as a
/// [`FileSpec`], its entries expanded by `each`, then each entry's runs, one per seed.
pub(super) fn expand(text: &str, scale: &str, root: &Path) -> Result<Sweep, Invalid> {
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

//! Reading one run directory back: `config.toml`, `run.json` (the kind of run and the builds
//! that wrote it), `metrics.jsonl`, `episodes.csv` and, for fine-tuning runs, `transfer.json`
//! (docs/metrics.md).
//!
//! The readers accept what a real run leaves behind:
//! - **a run killed mid-line** or **still being written**: a last line without its newline is
//!   ignored in `episodes.csv` (a number may be cut short) and kept in `metrics.jsonl` only if
//!   it is a whole JSON object; a malformed line elsewhere is skipped and counted in
//!   [`Run::warnings`];
//! - **resumed runs that repeat rows**: a resumed run that did not cut its files back writes
//!   its lines again from its checkpoint's step on, so the step goes back and the same steps
//!   follow once more. (1) A line whose step is lower than the line before it starts a
//!   *replay* when the ascending run of lines it begins re-writes a row read before it (the
//!   same step and kind of line: in `metrics.jsonl` evaluation or not, with the same
//!   `progress/updates`; in `episodes.csv` the same mode and task): the rows kept so far at or
//!   after its step are dropped (the later copy wins); (2) in `metrics.jsonl`, of the lines
//!   with the same step, the same set of keys (`time` and `perf/*` aside) and the same
//!   `progress/updates` (pre-training lines share one step and differ in updates), only the
//!   last is kept, and [`Run::warnings`] says how many were dropped;
//! - **lines out of step order** (a file written backwards, or put together out of order): a
//!   step lower than the line before it that re-writes nothing is no replay; nothing is
//!   dropped, and [`Run::warnings`] says so. Every file is read in step order: rows are sorted
//!   by step (in `metrics.jsonl` then by `progress/updates`, training lines before
//!   evaluation lines), and rows that tie keep their order in the file, so that of two copies
//!   the later line wins. A replay that drops rows it does not write again (a resumed run
//!   killed before it got as far as the first time) says so in [`Run::warnings`];
//! - **missing optional files**: only `config.toml` and `metrics.jsonl` are required.

use std::cmp::Ordering;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs;
use std::hash::Hash;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{io_err, EvalError};
use crate::settings::Settings;

/// The header `episodes.csv` starts with.
pub const EPISODES_HEADER: &str = "step,mode,return,length,task";

/// What a run is, from `run.json`'s `kind`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RunKind {
    Train,
    Pretrain,
    Finetune,
    /// A kind this reader does not know, kept verbatim.
    Other(String),
}

impl RunKind {
    fn parse(s: &str) -> Self {
        match s {
            "train" => RunKind::Train,
            "pretrain" => RunKind::Pretrain,
            "finetune" => RunKind::Finetune,
            other => RunKind::Other(other.to_string()),
        }
    }
}

/// `transfer.json` of a fine-tuning run: what was loaded from which pre-trained run.
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(default)]
pub struct Transfer {
    pub source_run: String,
    pub source_step: Option<u64>,
    /// Components loaded, e.g. `["S", "P", "R"]`.
    pub components: Vec<String>,
    pub frozen: Vec<String>,
    /// Tensor names loaded and left fresh.
    pub loaded: Vec<String>,
    pub fresh: Vec<String>,
}

/// The build of `maps` that started or resumed a run: `git_commit` and `git_dirty` of run.json
/// (the commit the binary was built from, and whether its tracked files differed from it).
#[derive(Clone, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Build {
    /// `None`: not recorded (no run.json, an older one, or a binary built outside git).
    pub commit: Option<String>,
    pub dirty: Option<bool>,
}

impl Build {
    /// The build's name in tables and warnings: the commit's first 7 characters, with
    /// `-dirty` when its files differed (as `git describe --dirty` writes it) and `-dirty?`
    /// when run.json did not say (resumes written before 2026-12-24 lack the flag); `unknown`
    /// without a commit.
    pub fn short(&self) -> String {
        match &self.commit {
            None => "unknown".into(),
            Some(c) => {
                let short: String = c.chars().take(7).collect();
                match self.dirty {
                    Some(true) => format!("{short}-dirty"),
                    Some(false) => short,
                    None => format!("{short}-dirty?"),
                }
            }
        }
    }

    /// The build an entry of run.json names (the file itself or one of its `resumes`).
    fn of(entry: &serde_json::Value) -> Self {
        Build {
            commit: entry
                .get("git_commit")
                .and_then(serde_json::Value::as_str)
                .filter(|c| !c.is_empty())
                .map(str::to_string),
            dirty: entry.get("git_dirty").and_then(serde_json::Value::as_bool),
        }
    }
}

/// One kept line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq)]
pub struct MetricRow {
    pub step: u64,
    pub time: Option<f64>,
    /// Every numeric key but `step` and `time` (a `null`, written for NaN, is left out).
    pub values: BTreeMap<String, f64>,
}

/// One evaluation of a run: the `eval/*` keys of a metrics line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalPoint {
    pub step: u64,
    /// `eval/return_mean`: mean greedy return over the evaluation's episodes.
    pub return_mean: f64,
    pub return_std: Option<f64>,
    pub episodes: Option<u64>,
}

/// `mode` of an episode row.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum EpisodeMode {
    Train,
    Eval,
    Other(String),
}

/// One row of `episodes.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRow {
    pub step: u64,
    pub mode: EpisodeMode,
    pub ret: f64,
    pub length: u64,
    pub task: String,
}

/// Everything the evaluation reads from one run directory.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    pub dir: PathBuf,
    /// `seed` (top level of config.toml).
    pub seed: u64,
    /// `[env] task`.
    pub task: String,
    /// `label` (top level; absent in older runs, then empty).
    pub label: String,
    /// `train.steps`, the budget, when the config has it.
    pub budget: Option<u64>,
    /// `train.prefill`, `train.eval_every`, `train.eval_episodes`, when the config has them.
    pub prefill: Option<u64>,
    pub eval_every: Option<u64>,
    pub eval_episodes: Option<u64>,
    /// `kind` of run.json (absent: `None`).
    pub kind: Option<RunKind>,
    /// The builds that wrote the run: the one that started it, then one per resume (run.json's
    /// `git_commit` and `git_dirty`, and those of each entry of its `resumes`). Never empty:
    /// without run.json, one unknown build.
    pub builds: Vec<Build>,
    pub transfer: Option<Transfer>,
    pub metrics: Vec<MetricRow>,
    pub episodes: Vec<EpisodeRow>,
    /// What the readers skipped, one line each (file, line number, why).
    pub warnings: Vec<String>,
}

impl Run {
    /// Reads the run directory `dir` (config.toml and metrics.jsonl required).
    pub fn read(dir: &Path) -> Result<Self, EvalError> {
        let config_path = dir.join("config.toml");
        let text = fs::read_to_string(&config_path).map_err(io_err(&config_path))?;
        let config: toml::Value = toml::from_str(&text).map_err(|e| EvalError::BadConfig {
            path: config_path.clone(),
            reason: format!("not valid TOML: {}", e.message()),
        })?;
        let bad = |reason: &str| EvalError::BadConfig {
            path: config_path.clone(),
            reason: reason.to_string(),
        };
        let seed = match config.get("seed") {
            Some(toml::Value::Integer(s)) if *s >= 0 => *s as u64,
            Some(_) => return Err(bad("`seed` is not a non-negative integer")),
            None => return Err(bad("it has no `seed`")),
        };
        let task = config
            .get("env")
            .and_then(|e| e.get("task"))
            .and_then(toml::Value::as_str)
            .ok_or_else(|| bad("it has no `[env] task` string"))?
            .to_string();
        let label = config
            .get("label")
            .and_then(toml::Value::as_str)
            .unwrap_or("")
            .to_string();
        let train_key = |key: &str| {
            config
                .get("train")
                .and_then(|t| t.get(key))
                .and_then(toml::Value::as_integer)
                .and_then(|s| u64::try_from(s).ok())
        };

        let info = read_json::<serde_json::Value>(&dir.join("run.json"))?;
        let kind = info.as_ref().and_then(|v| {
            v.get("kind")
                .and_then(serde_json::Value::as_str)
                .map(RunKind::parse)
        });
        let builds = match &info {
            None => vec![Build::default()],
            Some(v) => std::iter::once(Build::of(v))
                .chain(
                    v.get("resumes")
                        .and_then(serde_json::Value::as_array)
                        .into_iter()
                        .flatten()
                        .map(Build::of),
                )
                .collect(),
        };
        let transfer = read_json::<Transfer>(&dir.join("transfer.json"))?;

        let mut warnings = Vec::new();
        let metrics_path = dir.join("metrics.jsonl");
        let text = fs::read_to_string(&metrics_path).map_err(io_err(&metrics_path))?;
        let metrics = parse_metrics(&text, &mut |w| {
            warnings.push(format!("{}: {w}", metrics_path.display()))
        });
        let episodes_path = dir.join("episodes.csv");
        let episodes = match fs::read_to_string(&episodes_path) {
            Ok(text) => parse_episodes(&text, &episodes_path, &mut |w| {
                warnings.push(format!("{}: {w}", episodes_path.display()))
            })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(io_err(&episodes_path)(e)),
        };
        Ok(Run {
            dir: dir.to_path_buf(),
            seed,
            task,
            label,
            budget: train_key("steps"),
            prefill: train_key("prefill"),
            eval_every: train_key("eval_every"),
            eval_episodes: train_key("eval_episodes"),
            kind,
            builds,
            transfer,
            metrics,
            episodes,
            warnings,
        })
    }

    /// The method this run belongs to: `label` when set; else `transfer:` and the loaded
    /// components joined by `+` when transfer.json exists; else `pretrain` for a
    /// pre-training run; else `scratch`.
    pub fn method(&self) -> String {
        if !self.label.is_empty() {
            return self.label.clone();
        }
        if let Some(t) = &self.transfer {
            return format!("transfer:{}", t.components.join("+"));
        }
        if self.kind == Some(RunKind::Pretrain) {
            return "pretrain".into();
        }
        "scratch".into()
    }

    /// The settings its curve was made with (config.toml's `train.*`).
    pub fn settings(&self) -> Settings {
        Settings {
            prefill: self.prefill,
            budget: self.budget,
            eval_every: self.eval_every,
            eval_episodes: self.eval_episodes,
        }
    }

    /// The evaluations of the run, in step order (lines with `eval/return_mean`; the reader
    /// keeps [`Run::metrics`] in step order, whatever the order of the file's lines).
    pub fn evals(&self) -> Vec<EvalPoint> {
        self.metrics
            .iter()
            .filter_map(|row| {
                Some(EvalPoint {
                    step: row.step,
                    return_mean: *row.values.get("eval/return_mean")?,
                    return_std: row.values.get("eval/return_std").copied(),
                    episodes: row.values.get("eval/episodes").map(|&e| e as u64),
                })
            })
            .collect()
    }
}

/// Reads an optional JSON file: `None` when it does not exist.
fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>, EvalError> {
    match fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| EvalError::BadJson {
                path: path.to_path_buf(),
                reason: e.to_string(),
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io_err(path)(e)),
    }
}

/// The lines of `text` with their 1-based numbers, and whether the last one is complete
/// (ends in a newline).
fn lines(text: &str) -> impl Iterator<Item = (usize, &str, bool)> {
    let complete = text.ends_with('\n');
    let n = text.lines().count();
    text.lines()
        .enumerate()
        .map(move |(i, l)| (i + 1, l, complete || i + 1 < n))
}

/// Parses `metrics.jsonl` text with the rules of the module docs: the rows come back in step
/// order.
pub fn parse_metrics(text: &str, warn: &mut dyn FnMut(String)) -> Vec<MetricRow> {
    let mut read: Vec<(usize, MetricRow)> = Vec::new();
    for (no, line, complete) in lines(text) {
        if line.trim().is_empty() {
            continue;
        }
        let value: serde_json::Value = match serde_json::from_str(line) {
            Ok(v) => v,
            Err(_) if !complete => continue,
            Err(e) => {
                warn(format!("line {no} skipped: not JSON ({e})"));
                continue;
            }
        };
        let Some(obj) = value.as_object() else {
            warn(format!("line {no} skipped: not a JSON object"));
            continue;
        };
        let Some(step) = obj.get("step").and_then(serde_json::Value::as_u64) else {
            warn(format!("line {no} skipped: no integer `step`"));
            continue;
        };
        let time = obj.get("time").and_then(serde_json::Value::as_f64);
        let values = obj
            .iter()
            .filter(|(k, _)| k.as_str() != "step" && k.as_str() != "time")
            .filter_map(|(k, v)| Some((k.clone(), v.as_f64()?)))
            .collect();
        read.push((no, MetricRow { step, time, values }));
    }
    let updates = |r: &MetricRow| r.values.get("progress/updates").map(|u| u.to_bits());
    let is_eval = |r: &MetricRow| r.values.keys().any(|k| k.starts_with("eval/"));
    // The slot a line fills: a replay writes the same step, kind and update count again.
    let slot = |r: &MetricRow| (r.step, is_eval(r), updates(r));
    // Step order; lines of one step by update count (pre-training lines share one step),
    // then the training line before the evaluation, as the loop writes them.
    let order = |a: &MetricRow, b: &MetricRow| {
        let u = |r: &MetricRow| r.values.get("progress/updates").copied();
        a.step
            .cmp(&b.step)
            .then_with(|| match (u(a), u(b)) {
                (Some(x), Some(y)) => x.total_cmp(&y),
                (x, y) => x.is_some().cmp(&y.is_some()),
            })
            .then_with(|| is_eval(a).cmp(&is_eval(b)))
    };
    let rows = in_step_order(read, |r| r.step, slot, order).rows(warn);
    // Of the rows with the same step, key set and update count, keep the last.
    let signature = |r: &MetricRow| {
        let keys: Vec<&str> = r
            .values
            .keys()
            .map(String::as_str)
            .filter(|k| !k.starts_with("perf/"))
            .collect();
        (r.step, updates(r), keys.join("\u{1f}"))
    };
    let mut last: HashMap<(u64, Option<u64>, String), usize> = HashMap::new();
    for (i, r) in rows.iter().enumerate() {
        last.insert(signature(r), i);
    }
    let dropped = rows.len() - last.len();
    if dropped > 0 {
        warn(format!(
            "{dropped} repeated line(s) dropped (same step and keys; the last is kept)"
        ));
    }
    rows.iter()
        .enumerate()
        .filter(|(i, r)| last[&signature(r)] == *i)
        .map(|(_, r)| r.clone())
        .collect()
}

/// The rows of a record file in step order, and what [`in_step_order`] noticed on the way.
struct InStepOrder<T> {
    rows: Vec<T>,
    /// Line numbers of the backward steps that replay nothing.
    disordered: Vec<usize>,
    /// Replays that dropped rows they do not re-write: (line, its step, how many).
    dropped: Vec<(usize, u64, usize)>,
}

/// The rows of a record file (with their line numbers, in file order) in step order, by the
/// replay rule of the module docs. Each ascending run of lines after the first starts with a
/// step lower than the line before it; when one of its rows fills the `slot` of a row kept so
/// far, it is a resumed run's replay and the kept rows at or after its first step are dropped.
/// The rows are then sorted by `order` (stable: rows that tie keep their order in the file).
fn in_step_order<T, K: Hash + Eq>(
    read: Vec<(usize, T)>,
    step: impl Fn(&T) -> u64,
    slot: impl Fn(&T) -> K,
    order: impl Fn(&T, &T) -> Ordering,
) -> InStepOrder<T> {
    let mut kept: Vec<T> = Vec::new();
    let mut slots: HashSet<K> = HashSet::new();
    let (mut disordered, mut dropped) = (Vec::new(), Vec::new());
    let mut lines = read.into_iter().peekable();
    while let Some((no, first)) = lines.next() {
        let from = step(&first);
        let mut run = vec![first];
        while let Some((_, next)) = lines
            .next_if(|(_, next)| step(next) >= step(run.last().expect("a run has a first row")))
        {
            run.push(next);
        }
        if !kept.is_empty() {
            if run.iter().any(|r| slots.contains(&slot(r))) {
                let rewritten: HashSet<K> = run.iter().map(&slot).collect();
                let lost = kept
                    .iter()
                    .filter(|k| step(k) >= from && !rewritten.contains(&slot(k)))
                    .count();
                if lost > 0 {
                    dropped.push((no, from, lost));
                }
                kept.retain(|k| step(k) < from);
                slots = kept.iter().map(&slot).collect();
            } else {
                disordered.push(no);
            }
        }
        slots.extend(run.iter().map(&slot));
        kept.extend(run);
    }
    kept.sort_by(|a, b| order(a, b));
    InStepOrder {
        rows: kept,
        disordered,
        dropped,
    }
}

impl<T> InStepOrder<T> {
    /// Says which lines went back to a lower step without replaying anything, and which
    /// replays dropped rows they do not write again; returns the rows.
    fn rows(self, warn: &mut dyn FnMut(String)) -> Vec<T> {
        if let Some(first) = self.disordered.first() {
            warn(format!(
                "{} line(s) out of step order (the first at line {first}): their step is lower than the line before them and they re-write no line read before (no resumed run's replay); nothing dropped, read in step order",
                self.disordered.len()
            ));
        }
        for (no, step, n) in &self.dropped {
            warn(format!(
                "line {no} goes back to step {step} and re-writes lines read before, as a resumed run does: {n} earlier row(s) at or after step {step} that it does not write again were dropped too"
            ));
        }
        self.rows
    }
}

/// Parses `episodes.csv` text (header `step,mode,return,length,task`, the task CSV-quoted when
/// it holds a comma or a quote) with the rules of the module docs.
pub fn parse_episodes(
    text: &str,
    path: &Path,
    warn: &mut dyn FnMut(String),
) -> Result<Vec<EpisodeRow>, EvalError> {
    let mut it = lines(text);
    match it.next() {
        None => return Ok(Vec::new()),
        Some((_, header, _)) if header.trim_end() == EPISODES_HEADER => {}
        Some((_, _, false)) => return Ok(Vec::new()),
        Some((_, header, true)) => {
            return Err(EvalError::BadEpisodesHeader {
                path: path.to_path_buf(),
                found: header.chars().take(80).collect(),
                expected: EPISODES_HEADER,
            })
        }
    }
    let mut read: Vec<(usize, EpisodeRow)> = Vec::new();
    for (no, line, complete) in it {
        if !complete || line.trim().is_empty() {
            continue;
        }
        let Some(row) = parse_episode(line) else {
            warn(format!("line {no} skipped: not `{EPISODES_HEADER}`"));
            continue;
        };
        read.push((no, row));
    }
    Ok(in_step_order(
        read,
        |r| r.step,
        |r| (r.step, r.mode.clone(), r.task.clone()),
        |a, b| a.step.cmp(&b.step),
    )
    .rows(warn))
}

fn parse_episode(line: &str) -> Option<EpisodeRow> {
    let mut fields = line.splitn(5, ',');
    let step = fields.next()?.parse().ok()?;
    let mode = match fields.next()? {
        "train" => EpisodeMode::Train,
        "eval" => EpisodeMode::Eval,
        other => EpisodeMode::Other(other.to_string()),
    };
    let ret = fields.next()?.parse().ok()?;
    let length = fields.next()?.parse().ok()?;
    let task = unquote(fields.next()?)?;
    Some(EpisodeRow {
        step,
        mode,
        ret,
        length,
        task,
    })
}

/// A CSV field: verbatim, or quoted with `""` for a quote inside.
fn unquote(field: &str) -> Option<String> {
    match field.strip_prefix('"') {
        None if field.contains('"') => None,
        None => Some(field.to_string()),
        Some(rest) => {
            let inner = rest.strip_suffix('"')?;
            let mut out = String::with_capacity(inner.len());
            let mut chars = inner.chars().peekable();
            while let Some(c) = chars.next() {
                if c == '"' {
                    // Inside a quoted field a quote is only valid doubled.
                    if chars.next() != Some('"') {
                        return None;
                    }
                }
                out.push(c);
            }
            Some(out)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(text: &str) -> (Vec<MetricRow>, Vec<String>) {
        let mut w = Vec::new();
        let rows = parse_metrics(text, &mut |s| w.push(s));
        (rows, w)
    }

    #[test]
    fn a_line_cut_short_is_ignored() {
        let text = "{\"step\":0,\"time\":1.0,\"eval/return_mean\":0.5}\n{\"step\":10,\"ti";
        let (rows, w) = metrics(text);
        assert_eq!(rows.len(), 1);
        assert!(w.is_empty(), "{w:?}");
        // A whole object that only lacks its newline is kept.
        let (rows, _) = metrics("{\"step\":0,\"a\":1}\n{\"step\":5,\"a\":2}");
        assert_eq!(rows.iter().map(|r| r.step).collect::<Vec<_>>(), vec![0, 5]);
    }

    #[test]
    fn resumed_rows_keep_the_last_copy() {
        let text = concat!(
            "{\"step\":0,\"eval/return_mean\":0.0}\n",
            "{\"step\":10,\"train/a\":1.0,\"perf/x\":3}\n",
            "{\"step\":20,\"train/a\":2.0,\"episode/return\":0.1}\n",
            "{\"step\":20,\"eval/return_mean\":0.2}\n",
            // resumed from the checkpoint at step 10: the rows from 10 on are written again
            "{\"step\":10,\"train/a\":1.5}\n",
            "{\"step\":20,\"train/a\":2.5}\n",
            "{\"step\":20,\"eval/return_mean\":0.3}\n",
            "{\"step\":20,\"eval/return_mean\":0.4}\n",
            "not json\n",
        );
        let (rows, w) = metrics(text);
        let got: Vec<(u64, Option<f64>, Option<f64>)> = rows
            .iter()
            .map(|r| {
                (
                    r.step,
                    r.values.get("train/a").copied(),
                    r.values.get("eval/return_mean").copied(),
                )
            })
            .collect();
        assert_eq!(
            got,
            vec![
                (0, None, Some(0.0)),
                (10, Some(1.5), None),
                (20, Some(2.5), None),
                (20, None, Some(0.4)),
            ]
        );
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].contains("line 9"), "{w:?}");
    }

    /// A run's lines as the training loop writes them: at each step after 0 a training line,
    /// then an evaluation line.
    fn written(evals: &[(u64, f64)]) -> Vec<String> {
        let mut lines = Vec::new();
        for (i, &(step, ret)) in evals.iter().enumerate() {
            if i > 0 {
                lines.push(format!(
                    "{{\"step\":{step},\"progress/updates\":{step},\"train/a\":{ret}}}"
                ));
            }
            lines.push(format!(
                "{{\"step\":{step},\"progress/updates\":{step},\"eval/return_mean\":{ret}}}"
            ));
        }
        lines
    }

    fn evals_of(rows: &[MetricRow]) -> Vec<(u64, f64)> {
        rows.iter()
            .filter_map(|r| Some((r.step, *r.values.get("eval/return_mean")?)))
            .collect()
    }

    #[test]
    fn a_reversed_file_is_read_in_step_order() {
        // Issue 29: a metrics.jsonl written backwards lost every evaluation but the one at
        // step 0 (each line "replayed" the one before it).
        let evals: Vec<(u64, f64)> = (0..=8u32)
            .map(|i| (u64::from(i) * 2500, f64::from(i) / 8.0))
            .collect();
        let lines = written(&evals);
        let (forward, w) = metrics(&(lines.join("\n") + "\n"));
        assert!(w.is_empty(), "{w:?}");
        let mut reversed = lines.clone();
        reversed.reverse();
        let (back, w) = metrics(&(reversed.join("\n") + "\n"));
        assert_eq!(evals_of(&back), evals);
        assert_eq!(back, forward);
        // Eight steps go back (the two lines of one step stay together), none is a replay.
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("8 line(s) out of step order (the first at line 3)"),
            "{w:?}"
        );
    }

    #[test]
    fn a_shuffled_file_keeps_every_line() {
        let evals = [(0, 0.0), (10, 0.25), (20, 0.5), (30, 1.0)];
        // 0e 10t 10e 20t 20e 30t 30e, shuffled.
        let lines = written(&evals);
        let shuffled = [5, 2, 4, 0, 6, 1, 3].map(|i| format!("{}\n", lines[i]));
        let (rows, w) = metrics(&shuffled.concat());
        let (forward, _) = metrics(&(lines.join("\n") + "\n"));
        assert_eq!(rows, forward);
        assert_eq!(evals_of(&rows), evals);
        // Lines 2 (10 after 30), 4 (0 after 20) and 6 (10 after 30) go back.
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("3 line(s) out of step order (the first at line 2)"),
            "{w:?}"
        );
    }

    #[test]
    fn a_repeated_evaluation_keeps_the_later_line_with_a_warning() {
        let evals = [(0, 0.0), (10, 0.25), (20, 0.5), (30, 1.0)];
        let mut lines = written(&evals);
        // The evaluation at 20 written twice, the second time 0.75; then the file reversed.
        lines.insert(5, lines[4].replace("0.5", "0.75"));
        let forward = lines.join("\n") + "\n";
        lines.reverse();
        let reversed = lines.join("\n") + "\n";
        let (rows, w) = metrics(&forward);
        assert_eq!(
            evals_of(&rows),
            vec![(0, 0.0), (10, 0.25), (20, 0.75), (30, 1.0)]
        );
        assert_eq!(
            w,
            vec!["1 repeated line(s) dropped (same step and keys; the last is kept)"]
        );
        // Reversed, 0.5 is the later line.
        let (rows, w) = metrics(&reversed);
        assert_eq!(
            evals_of(&rows),
            vec![(0, 0.0), (10, 0.25), (20, 0.5), (30, 1.0)]
        );
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].starts_with("3 line(s) out of step order"), "{w:?}");
        assert!(w[1].starts_with("1 repeated line(s) dropped"), "{w:?}");
    }

    #[test]
    fn a_replay_says_what_it_drops_without_writing_it_again() {
        // Resumed at 10 but killed again at 20: the old row at 30 is dropped (it belongs to
        // the run before the resume) and said.
        let text = concat!(
            "{\"step\":0,\"eval/return_mean\":0.0}\n",
            "{\"step\":10,\"train/a\":1.0}\n",
            "{\"step\":20,\"train/a\":2.0}\n",
            "{\"step\":30,\"train/a\":3.0}\n",
            "{\"step\":10,\"train/a\":1.5}\n",
            "{\"step\":20,\"train/a\":2.5}\n",
        );
        let (rows, w) = metrics(text);
        let a: Vec<(u64, f64)> = rows
            .iter()
            .filter_map(|r| Some((r.step, *r.values.get("train/a")?)))
            .collect();
        assert_eq!(a, vec![(10, 1.5), (20, 2.5)]);
        assert_eq!(
            w,
            vec!["line 5 goes back to step 10 and re-writes lines read before, as a resumed run does: 1 earlier row(s) at or after step 10 that it does not write again were dropped too"]
        );
    }

    #[test]
    fn pretraining_lines_share_a_step() {
        let text = concat!(
            "{\"step\":200,\"progress/updates\":10,\"train/a\":1}\n",
            "{\"step\":200,\"progress/updates\":20,\"train/a\":2}\n",
            "{\"step\":200,\"progress/updates\":20,\"train/a\":3}\n",
        );
        let (rows, _) = metrics(text);
        let a: Vec<f64> = rows.iter().map(|r| r.values["train/a"]).collect();
        assert_eq!(a, vec![1.0, 3.0]);
    }

    #[test]
    fn nulls_are_left_out() {
        let (rows, _) = metrics("{\"step\":3,\"time\":2.5,\"a\":null,\"b\":1}\n");
        assert_eq!(rows[0].time, Some(2.5));
        assert_eq!(rows[0].values.keys().collect::<Vec<_>>(), vec!["b"]);
    }

    #[test]
    fn episodes_quoted_and_truncated() {
        let text = "step,mode,return,length,task\n10,train,0.25,7,microgrid\n20,eval,1,3,\"gym:a,\"\"b\"\"\"\n30,eval,0.9";
        let mut w = Vec::new();
        let rows = parse_episodes(text, Path::new("e.csv"), &mut |s| w.push(s)).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].task, "gym:a,\"b\"");
        assert_eq!(rows[1].mode, EpisodeMode::Eval);
        assert!(w.is_empty());
        // A header cut short: no rows yet, not an error.
        assert!(parse_episodes("step,mo", Path::new("e.csv"), &mut |_| {})
            .unwrap()
            .is_empty());
        assert!(matches!(
            parse_episodes("a,b\n", Path::new("e.csv"), &mut |_| {}),
            Err(EvalError::BadEpisodesHeader { .. })
        ));
    }

    #[test]
    fn episodes_replayed_after_a_resume() {
        let text = "step,mode,return,length,task\n10,train,1,7,m\n20,train,2,7,m\n20,eval,0.5,3,m\n15,train,3,7,m\n20,eval,0.7,3,m\n";
        let rows = parse_episodes(text, Path::new("e.csv"), &mut |_| {}).unwrap();
        let got: Vec<(u64, f64)> = rows.iter().map(|r| (r.step, r.ret)).collect();
        assert_eq!(got, vec![(10, 1.0), (15, 3.0), (20, 0.7)]);
    }
}

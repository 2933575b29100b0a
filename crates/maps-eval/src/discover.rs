//! Finding run directories under folders and grouping them by (task, method, seed).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use crate::error::{io_err, EvalError};
use crate::run::Run;

/// Whether `dir` is a run directory: it holds `config.toml` and `metrics.jsonl`.
pub fn is_run_dir(dir: &Path) -> bool {
    dir.join("config.toml").is_file() && dir.join("metrics.jsonl").is_file()
}

/// The runs found under some folders.
#[derive(Debug, Default)]
pub struct Discovery {
    /// Every run that could be read, in path order.
    pub runs: Vec<Run>,
    /// Run directories that could not be read, with the reason.
    pub skipped: Vec<(PathBuf, String)>,
}

/// Finds every run directory at or below each of `roots` (a run directory's own subfolders
/// are not searched) and reads it. A run that cannot be read is listed in
/// [`Discovery::skipped`] rather than failing the rest; finding no run at all is
/// [`EvalError::NoRuns`].
pub fn discover(roots: &[PathBuf]) -> Result<Discovery, EvalError> {
    let mut dirs = Vec::new();
    for root in roots {
        if !root.is_dir() {
            if !root.exists() {
                return Err(EvalError::NoSuchFolder { path: root.clone() });
            }
            return Err(EvalError::NotAFolder { path: root.clone() });
        }
        walk(root, &mut dirs)?;
    }
    dirs.sort();
    dirs.dedup();
    let mut found = Discovery::default();
    for dir in dirs {
        match Run::read(&dir) {
            Ok(run) => found.runs.push(run),
            Err(e) => found.skipped.push((dir, crate::error::skipped_reason(&e))),
        }
    }
    if found.runs.is_empty() && found.skipped.is_empty() {
        return Err(EvalError::NoRuns {
            dirs: roots.to_vec(),
        });
    }
    Ok(found)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), EvalError> {
    if is_run_dir(dir) {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    let mut subdirs: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .map(|e| e.path())
        .collect();
    subdirs.sort();
    for sub in subdirs {
        walk(&sub, out)?;
    }
    Ok(())
}

/// Runs grouped by task and method, one run per seed.
#[derive(Debug, Default)]
pub struct Groups {
    /// Tasks in sorted order.
    pub tasks: Vec<String>,
    /// Methods: `scratch` first when present, then the others sorted. The index of a method
    /// here is its colour in every figure.
    pub methods: Vec<String>,
    /// (task, method) → runs sorted by seed.
    pub runs: BTreeMap<(String, String), Vec<Run>>,
    /// Runs dropped because another run had the same (task, method, seed), one line each.
    pub duplicates: Vec<String>,
}

impl Groups {
    /// Groups runs by (task, [`Run::method`], seed). When two runs share all three, the one
    /// that got further (more evaluation points, then the higher last step) is kept and the
    /// other is listed in [`Groups::duplicates`].
    pub fn new(runs: Vec<Run>) -> Self {
        let mut by_key: BTreeMap<(String, String, u64), Run> = BTreeMap::new();
        let mut duplicates = Vec::new();
        for run in runs {
            let key = (run.task.clone(), run.method(), run.seed);
            let progress = |r: &Run| {
                let e = r.evals();
                (e.len(), e.last().map_or(0, |p| p.step))
            };
            match by_key.remove(&key) {
                Some(old) => {
                    let (keep, drop) = if progress(&run) > progress(&old) {
                        (run, old)
                    } else {
                        (old, run)
                    };
                    duplicates.push(format!(
                        "{} (task {}, method {}, seed {}) is a duplicate of {}; kept the latter",
                        drop.dir.display(),
                        key.0,
                        key.1,
                        key.2,
                        keep.dir.display()
                    ));
                    by_key.insert(key, keep);
                }
                None => {
                    by_key.insert(key, run);
                }
            }
        }
        let mut groups = Groups {
            duplicates,
            ..Groups::default()
        };
        for ((task, method, _), run) in by_key {
            groups.runs.entry((task, method)).or_default().push(run);
        }
        let mut tasks: Vec<String> = groups.runs.keys().map(|k| k.0.clone()).collect();
        tasks.dedup();
        let mut methods: Vec<String> = groups.runs.keys().map(|k| k.1.clone()).collect();
        methods.sort_by(|a, b| method_order(a).cmp(&method_order(b)));
        methods.dedup();
        groups.tasks = tasks;
        groups.methods = methods;
        groups
    }

    /// The runs of a (task, method), if any.
    pub fn get(&self, task: &str, method: &str) -> Option<&[Run]> {
        self.runs
            .get(&(task.to_string(), method.to_string()))
            .map(Vec::as_slice)
    }
}

fn method_order(m: &str) -> (u8, &str) {
    (u8::from(m != "scratch"), m)
}

//! `maps report`: the evaluation report of every run under some folders (docs/report.md).

use std::collections::BTreeMap;
use std::path::PathBuf;

use maps_eval::bootstrap::BootstrapConfig;
use maps_eval::report::{self, Context};
use maps_eval::{discover, Analysis, AnalysisOptions, Groups, Thresholds};

use crate::usage::UsageError;

/// Arguments of `maps report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// Folders holding run directories, searched recursively (a run directory has config.toml
    /// and metrics.jsonl), e.g. `maps report runs/ablation runs/maps`.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Output folder (created), e.g. `--out paper/fig5.4`. Default: `report/` inside the first
    /// DIR.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Time-to-threshold threshold in return units, for every task (`--threshold 0.8`) or for
    /// one (`--threshold gym:ALE/SpaceInvaders-v5=1000`); repeat for several. Grid tasks
    /// default to 0.9, other tasks have none.
    #[arg(long, value_name = "X|TASK=X")]
    threshold: Vec<String>,
    /// The method that jump-start and probability of improvement compare with, e.g.
    /// `--baseline naive` (a run's method is its config `label`, else `transfer:S+P+R`-style
    /// from transfer.json, else `pretrain` or `scratch`).
    #[arg(long, default_value = "scratch", value_name = "METHOD")]
    baseline: String,
    /// Bootstrap resamples for every bootstrap interval, e.g. `--reps 10000`.
    #[arg(long, default_value_t = 2000)]
    reps: usize,
    /// Seed of the bootstrap resampling (same seed, same intervals), e.g. `--seed 1`.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Tables only: skip the PNG and SVG figures (faster), e.g. `--no-figures`.
    #[arg(long)]
    no_figures: bool,
}

/// Runs `maps report …`.
pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let thresholds = parse_thresholds(&args.threshold)?;
    if args.reps == 0 {
        return Err(UsageError::new("--reps must be at least 1", "the default is 2000").into());
    }
    let found = discover(&args.dirs)?;
    let mut notes: Vec<String> = found
        .skipped
        .iter()
        .map(|(dir, why)| format!("skipped {}: {}", dir.display(), why.replace('\n', " ")))
        .collect();
    for run in &found.runs {
        notes.extend(run.warnings.iter().cloned());
        if run.evals().is_empty() {
            notes.push(format!("{} has no evaluation yet", run.dir.display()));
        }
    }
    let runs = found.runs.len();
    if runs == 0 {
        return Err(UsageError::new(
            format!("no readable run under {}", display_dirs(&args.dirs)),
            format!(
                "{}; the reasons:\n{}",
                maps_eval::error::RUN_DIR_SHAPE,
                notes.join("\n")
            ),
        )
        .into());
    }
    let groups = Groups::new(found.runs);
    notes.extend(groups.duplicates.iter().cloned());
    let options = AnalysisOptions {
        baseline: args.baseline.clone(),
        thresholds,
        bootstrap: BootstrapConfig {
            reps: args.reps,
            seed: args.seed,
            ..BootstrapConfig::default()
        },
        ..AnalysisOptions::default()
    };
    for n in &notes {
        eprintln!("note: {n}");
    }
    let analysis = Analysis::new(&groups, options)?;
    // Also at the top of report.md: what a reader must know before reading the numbers
    // (settings that differ within a task, groups under 5 runs, early windows).
    for w in &analysis.warnings {
        eprintln!("warning: {w}");
    }
    if analysis.cells.is_empty() {
        return Err(UsageError::new(
            format!("none of the {runs} runs under {} has an evaluation yet", display_dirs(&args.dirs)),
            "evaluations (`eval/return_mean` lines of metrics.jsonl) run at step 0 and every train.eval_every steps; wait for one, or train with train.eval_every > 0",
        )
        .into());
    }
    let context = Context {
        roots: args.dirs.clone(),
        runs,
        notes,
    };
    let files = report::render(&analysis, &context, !args.no_figures);
    let out = args.out.unwrap_or_else(|| args.dirs[0].join("report"));
    report::write(&out, &files)?;
    eprintln!(
        "report of {runs} runs ({} tasks, {} methods) written to {}",
        analysis.tasks.len(),
        analysis.methods.len(),
        out.display()
    );
    println!("{}", out.join("report.md").display());
    Ok(())
}

fn display_dirs(dirs: &[PathBuf]) -> String {
    dirs.iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// `X` for every task, `TASK=X` for one task (the last `=` separates, task ids hold none).
fn parse_thresholds(values: &[String]) -> anyhow::Result<Thresholds> {
    let mut t = Thresholds {
        all: None,
        per_task: BTreeMap::new(),
    };
    for v in values {
        let bad = || {
            UsageError::new(
                format!("--threshold `{v}` is not a number or TASK=NUMBER"),
                "e.g. --threshold 0.8 or --threshold gym:ALE/SpaceInvaders-v5=1000",
            )
        };
        match v.rsplit_once('=') {
            Some((task, x)) => {
                let x: f64 = x.trim().parse().map_err(|_| bad())?;
                t.per_task.insert(task.trim().to_string(), x);
            }
            None => t.all = Some(v.trim().parse().map_err(|_| bad())?),
        }
    }
    Ok(t)
}

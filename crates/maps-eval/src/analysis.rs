//! Every number of a report, computed from grouped runs: per (task, method) the aligned
//! learning curve and the transfer metrics with Student-t and bootstrap intervals; per method
//! the rliable aggregates over tasks, the probability of improvement over the baseline and the
//! performance profile; the Table 5.1 rows of Space Invaders. Pure: no IO.

use std::collections::BTreeMap;

use crate::aggregate::{self, ScoreMatrix};
use crate::bootstrap::{self, BootstrapConfig};
use crate::curve::{align, Band, Curve};
use crate::discover::Groups;
use crate::error::EvalError;
use crate::scores::{self, Normalizer};
use crate::stats::{self, Interval};
use crate::transfer::{self, RunMetrics};

/// Thresholds of time to threshold: one for every task, per-task overrides, and the
/// defaults of [`scores::default_threshold`] otherwise.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Thresholds {
    pub all: Option<f64>,
    pub per_task: BTreeMap<String, f64>,
}

impl Thresholds {
    /// The threshold that applies to `task`, if any.
    pub fn for_task(&self, task: &str) -> Option<f64> {
        self.per_task
            .get(task)
            .copied()
            .or(self.all)
            .or_else(|| scores::default_threshold(task))
    }
}

/// What a report compares against and how intervals are made.
#[derive(Clone, Debug, PartialEq)]
pub struct AnalysisOptions {
    /// The method jump-start and probability of improvement compare with.
    pub baseline: String,
    pub thresholds: Thresholds,
    pub bootstrap: BootstrapConfig,
    /// Coverage of the Student-t intervals (0.95).
    pub level: f64,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        AnalysisOptions {
            baseline: "scratch".into(),
            thresholds: Thresholds::default(),
            bootstrap: BootstrapConfig::default(),
            level: 0.95,
        }
    }
}

/// A metric over the seeds of one (task, method).
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    pub values: Vec<f64>,
    pub mean: f64,
    /// Sample standard deviation (NaN for one seed).
    pub std: f64,
    /// `mean ± t(0.975, n−1)·s/√n`.
    pub t: Interval,
    /// Percentile bootstrap interval of the mean over seeds.
    pub boot: Interval,
}

impl Summary {
    fn of(values: Vec<f64>, opts: &AnalysisOptions, purpose: &str) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        Some(Summary {
            mean: stats::mean(&values),
            std: stats::std(&values),
            t: stats::t_interval(&values, opts.level),
            boot: bootstrap::mean_interval(&values, &opts.bootstrap, purpose),
            values,
        })
    }

    /// Number of seeds.
    pub fn n(&self) -> usize {
        self.values.len()
    }
}

/// Jump-start of a method over the baseline on one task.
#[derive(Clone, Debug, PartialEq)]
pub struct JumpStart {
    /// Welch interval of `mean(start) − mean(baseline start)`.
    pub t: Interval,
    /// Bootstrap interval, both sides resampled independently.
    pub boot: Interval,
}

/// Time to threshold of one (task, method).
#[derive(Clone, Debug, PartialEq)]
pub struct TimeToThreshold {
    pub threshold: f64,
    /// First step at which the mean over seeds reaches the threshold; `None`: not reached.
    pub step: Option<u64>,
    /// How many seeds reach it on their own curve.
    pub seeds_reaching: usize,
}

/// Everything about one (task, method).
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub task: String,
    pub method: String,
    /// Runs with at least one evaluation, by seed.
    pub runs: Vec<RunMetrics>,
    /// The seeds' curves, by seed.
    pub curves: Vec<Curve>,
    pub band: Band,
    /// Return at step 0 (seeds with a step-0 evaluation).
    pub start: Option<Summary>,
    pub asymptote: Summary,
    pub auc: Option<Summary>,
    pub final_return: Summary,
    /// `None` for the baseline itself, or when either side lacks step-0 evaluations.
    pub jump_start: Option<JumpStart>,
    pub threshold: Option<TimeToThreshold>,
}

impl Cell {
    /// Lowest and highest final evaluation step over the seeds (equal when the runs are
    /// complete and alike).
    pub fn final_steps(&self) -> (u64, u64) {
        let steps = self.runs.iter().map(|r| r.final_step);
        (steps.clone().min().unwrap_or(0), steps.max().unwrap_or(0))
    }
}

/// Which per-run score an aggregate is of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ScoreKind {
    /// Normalised asymptotic performance.
    Asymptote,
    /// Normalised area under the curve.
    Auc,
}

impl ScoreKind {
    pub const ALL: [ScoreKind; 2] = [ScoreKind::Asymptote, ScoreKind::Auc];

    /// Short name, as in tables and file names.
    pub fn name(self) -> &'static str {
        match self {
            ScoreKind::Asymptote => "asymptote",
            ScoreKind::Auc => "auc",
        }
    }

    /// Axis label.
    pub fn label(self) -> &'static str {
        match self {
            ScoreKind::Asymptote => "normalised asymptotic score",
            ScoreKind::Auc => "normalised area under the curve",
        }
    }
}

/// rliable's aggregates of one method over the tasks it was run on.
#[derive(Clone, Debug, PartialEq)]
pub struct Aggregate {
    pub method: String,
    pub score: ScoreKind,
    pub tasks: usize,
    pub runs: usize,
    /// IQM, median, mean, optimality gap ([`aggregate::AGGREGATE_NAMES`]), each with its
    /// stratified-bootstrap interval.
    pub values: Vec<Interval>,
}

/// Probability that a method improves on the baseline, over the tasks both were run on.
#[derive(Clone, Debug, PartialEq)]
pub struct Improvement {
    pub method: String,
    pub score: ScoreKind,
    pub tasks: usize,
    pub value: Interval,
}

/// The performance profile of one method (score distribution of the normalised asymptote).
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    pub method: String,
    pub taus: Vec<f64>,
    pub values: Vec<Interval>,
}

/// The Table 5.1 rows of one Space Invaders task: each method's final return.
#[derive(Clone, Debug, PartialEq)]
pub struct AtariTable {
    pub task: String,
    pub rows: Vec<(String, Summary, (u64, u64))>,
}

/// Every number of a report.
#[derive(Clone, Debug, PartialEq)]
pub struct Analysis {
    pub tasks: Vec<String>,
    /// Methods in colour order (see [`Groups::methods`]).
    pub methods: Vec<String>,
    pub baseline: String,
    pub normalizers: BTreeMap<String, Normalizer>,
    pub cells: Vec<Cell>,
    /// Tasks the aggregates leave out (their scores cannot be normalised).
    pub aggregate_tasks_left_out: Vec<String>,
    pub aggregates: Vec<Aggregate>,
    pub improvements: Vec<Improvement>,
    pub profiles: Vec<Profile>,
    pub atari: Vec<AtariTable>,
    pub options: AnalysisOptions,
}

impl Analysis {
    /// The cell of (task, method), if there were runs.
    pub fn cell(&self, task: &str, method: &str) -> Option<&Cell> {
        self.cells
            .iter()
            .find(|c| c.task == task && c.method == method)
    }

    /// Computes everything. The baseline must be one of the methods found, unless it is the
    /// default `scratch` (then the comparisons are simply left empty).
    pub fn new(groups: &Groups, options: AnalysisOptions) -> Result<Self, EvalError> {
        if !groups.methods.contains(&options.baseline) && options.baseline != "scratch" {
            return Err(EvalError::UnknownBaseline {
                method: options.baseline.clone(),
                known: groups.methods.clone(),
            });
        }
        let opts = &options;
        let normalizers: BTreeMap<String, Normalizer> = groups
            .tasks
            .iter()
            .map(|t| (t.clone(), scores::normalizer(t)))
            .collect();
        let mut cells = Vec::new();
        for ((task, method), runs) in &groups.runs {
            let norm = &normalizers[task];
            let mut curves = Vec::new();
            let mut metrics = Vec::new();
            for run in runs {
                let curve = Curve::from_evals(&run.evals());
                if let Some(m) = transfer::run_metrics(run.seed, &curve, norm) {
                    metrics.push(m);
                    curves.push(curve);
                }
            }
            if metrics.is_empty() {
                continue;
            }
            let key = format!("{task}/{method}");
            let band = align(&curves, opts.level);
            let threshold = opts.thresholds.for_task(task).map(|th| TimeToThreshold {
                threshold: th,
                step: transfer::time_to_threshold(&band, th, curves.len()),
                seeds_reaching: curves
                    .iter()
                    .filter(|c| c.values.iter().any(|&v| v >= th))
                    .count(),
            });
            let starts: Vec<f64> = metrics.iter().filter_map(|m| m.start).collect();
            let aucs: Vec<f64> = metrics.iter().filter_map(|m| m.auc).collect();
            cells.push(Cell {
                task: task.clone(),
                method: method.clone(),
                start: Summary::of(starts, opts, &format!("start/{key}")),
                asymptote: Summary::of(
                    metrics.iter().map(|m| m.asymptote).collect(),
                    opts,
                    &format!("asymptote/{key}"),
                )
                .expect("at least one run"),
                auc: Summary::of(aucs, opts, &format!("auc/{key}")),
                final_return: Summary::of(
                    metrics.iter().map(|m| m.final_return).collect(),
                    opts,
                    &format!("final/{key}"),
                )
                .expect("at least one run"),
                jump_start: None,
                threshold,
                runs: metrics,
                curves,
                band,
            });
        }
        // Tasks in order, methods in colour order within each.
        let position = |m: &str| groups.methods.iter().position(|x| x == m);
        cells.sort_by_key(|c| (c.task.clone(), position(&c.method)));
        // Jump-start against the baseline of the same task.
        let baseline_starts: BTreeMap<String, Vec<f64>> = cells
            .iter()
            .filter(|c| c.method == opts.baseline)
            .filter_map(|c| Some((c.task.clone(), c.start.as_ref()?.values.clone())))
            .collect();
        for cell in &mut cells {
            if cell.method == opts.baseline {
                continue;
            }
            let (Some(base), Some(start)) = (baseline_starts.get(&cell.task), &cell.start) else {
                continue;
            };
            cell.jump_start = Some(JumpStart {
                t: stats::welch_interval(&start.values, base, opts.level),
                boot: bootstrap::mean_difference_interval(
                    &start.values,
                    base,
                    &opts.bootstrap,
                    &format!("jump-start/{}/{}", cell.task, cell.method),
                ),
            });
        }

        let all_known = normalizers.values().all(|n| n.known) || groups.tasks.len() == 1;
        let aggregate_tasks: Vec<&String> = groups
            .tasks
            .iter()
            .filter(|t| all_known || normalizers[*t].known)
            .collect();
        let left_out = groups
            .tasks
            .iter()
            .filter(|t| !aggregate_tasks.contains(t))
            .cloned()
            .collect();
        let matrix = |method: &str, kind: ScoreKind, tasks: &[&String]| -> ScoreMatrix {
            ScoreMatrix {
                tasks: tasks
                    .iter()
                    .filter_map(|t| {
                        let cell = cells.iter().find(|c| &c.task == *t && c.method == method)?;
                        let norm = &normalizers[*t];
                        let v: Vec<f64> = match kind {
                            ScoreKind::Asymptote => {
                                cell.runs.iter().map(|r| norm.score(r.asymptote)).collect()
                            }
                            ScoreKind::Auc => cell.runs.iter().filter_map(|r| r.auc).collect(),
                        };
                        (!v.is_empty()).then_some(v)
                    })
                    .collect(),
            }
        };
        let mut aggregates = Vec::new();
        let mut improvements = Vec::new();
        let mut profiles = Vec::new();
        for kind in ScoreKind::ALL {
            for method in &groups.methods {
                let m = matrix(method, kind, &aggregate_tasks);
                if m.is_empty() {
                    continue;
                }
                aggregates.push(Aggregate {
                    method: method.clone(),
                    score: kind,
                    tasks: m.tasks.len(),
                    runs: m.len(),
                    values: bootstrap::stratified(
                        &m,
                        aggregate::aggregates,
                        &opts.bootstrap,
                        &format!("aggregates/{}/{method}", kind.name()),
                    ),
                });
                if *method == opts.baseline {
                    continue;
                }
                // Tasks both were run on, in one order.
                let common: Vec<&String> = aggregate_tasks
                    .iter()
                    .copied()
                    .filter(|t| {
                        let has = |meth: &str| matrix(meth, kind, &[*t]).tasks.len() == 1;
                        has(method) && has(&opts.baseline)
                    })
                    .collect();
                if common.is_empty() {
                    continue;
                }
                let (x, y) = (
                    matrix(method, kind, &common),
                    matrix(&opts.baseline, kind, &common),
                );
                improvements.push(Improvement {
                    method: method.clone(),
                    score: kind,
                    tasks: common.len(),
                    value: bootstrap::stratified_pair(
                        &x,
                        &y,
                        |a, b| vec![aggregate::probability_of_improvement(a, b)],
                        &opts.bootstrap,
                        &format!("improvement/{}/{method}", kind.name()),
                    )[0],
                });
            }
        }
        // Performance profiles of the normalised asymptote on one τ grid for every method.
        let matrices: Vec<(String, ScoreMatrix)> = groups
            .methods
            .iter()
            .map(|m| (m.clone(), matrix(m, ScoreKind::Asymptote, &aggregate_tasks)))
            .filter(|(_, s)| !s.is_empty())
            .collect();
        let top = matrices
            .iter()
            .flat_map(|(_, s)| s.pooled())
            .fold(1.0f64, f64::max);
        let bottom = matrices
            .iter()
            .flat_map(|(_, s)| s.pooled())
            .fold(0.0f64, f64::min);
        let taus: Vec<f64> = (0..=100)
            .map(|i| bottom + (top - bottom) * f64::from(i) / 100.0)
            .collect();
        for (method, m) in &matrices {
            profiles.push(Profile {
                method: method.clone(),
                values: bootstrap::stratified(
                    m,
                    |s| aggregate::score_distribution(s, &taus),
                    &opts.bootstrap,
                    &format!("profile/{method}"),
                ),
                taus: taus.clone(),
            });
        }

        let atari = groups
            .tasks
            .iter()
            .filter(|t| scores::atari_game(t).as_deref() == Some("SpaceInvaders"))
            .map(|task| AtariTable {
                task: task.clone(),
                rows: cells
                    .iter()
                    .filter(|c| &c.task == task)
                    .map(|c| (c.method.clone(), c.final_return.clone(), c.final_steps()))
                    .collect(),
            })
            .collect();

        // Only tasks and methods with an evaluated run appear.
        let tasks = groups
            .tasks
            .iter()
            .filter(|t| cells.iter().any(|c| &c.task == *t))
            .cloned()
            .collect();
        let methods = groups
            .methods
            .iter()
            .filter(|m| cells.iter().any(|c| &c.method == *m))
            .cloned()
            .collect();
        Ok(Analysis {
            tasks,
            methods,
            baseline: options.baseline.clone(),
            normalizers,
            cells,
            aggregate_tasks_left_out: left_out,
            aggregates,
            improvements,
            profiles,
            atari,
            options,
        })
    }
}

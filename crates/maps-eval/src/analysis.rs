//! Every number of a report, computed from grouped runs: per (task, method) the aligned
//! learning curve, the training settings and the transfer metrics with Student-t and bootstrap
//! intervals; per method the rliable aggregates over tasks, the probability of improvement over
//! the baseline and the performance profile; per task P(A > B) for every pair of methods; the
//! Table 5.1 rows of Space Invaders; and the warnings a reader needs (settings that differ
//! within a task, runs of one task from several builds, groups too small to bootstrap, early
//! windows not complete). Pure: no IO.

use std::collections::BTreeMap;

use crate::aggregate::{self, ScoreMatrix};
use crate::bootstrap::{self, BootstrapConfig};
use crate::curve::{align, Band, Curve};
use crate::discover::Groups;
use crate::error::EvalError;
use crate::pairwise::{self, Pairwise};
use crate::run::{Build, Run};
use crate::scores::{self, Normalizer};
use crate::settings::{self, Settings};
use crate::stats::{self, Interval};
use crate::transfer::{self, EarlyWindow, RunMetrics, ScoreKind};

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

/// Groups with fewer runs than this are warned about: their bootstrap intervals and
/// probabilities of improvement are degenerate (n runs have only C(2n−1, n) distinct
/// resamples: 3 for 2 runs, 35 for 4).
pub const FEW_RUNS: usize = 5;

/// A metric over the seeds of one (task, method).
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    pub values: Vec<f64>,
    pub mean: f64,
    /// Sample standard deviation (NaN for one seed).
    pub std: f64,
    /// `mean ± t(0.975, n−1)·s/√n`, clipped to the score's range when it is bounded.
    pub t: Interval,
    /// Whether `t` was clipped.
    pub t_clipped: bool,
    /// Percentile bootstrap interval of the mean over seeds.
    pub boot: Interval,
}

impl Summary {
    /// The summary of `values` (none: `None`); `bounds` is the score's range, if bounded.
    fn of(
        values: Vec<f64>,
        opts: &AnalysisOptions,
        purpose: &str,
        bounds: Option<(f64, f64)>,
    ) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let (t, t_clipped) = stats::clip(stats::t_interval(&values, opts.level), bounds);
        Some(Summary {
            mean: stats::mean(&values),
            std: stats::std(&values),
            t,
            t_clipped,
            boot: bootstrap::mean_interval(&values, &opts.bootstrap, purpose),
            values,
        })
    }

    /// Number of seeds.
    pub fn n(&self) -> usize {
        self.values.len()
    }
}

/// A jump-start of a method over the baseline on one task: the difference of the means of a
/// metric (zero-shot return or early return).
#[derive(Clone, Debug, PartialEq)]
pub struct JumpStart {
    /// Welch interval of `mean(method) − mean(baseline)`, clipped to the difference's range
    /// when the score is bounded ([−1, 1] for scores in [0, 1]).
    pub t: Interval,
    /// Whether `t` was clipped.
    pub t_clipped: bool,
    /// Bootstrap interval, both sides resampled independently.
    pub boot: Interval,
}

impl JumpStart {
    fn of(
        x: &Summary,
        base: &Summary,
        bounds: Option<(f64, f64)>,
        opts: &AnalysisOptions,
        purpose: &str,
    ) -> Self {
        let (t, t_clipped) = stats::clip(
            stats::welch_interval(&x.values, &base.values, opts.level),
            bounds.map(scores::difference_bounds),
        );
        JumpStart {
            t,
            t_clipped,
            boot: bootstrap::mean_difference_interval(
                &x.values,
                &base.values,
                &opts.bootstrap,
                purpose,
            ),
        }
    }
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
    /// The same runs' training settings.
    pub settings: Vec<Settings>,
    /// The same runs' builds: the one that started each, then one per resume ([`Run::builds`]).
    pub builds: Vec<Vec<Build>>,
    /// The seeds' curves, by seed.
    pub curves: Vec<Curve>,
    pub band: Band,
    /// Zero-shot return: the return at step 0 (seeds with a step-0 evaluation).
    pub start: Option<Summary>,
    /// Early return: the mean return over steps ≤ budget/4 (seeds whose window is complete).
    pub early: Option<Summary>,
    pub asymptote: Summary,
    pub auc: Option<Summary>,
    pub final_return: Summary,
    /// Jump-start of the zero-shot return; `None` for the baseline itself, or when either
    /// side lacks step-0 evaluations.
    pub jump_start: Option<JumpStart>,
    /// Early jump-start: of the early return, likewise.
    pub early_jump_start: Option<JumpStart>,
    pub threshold: Option<TimeToThreshold>,
}

impl Cell {
    /// Lowest and highest final evaluation step over the seeds (equal when the runs are
    /// complete and alike).
    pub fn final_steps(&self) -> (u64, u64) {
        let steps = self.runs.iter().map(|r| r.final_step);
        (steps.clone().min().unwrap_or(0), steps.max().unwrap_or(0))
    }

    /// The normalised per-run scores of one kind (runs without it left out).
    pub fn scores(&self, kind: ScoreKind, norm: &Normalizer) -> Vec<f64> {
        match kind {
            ScoreKind::Asymptote => self.runs.iter().map(|r| norm.score(r.asymptote)).collect(),
            // Normalised already.
            ScoreKind::Auc => self.runs.iter().filter_map(|r| r.auc).collect(),
            ScoreKind::Early => self
                .runs
                .iter()
                .filter_map(|r| Some(norm.score(r.early?)))
                .collect(),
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
    /// Per task, every pair of methods (see [`crate::pairwise`]).
    pub pairwise: Vec<Pairwise>,
    pub atari: Vec<AtariTable>,
    /// What a reader must know before reading the numbers, one line each.
    pub warnings: Vec<String>,
    pub options: AnalysisOptions,
}

impl Analysis {
    /// The cell of (task, method), if there were runs.
    pub fn cell(&self, task: &str, method: &str) -> Option<&Cell> {
        self.cells
            .iter()
            .find(|c| c.task == task && c.method == method)
    }

    /// The cells of one task, in method order.
    pub fn task_cells(&self, task: &str) -> Vec<&Cell> {
        self.methods
            .iter()
            .filter_map(|m| self.cell(task, m))
            .collect()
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
        let mut warnings = Vec::new();
        let mut cells: Vec<Cell> = groups
            .runs
            .iter()
            .filter_map(|((task, method), runs)| {
                build_cell(task, method, runs, &normalizers[task], opts, &mut warnings)
            })
            .collect();
        // Tasks in order, methods in colour order within each.
        let position = |m: &str| groups.methods.iter().position(|x| x == m);
        cells.sort_by_key(|c| (c.task.clone(), position(&c.method)));
        add_jump_starts(&mut cells, opts);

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
        let sm = ScoreMatrices {
            cells: &cells,
            normalizers: &normalizers,
        };
        let (aggregates, improvements) =
            aggregates_and_improvements(&sm, &groups.methods, &aggregate_tasks, opts);
        let profiles = profiles(&sm, &groups.methods, &aggregate_tasks, opts);
        let atari = atari_tables(&groups.tasks, &cells);

        // Only tasks and methods with an evaluated run appear.
        let tasks: Vec<String> = groups
            .tasks
            .iter()
            .filter(|t| cells.iter().any(|c| &c.task == *t))
            .cloned()
            .collect();
        let methods: Vec<String> = groups
            .methods
            .iter()
            .filter(|m| cells.iter().any(|c| &c.method == *m))
            .cloned()
            .collect();
        let mut analysis = Analysis {
            tasks,
            methods,
            baseline: options.baseline.clone(),
            normalizers,
            cells,
            aggregate_tasks_left_out: left_out,
            aggregates,
            improvements,
            profiles,
            pairwise: Vec::new(),
            atari,
            warnings,
            options,
        };
        analysis.pairwise = pairwise_comparisons(&analysis);
        let task_warnings = task_warnings(&analysis);
        analysis.warnings.extend(task_warnings);
        Ok(analysis)
    }
}

/// The cell of one (task, method) from its runs; `None` when none has evaluated yet. Notes
/// runs whose early window had to fall back on the last evaluation or is not complete.
fn build_cell(
    task: &str,
    method: &str,
    runs: &[Run],
    norm: &Normalizer,
    opts: &AnalysisOptions,
    warnings: &mut Vec<String>,
) -> Option<Cell> {
    let mut curves = Vec::new();
    let mut metrics = Vec::new();
    let mut run_settings = Vec::new();
    let mut builds = Vec::new();
    let (mut no_budget, mut incomplete) = (Vec::new(), Vec::new());
    for run in runs {
        let curve = Curve::from_evals(&run.evals());
        let window = transfer::early_window(run.budget, run.eval_every, &curve);
        match window {
            Some(EarlyWindow::LastEvaluation(_)) => no_budget.push(run.seed.to_string()),
            Some(EarlyWindow::Incomplete { budget, last }) => incomplete.push(format!(
                "seed {} (evaluated to step {last}, window steps ≤ {})",
                run.seed,
                budget as f64 / 4.0
            )),
            _ => {}
        }
        let early_budget = window.and_then(EarlyWindow::budget);
        if let Some(m) = transfer::run_metrics(run.seed, &curve, norm, early_budget) {
            metrics.push(m);
            curves.push(curve);
            run_settings.push(run.settings());
            builds.push(run.builds.clone());
        }
    }
    if metrics.is_empty() {
        return None;
    }
    if !no_budget.is_empty() {
        warnings.push(format!(
            "{task}/{method}: seed(s) {} have no `train.steps` in config.toml: their early window is the first quarter of their last evaluation step",
            no_budget.join(", ")
        ));
    }
    if !incomplete.is_empty() {
        warnings.push(format!(
            "{task}/{method}: no early return yet for {}: the early window is not complete",
            incomplete.join(", ")
        ));
    }
    let key = format!("{task}/{method}");
    let bounds = scores::return_bounds(task);
    let summary = |values: Vec<f64>, metric: &str| {
        Summary::of(values, opts, &format!("{metric}/{key}"), bounds)
    };
    let band = align(&curves, opts.level);
    let threshold = opts.thresholds.for_task(task).map(|th| TimeToThreshold {
        threshold: th,
        step: transfer::time_to_threshold(&band, th, curves.len()),
        seeds_reaching: curves
            .iter()
            .filter(|c| c.values.iter().any(|&v| v >= th))
            .count(),
    });
    Some(Cell {
        task: task.to_string(),
        method: method.to_string(),
        start: summary(metrics.iter().filter_map(|m| m.start).collect(), "start"),
        early: summary(metrics.iter().filter_map(|m| m.early).collect(), "early"),
        asymptote: summary(metrics.iter().map(|m| m.asymptote).collect(), "asymptote")
            .expect("at least one run"),
        auc: summary(metrics.iter().filter_map(|m| m.auc).collect(), "auc"),
        final_return: summary(metrics.iter().map(|m| m.final_return).collect(), "final")
            .expect("at least one run"),
        jump_start: None,
        early_jump_start: None,
        threshold,
        runs: metrics,
        settings: run_settings,
        builds,
        curves,
        band,
    })
}

/// Zero-shot and early jump-starts of every method against the baseline of the same task.
fn add_jump_starts(cells: &mut [Cell], opts: &AnalysisOptions) {
    let baseline: BTreeMap<String, (Option<Summary>, Option<Summary>)> = cells
        .iter()
        .filter(|c| c.method == opts.baseline)
        .map(|c| (c.task.clone(), (c.start.clone(), c.early.clone())))
        .collect();
    for cell in cells.iter_mut() {
        if cell.method == opts.baseline {
            continue;
        }
        let Some((base_start, base_early)) = baseline.get(&cell.task) else {
            continue;
        };
        let bounds = scores::return_bounds(&cell.task);
        let key = format!("{}/{}", cell.task, cell.method);
        let jump = |x: &Option<Summary>, base: &Option<Summary>, what: &str| {
            Some(JumpStart::of(
                x.as_ref()?,
                base.as_ref()?,
                bounds,
                opts,
                &format!("{what}/{key}"),
            ))
        };
        cell.jump_start = jump(&cell.start, base_start, "jump-start");
        cell.early_jump_start = jump(&cell.early, base_early, "early-jump-start");
    }
}

/// Score matrices (runs × tasks) of methods, from the cells.
struct ScoreMatrices<'a> {
    cells: &'a [Cell],
    normalizers: &'a BTreeMap<String, Normalizer>,
}

impl ScoreMatrices<'_> {
    /// The normalised scores of `method` of one kind on those of `tasks` it has them on.
    fn of(&self, method: &str, kind: ScoreKind, tasks: &[&String]) -> ScoreMatrix {
        ScoreMatrix {
            tasks: tasks
                .iter()
                .filter_map(|t| {
                    let cell = self
                        .cells
                        .iter()
                        .find(|c| &c.task == *t && c.method == method)?;
                    let v = cell.scores(kind, &self.normalizers[*t]);
                    (!v.is_empty()).then_some(v)
                })
                .collect(),
        }
    }
}

/// rliable's aggregates of every method and score over `tasks`, and each method's probability
/// of improvement over the baseline on the tasks both have.
fn aggregates_and_improvements(
    sm: &ScoreMatrices,
    methods: &[String],
    tasks: &[&String],
    opts: &AnalysisOptions,
) -> (Vec<Aggregate>, Vec<Improvement>) {
    let mut aggregates = Vec::new();
    let mut improvements = Vec::new();
    for kind in ScoreKind::ALL {
        for method in methods {
            let m = sm.of(method, kind, tasks);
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
            let common: Vec<&String> = tasks
                .iter()
                .copied()
                .filter(|t| {
                    let has = |meth: &str| sm.of(meth, kind, &[*t]).tasks.len() == 1;
                    has(method) && has(&opts.baseline)
                })
                .collect();
            if common.is_empty() {
                continue;
            }
            let (x, y) = (
                sm.of(method, kind, &common),
                sm.of(&opts.baseline, kind, &common),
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
    (aggregates, improvements)
}

/// Performance profiles of the normalised asymptote on one τ grid for every method.
fn profiles(
    sm: &ScoreMatrices,
    methods: &[String],
    tasks: &[&String],
    opts: &AnalysisOptions,
) -> Vec<Profile> {
    let matrices: Vec<(String, ScoreMatrix)> = methods
        .iter()
        .map(|m| (m.clone(), sm.of(m, ScoreKind::Asymptote, tasks)))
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
    matrices
        .iter()
        .map(|(method, m)| Profile {
            method: method.clone(),
            values: bootstrap::stratified(
                m,
                |s| aggregate::score_distribution(s, &taus),
                &opts.bootstrap,
                &format!("profile/{method}"),
            ),
            taus: taus.clone(),
        })
        .collect()
}

/// The Table 5.1 rows of every Space Invaders task.
fn atari_tables(tasks: &[String], cells: &[Cell]) -> Vec<AtariTable> {
    tasks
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
        .collect()
}

/// The builds of some cells' runs, each with the runs it wrote per method (in the cells'
/// order); a run resumed by another build counts under each build that wrote it.
pub fn builds_of<'a>(cells: &[&'a Cell]) -> BTreeMap<&'a Build, Vec<(&'a str, usize)>> {
    let mut out: BTreeMap<&Build, Vec<(&str, usize)>> = BTreeMap::new();
    for c in cells {
        for run in &c.builds {
            let mut distinct: Vec<&Build> = run.iter().collect();
            distinct.sort();
            distinct.dedup();
            for b in distinct {
                let methods = out.entry(b).or_default();
                match methods.iter_mut().find(|(m, _)| *m == c.method) {
                    Some((_, n)) => *n += 1,
                    None => methods.push((&c.method, 1)),
                }
            }
        }
    }
    out
}

/// The warning for a task whose runs come from more than one build (run.json's `git_commit`
/// and `git_dirty`): one figure would compare code that changed between its arms or seeds.
fn builds_warning(task: &str, cells: &[&Cell]) -> Option<String> {
    let builds = builds_of(cells);
    if builds.len() < 2 {
        return None;
    }
    let parts: Vec<String> = builds
        .iter()
        .map(|(b, methods)| {
            let runs: Vec<String> = methods.iter().map(|(m, n)| format!("{m} {n}")).collect();
            format!("{} ({})", b.short(), runs.join(", "))
        })
        .collect();
    Some(format!(
        "{task}: its runs come from {} builds (run.json `git_commit`, `git_dirty`; a resumed run counts under each build that wrote it): {}: its figures may compare code that changed between them",
        builds.len(),
        parts.join("; ")
    ))
}

/// P(A > B) for every pair of methods on every task.
fn pairwise_comparisons(a: &Analysis) -> Vec<Pairwise> {
    let mut out = Vec::new();
    for task in &a.tasks {
        let cells = a.task_cells(task);
        let names: Vec<&str> = cells.iter().map(|c| c.method.as_str()).collect();
        let norm = &a.normalizers[task];
        let scores = |m: &str, kind: ScoreKind| {
            cells
                .iter()
                .find(|c| c.method == m)
                .map_or_else(Vec::new, |c| c.scores(kind, norm))
        };
        out.extend(pairwise::all_pairs(
            task,
            &names,
            &scores,
            &a.options.bootstrap,
            a.options.level,
        ));
    }
    out
}

/// Per task: the settings in which its methods differ, builds when its runs come from more
/// than one, and the groups with fewer than [`FEW_RUNS`] runs.
fn task_warnings(a: &Analysis) -> Vec<String> {
    let mut out = Vec::new();
    for task in &a.tasks {
        let cells = a.task_cells(task);
        let methods: Vec<(&str, &[Settings])> = cells
            .iter()
            .map(|c| (c.method.as_str(), c.settings.as_slice()))
            .collect();
        out.extend(settings::differences(task, &methods));
        out.extend(builds_warning(task, &cells));
        let few: Vec<String> = cells
            .iter()
            .filter(|c| c.runs.len() < FEW_RUNS)
            .map(|c| format!("{} ({})", c.method, c.runs.len()))
            .collect();
        if !few.is_empty() {
            out.push(format!(
                "{task}: fewer than {FEW_RUNS} runs in {}: their bootstrap intervals and probabilities of improvement are degenerate (n runs have only C(2n−1, n) distinct resamples: 3 for 2, 35 for 4)",
                few.join(", ")
            ));
        }
    }
    out
}

//! The report of `maps report`: Markdown and CSV tables and PNG + SVG figures made from an
//! [`Analysis`], returned as named files so that the caller decides where they go (and tests
//! can compare them). docs/report.md describes every table and figure.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::aggregate::AGGREGATE_NAMES;
use crate::analysis::{self, Analysis, AtariTable, Cell, JumpStart, Summary};
use crate::plot::charts::{IntervalChart, IntervalPanel, IntervalRow, LineChart, Series};
use crate::plot::{method_color, Figure, Rgb};
use crate::scores::{self, PUBLISHED_SPACE_INVADERS_5M};
use crate::settings;
use crate::stats::Interval;
use crate::transfer::ScoreKind;

/// One output file: its path relative to the report folder and its contents.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReportFile {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// What the report says about its input besides the numbers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Context {
    /// The folders given, as the user wrote them.
    pub roots: Vec<PathBuf>,
    /// Runs read.
    pub runs: usize,
    /// Notes: skipped runs, duplicates, reader warnings.
    pub notes: Vec<String>,
}

/// PNG figures are rasterised at this many pixels per point.
pub const PNG_SCALE: f64 = 2.0;

/// Builds every file of the report; `figures: false` leaves out the PNG and SVG figures.
pub fn render(analysis: &Analysis, context: &Context, figures: bool) -> Vec<ReportFile> {
    let mut files = vec![
        text_file("report.md", markdown(analysis, context, figures)),
        text_file("transfer.csv", transfer_csv(analysis)),
        text_file("threshold.csv", threshold_csv(analysis)),
        text_file("aggregates.csv", aggregates_csv(analysis)),
        text_file("improvement.csv", improvement_csv(analysis)),
        text_file("pairwise.csv", pairwise_csv(analysis)),
        text_file("curves.csv", curves_csv(analysis)),
        text_file("profiles.csv", profiles_csv(analysis)),
        text_file("provenance.csv", provenance_csv(analysis)),
    ];
    for table in &analysis.atari {
        files.push(text_file(
            &format!("table-5.1-{}.csv", slug(&table.task)),
            atari_csv(analysis, &table.task),
        ));
    }
    if figures {
        for (name, fig) in all_figures(analysis) {
            files.push(ReportFile {
                name: format!("figures/{name}.svg"),
                bytes: fig.to_svg().into_bytes(),
            });
            files.push(ReportFile {
                name: format!("figures/{name}.png"),
                bytes: fig.to_png(PNG_SCALE),
            });
        }
    }
    files
}

fn text_file(name: &str, text: String) -> ReportFile {
    ReportFile {
        name: name.to_string(),
        bytes: text.into_bytes(),
    }
}

/// A task id as a file name part: `gym:ALE/SpaceInvaders-v5` → `gym-ALE-SpaceInvaders-v5`.
pub fn slug(task: &str) -> String {
    let s: String = task
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '-'
            }
        })
        .collect();
    s.split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

/// Digits a number may gain beyond its precision before it is written in scientific notation.
const MAX_EXTRA_DECIMALS: usize = 6;

/// `x` with `decimals` decimals, such that a sign is never lost: a number that is not zero
/// but rounds to zero at that precision gains decimals until its first digit shows
/// (`-0.0004` with 3 decimals is `-0.0004`, not `-0.000`, and `0.0004` is not `0.000`), and
/// past [`MAX_EXTRA_DECIMALS`] more it is written as `4e-12`; zero itself (also `-0.0`) has no
/// sign. So an interval that excludes 0 never prints a bound of 0 (issue 29). `x` is finite.
fn fixed(x: f64, decimals: usize) -> String {
    if x == 0.0 {
        return format!("{:.decimals$}", 0.0);
    }
    for d in decimals..=decimals + MAX_EXTRA_DECIMALS {
        let text = format!("{x:.d$}");
        if text.parse::<f64>().is_ok_and(|y| y != 0.0) {
            return text;
        }
    }
    format!("{x:.0e}")
}

/// A number for Markdown with `decimals` decimals ([`fixed`]); `—` for NaN.
fn num_with(x: f64, decimals: usize) -> String {
    if x.is_finite() {
        fixed(x, decimals)
    } else {
        "—".into()
    }
}

/// Decimals for numbers of this magnitude: 3, or 1 from 100 on.
fn decimals_for(magnitude: f64) -> usize {
    if magnitude >= 100.0 {
        1
    } else {
        3
    }
}

/// A number for Markdown: 3 decimals, 1 for magnitudes of 100 and more; `—` for NaN.
fn num(x: f64) -> String {
    num_with(x, decimals_for(x.abs()))
}

/// A number for CSV: 6 decimals ([`fixed`]: more when it would round to zero), empty for NaN.
fn csv_num(x: f64) -> String {
    if x.is_finite() {
        fixed(x, 6)
    } else {
        String::new()
    }
}

/// `point [lo, hi]`, or the point alone without bounds.
fn with_interval(iv: &Interval) -> String {
    if iv.lo.is_finite() && iv.hi.is_finite() {
        let d = decimals_for(iv.point.abs().max(iv.lo.abs()).max(iv.hi.abs()));
        format!(
            "{} [{}, {}]",
            num_with(iv.point, d),
            num_with(iv.lo, d),
            num_with(iv.hi, d)
        )
    } else {
        num(iv.point)
    }
}

fn steps_text(c: &Cell) -> String {
    match c.final_steps() {
        (a, b) if a == b => a.to_string(),
        (a, b) => format!("{a}–{b}"),
    }
}

fn threshold_text(c: &Cell) -> String {
    match &c.threshold {
        None => "—".into(),
        Some(t) => {
            let at = t
                .step
                .map_or_else(|| "not reached".to_string(), |s| s.to_string());
            format!("{at} ({}/{} seeds)", t.seeds_reaching, c.runs.len())
        }
    }
}

fn markdown(a: &Analysis, ctx: &Context, figures: bool) -> String {
    let o = &a.options;
    let mut s = String::new();
    let roots: Vec<String> = ctx
        .roots
        .iter()
        .map(|r| format!("`{}`", r.display()))
        .collect();
    let _ = writeln!(s, "# maps report\n");
    let _ = writeln!(
        s,
        "{} runs under {}: {} task(s), {} method(s). Baseline: `{}`. Intervals: Student-t {:.0}% over seeds (`mean ± t·s/√n`); stratified bootstrap {:.0}%, {} resamples, seed {} (percentile). Definitions: docs/report.md.\n",
        ctx.runs,
        roots.join(", "),
        a.tasks.len(),
        a.methods.len(),
        a.baseline,
        o.level * 100.0,
        o.bootstrap.confidence * 100.0,
        o.bootstrap.reps,
        o.bootstrap.seed
    );
    if !a.warnings.is_empty() {
        let _ = writeln!(s, "## Warnings\n");
        for w in &a.warnings {
            let _ = writeln!(s, "- {w}");
        }
        let _ = writeln!(s);
    }
    for task in &a.tasks {
        task_section(&mut s, a, task, figures);
    }
    aggregates_section(&mut s, a, figures);
    improvement_section(&mut s, a, figures);
    pairwise_section(&mut s, a);
    profile_section(&mut s, a, figures);
    atari_section(&mut s, a, figures);
    provenance_section(&mut s, a);
    if !ctx.notes.is_empty() {
        let _ = writeln!(s, "## Notes\n");
        for n in &ctx.notes {
            let _ = writeln!(s, "- {n}");
        }
        let _ = writeln!(s);
    }
    s
}

/// The aggregates over tasks, one table per score.
fn aggregates_section(s: &mut String, a: &Analysis, figures: bool) {
    if !a.aggregates.is_empty() {
        let _ = writeln!(s, "## Aggregates over tasks\n");
        if !a.aggregate_tasks_left_out.is_empty() {
            let _ = writeln!(
                s,
                "Left out (no normalisation known): {}.\n",
                a.aggregate_tasks_left_out.join(", ")
            );
        }
        for kind in ScoreKind::ALL {
            let rows: Vec<_> = a.aggregates.iter().filter(|g| g.score == kind).collect();
            if rows.is_empty() {
                continue;
            }
            let _ = writeln!(
                s,
                "Score per run: {}. Point estimate [95% stratified-bootstrap interval].\n",
                kind.label()
            );
            let _ = writeln!(
                s,
                "| method | tasks | runs | {} |",
                AGGREGATE_NAMES.join(" | ")
            );
            let _ = writeln!(s, "|---|---|---|---|---|---|---|");
            for g in rows {
                let cells: Vec<String> = g.values.iter().map(with_interval).collect();
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} |",
                    g.method,
                    g.tasks,
                    g.runs,
                    cells.join(" | ")
                );
            }
            let _ = writeln!(s);
            if figures {
                let _ = writeln!(
                    s,
                    "![aggregates: {}](figures/aggregates-{}.png)\n",
                    kind.name(),
                    kind.name()
                );
            }
        }
    }
}

/// Each method's probability of improvement over the baseline.
fn improvement_section(s: &mut String, a: &Analysis, figures: bool) {
    if !a.improvements.is_empty() {
        let _ = writeln!(s, "## Probability of improvement over `{}`\n", a.baseline);
        let _ = writeln!(
            s,
            "P(X > {}) as rliable's Mann–Whitney form, averaged over the tasks both were run on. [95% stratified-bootstrap interval]\n",
            a.baseline
        );
        let headings: Vec<&str> = ScoreKind::ALL.iter().map(|k| k.heading()).collect();
        let _ = writeln!(s, "| method | tasks | {} |", headings.join(" | "));
        let _ = writeln!(s, "|---|---|{}", "---|".repeat(headings.len()));
        for method in &a.methods {
            let get = |k: ScoreKind| {
                a.improvements
                    .iter()
                    .find(|i| &i.method == method && i.score == k)
            };
            let Some(first) = ScoreKind::ALL.iter().find_map(|&k| get(k)) else {
                continue;
            };
            let cells: Vec<String> = ScoreKind::ALL
                .iter()
                .map(|&k| get(k).map_or("—".into(), |i| with_interval(&i.value)))
                .collect();
            let _ = writeln!(s, "| {method} | {} | {} |", first.tasks, cells.join(" | "));
        }
        let _ = writeln!(s);
        if figures {
            let _ = writeln!(
                s,
                "![probability of improvement](figures/improvement.png)\n"
            );
        }
    }
}

/// The performance profile's figure.
fn profile_section(s: &mut String, a: &Analysis, figures: bool) {
    if figures && !a.profiles.is_empty() {
        let _ = writeln!(s, "## Performance profile\n");
        let _ = writeln!(
            s,
            "Fraction of runs (all tasks) whose normalised asymptotic score exceeds τ, with 95% stratified-bootstrap bands.\n"
        );
        let _ = writeln!(s, "![performance profile](figures/profile.png)\n");
    }
}

/// The builds each method's runs come from, per task.
fn provenance_section(s: &mut String, a: &Analysis) {
    let _ = writeln!(
        s,
        "## Provenance
"
    );
    let _ = writeln!(
        s,
        "The builds of `maps` that wrote the runs (run.json `git_commit`, first 7 characters, and `git_dirty`), with the number of runs each wrote; a run resumed by another build counts under each. Every run, and every resume: provenance.csv.
"
    );
    let _ = writeln!(s, "| task | method | runs | builds |");
    let _ = writeln!(s, "|---|---|---|---|");
    for task in &a.tasks {
        for c in a.task_cells(task) {
            let builds: Vec<String> = analysis::builds_of(&[c])
                .iter()
                .map(|(b, runs)| format!("{} ({})", b.short(), runs[0].1))
                .collect();
            let _ = writeln!(
                s,
                "| {task} | {} | {} | {} |",
                c.method,
                c.runs.len(),
                builds.join(", ")
            );
        }
    }
    let _ = writeln!(s);
}

/// Table 5.1 of each Space Invaders task.
fn atari_section(s: &mut String, a: &Analysis, figures: bool) {
    for table in &a.atari {
        let _ = writeln!(s, "## Table 5.1: {} at 5M steps\n", table.task);
        let _ = writeln!(
            s,
            "Final score: return of the last evaluation, mean ± standard deviation over seeds (the published rows as printed in thesis Table 5.1).\n"
        );
        let _ = writeln!(
            s,
            "| method | score | seeds | at step | 95% interval (t) | source |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for (name, mean, pm) in PUBLISHED_SPACE_INVADERS_5M {
            let _ = writeln!(
                s,
                "| {name} | {mean:.0} ± {pm:.0} | — | 5000000 | — | published |"
            );
        }
        for (method, sum, (lo, hi)) in &table.rows {
            let at = if lo == hi {
                lo.to_string()
            } else {
                format!("{lo}–{hi}")
            };
            let _ = writeln!(
                s,
                "| {method} | {:.0} ± {} | {} | {at} | [{}, {}] | this report |",
                sum.mean,
                if sum.std.is_finite() {
                    format!("{:.0}", sum.std)
                } else {
                    "—".into()
                },
                sum.n(),
                num(sum.t.lo),
                num(sum.t.hi)
            );
        }
        let _ = writeln!(s);
        if figures {
            let _ = writeln!(
                s,
                "![final score](figures/final-{}.png)\n",
                slug(&table.task)
            );
        }
    }
}

/// One task's section: its settings, its table of transfer metrics, its figures.
fn task_section(s: &mut String, a: &Analysis, task: &str, figures: bool) {
    let o = &a.options;
    let norm = &a.normalizers[task];
    let _ = writeln!(s, "## {task}\n");
    let threshold = o.thresholds.for_task(task);
    let _ = writeln!(
        s,
        "Normalisation: {}. Time to threshold: {}.\n",
        norm.source,
        threshold.map_or("no threshold (pass --threshold)".to_string(), |t| format!(
            "first step where the mean over seeds reaches {t}"
        ))
    );
    settings_table(s, a, task);
    let _ = writeln!(
        s,
        "| method | seeds | final step | zero-shot return | jump-start | early return | early jump-start | asymptote | normalised AUC | time to threshold |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    let mut clipped = 0;
    for c in a.task_cells(task) {
        let mut summary = |x: Option<&Summary>| {
            x.map_or("—".into(), |x| {
                clipped += usize::from(x.t_clipped);
                with_interval(&x.t)
            })
        };
        let cols = [
            summary(c.start.as_ref()),
            summary(c.early.as_ref()),
            summary(Some(&c.asymptote)),
            summary(c.auc.as_ref()),
        ];
        let mut jump = |j: Option<&JumpStart>| {
            if c.method == a.baseline {
                return "baseline".to_string();
            }
            j.map_or("—".into(), |j| {
                clipped += usize::from(j.t_clipped);
                with_interval(&j.t)
            })
        };
        let jumps = [
            jump(c.jump_start.as_ref()),
            jump(c.early_jump_start.as_ref()),
        ];
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            c.method,
            c.runs.len(),
            steps_text(c),
            cols[0],
            jumps[0],
            cols[1],
            jumps[1],
            cols[2],
            cols[3],
            threshold_text(c)
        );
    }
    let _ = writeln!(
        s,
        "\nMean [95% Student-t interval] over seeds. Zero-shot return: the evaluation at step 0, before any update; early return: the mean of the evaluations at steps ≤ budget/4 (step 0 included). Jump-starts: a method's mean minus the baseline's, with Welch's interval. Bootstrap intervals: transfer.csv."
    );
    if let Some((lo, hi)) = scores::return_bounds(task) {
        let (dlo, dhi) = scores::difference_bounds((lo, hi));
        let _ = writeln!(
            s,
            "\nThese scores lie in [{lo}, {hi}], so their t-intervals are clipped to [{lo}, {hi}] and the jump-starts' to [{}, {dhi}]; intervals clipped in this table: {clipped}.",
            num_with(dlo, 0).replace('-', "−")
        );
    }
    let _ = writeln!(s);
    if figures {
        let slug = slug(task);
        let _ = writeln!(
            s,
            "![learning curves: {task}](figures/curves-{slug}.png)\n\n![intervals: {task}](figures/intervals-{slug}.png)\n"
        );
    }
}

/// The settings each method of a task fine-tuned with, from the runs' config.toml.
fn settings_table(s: &mut String, a: &Analysis, task: &str) {
    let _ = writeln!(
        s,
        "Training settings (config.toml `{}`):\n",
        settings::KEYS.join("`, `")
    );
    let _ = writeln!(
        s,
        "| method | runs | {} | early window |",
        settings::NAMES.join(" | ")
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for c in a.task_cells(task) {
        let cols: Vec<String> = (0..settings::NAMES.len())
            .map(|k| settings::describe(&c.settings, k))
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            c.method,
            c.settings.len(),
            cols.join(" | "),
            early_window_text(c)
        );
    }
    let _ = writeln!(s);
}

/// The early windows of a cell's runs: `steps ≤ 20000`, the last evaluation for runs without
/// a budget.
fn early_window_text(c: &Cell) -> String {
    let (budgets, unknown) = settings::values(&c.settings, 1);
    let mut parts: Vec<String> = budgets
        .iter()
        .map(|&b| (b as f64 / 4.0).to_string())
        .collect();
    if unknown {
        parts.push("last evaluation/4".into());
    }
    format!("steps ≤ {}", parts.join(", "))
}

/// P(A > B) for every pair of methods, per task.
fn pairwise_section(s: &mut String, a: &Analysis) {
    if a.pairwise.is_empty() {
        return;
    }
    let _ = writeln!(s, "## Pairwise comparisons\n");
    let _ = writeln!(
        s,
        "P(A > B) on one task: rliable's Mann–Whitney form (the fraction of run pairs where A scores higher, ties ½) [95% bootstrap interval, both methods' runs resampled independently]. Each pair appears once, A before B in method order; P(B > A) = 1 − P(A > B), interval [1 − hi, 1 − lo]. Below each, Δ: mean(A) − mean(B) [95% Welch interval]. Per-score run counts: pairwise.csv.\n"
    );
    let headings: Vec<&str> = ScoreKind::PAIRWISE.iter().map(|k| k.heading()).collect();
    for task in &a.tasks {
        let rows: Vec<_> = a.pairwise.iter().filter(|p| &p.task == task).collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(s, "### {task}\n");
        let _ = writeln!(s, "| A | B | runs | {} |", headings.join(" | "));
        let _ = writeln!(s, "|---|---|---|{}", "---|".repeat(headings.len()));
        let mut pairs: Vec<(&str, &str)> =
            rows.iter().map(|p| (p.a.as_str(), p.b.as_str())).collect();
        pairs.dedup();
        for (x, y) in pairs {
            let cols: Vec<String> = ScoreKind::PAIRWISE
                .iter()
                .map(|&k| {
                    rows.iter()
                        .find(|p| p.a == x && p.b == y && p.score == k)
                        .map_or("—".into(), |p| {
                            format!(
                                "{}<br>Δ {}",
                                with_interval(&p.value),
                                with_interval(&p.difference)
                            )
                        })
                })
                .collect();
            let n = |m: &str| a.cell(task, m).map_or(0, |c| c.runs.len());
            let _ = writeln!(
                s,
                "| {x} | {y} | {}, {} | {} |",
                n(x),
                n(y),
                cols.join(" | ")
            );
        }
        let _ = writeln!(s);
    }
}

fn summary_row(s: &mut String, task: &str, c: &Cell, metric: &str, sum: &Summary) {
    let (lo, hi) = c.final_steps();
    let _ = writeln!(
        s,
        "{},{},{metric},{},{lo},{hi},{},{},{},{},{},{},{}",
        csv_field(task),
        csv_field(&c.method),
        sum.n(),
        csv_num(sum.mean),
        csv_num(sum.std),
        csv_num(sum.t.lo),
        csv_num(sum.t.hi),
        csv_num(sum.boot.lo),
        csv_num(sum.boot.hi),
        sum.t_clipped
    );
}

fn jump_row(s: &mut String, c: &Cell, metric: &str, j: &JumpStart, n: usize) {
    let (lo, hi) = c.final_steps();
    let _ = writeln!(
        s,
        "{},{},{metric},{n},{lo},{hi},{},,{},{},{},{},{}",
        csv_field(&c.task),
        csv_field(&c.method),
        csv_num(j.t.point),
        csv_num(j.t.lo),
        csv_num(j.t.hi),
        csv_num(j.boot.lo),
        csv_num(j.boot.hi),
        j.t_clipped
    );
}

fn transfer_csv(a: &Analysis) -> String {
    let mut s = String::from("task,method,metric,seeds,final_step_min,final_step_max,mean,std,t_lo,t_hi,boot_lo,boot_hi,t_clipped\n");
    for c in &a.cells {
        if let Some(x) = &c.start {
            summary_row(&mut s, &c.task, c, "start", x);
        }
        if let (Some(j), Some(x)) = (&c.jump_start, &c.start) {
            jump_row(&mut s, c, "jump_start", j, x.n());
        }
        if let Some(x) = &c.early {
            summary_row(&mut s, &c.task, c, "early", x);
        }
        if let (Some(j), Some(x)) = (&c.early_jump_start, &c.early) {
            jump_row(&mut s, c, "early_jump_start", j, x.n());
        }
        summary_row(&mut s, &c.task, c, "asymptote", &c.asymptote);
        if let Some(x) = &c.auc {
            summary_row(&mut s, &c.task, c, "auc", x);
        }
        summary_row(&mut s, &c.task, c, "final", &c.final_return);
    }
    s
}

fn threshold_csv(a: &Analysis) -> String {
    let mut s = String::from("task,method,threshold,step,seeds_reaching,seeds\n");
    for c in &a.cells {
        if let Some(t) = &c.threshold {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{}",
                csv_field(&c.task),
                csv_field(&c.method),
                t.threshold,
                t.step.map_or("not reached".into(), |x| x.to_string()),
                t.seeds_reaching,
                c.runs.len()
            );
        }
    }
    s
}

fn aggregates_csv(a: &Analysis) -> String {
    let mut s = String::from("score,method,tasks,runs,statistic,point,lo,hi\n");
    for g in &a.aggregates {
        for (name, v) in AGGREGATE_NAMES.iter().zip(&g.values) {
            let _ = writeln!(
                s,
                "{},{},{},{},{name},{},{},{}",
                g.score.name(),
                csv_field(&g.method),
                g.tasks,
                g.runs,
                csv_num(v.point),
                csv_num(v.lo),
                csv_num(v.hi)
            );
        }
    }
    s
}

fn improvement_csv(a: &Analysis) -> String {
    let mut s = String::from("score,method,baseline,tasks,point,lo,hi\n");
    for i in &a.improvements {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{}",
            i.score.name(),
            csv_field(&i.method),
            csv_field(&a.baseline),
            i.tasks,
            csv_num(i.value.point),
            csv_num(i.value.lo),
            csv_num(i.value.hi)
        );
    }
    s
}

fn pairwise_csv(a: &Analysis) -> String {
    let mut s = String::from("task,metric,a,b,n_a,n_b,p,lo,hi,diff,diff_lo,diff_hi\n");
    for p in &a.pairwise {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            csv_field(&p.task),
            p.score.name(),
            csv_field(&p.a),
            csv_field(&p.b),
            p.n_a,
            p.n_b,
            csv_num(p.value.point),
            csv_num(p.value.lo),
            csv_num(p.value.hi),
            csv_num(p.difference.point),
            csv_num(p.difference.lo),
            csv_num(p.difference.hi)
        );
    }
    s
}

fn curves_csv(a: &Analysis) -> String {
    let mut s = String::from("task,method,step,seeds,mean,t_lo,t_hi\n");
    for c in &a.cells {
        let b = &c.band;
        for i in 0..b.steps.len() {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{}",
                csv_field(&c.task),
                csv_field(&c.method),
                b.steps[i],
                b.n[i],
                csv_num(b.mean[i]),
                csv_num(b.lo[i]),
                csv_num(b.hi[i])
            );
        }
    }
    s
}

fn profiles_csv(a: &Analysis) -> String {
    let mut s = String::from("method,tau,fraction,lo,hi\n");
    for p in &a.profiles {
        for (tau, v) in p.taus.iter().zip(&p.values) {
            let _ = writeln!(
                s,
                "{},{},{},{},{}",
                csv_field(&p.method),
                csv_num(*tau),
                csv_num(v.point),
                csv_num(v.lo),
                csv_num(v.hi)
            );
        }
    }
    s
}

/// One row per run.json entry of every run: the build that started it (`start`), then each
/// resume (`resume 1`, …).
fn provenance_csv(a: &Analysis) -> String {
    let mut s = String::from("task,method,seed,entry,commit,dirty\n");
    for c in &a.cells {
        for (run, builds) in c.runs.iter().zip(&c.builds) {
            for (i, b) in builds.iter().enumerate() {
                let entry = if i == 0 {
                    "start".to_string()
                } else {
                    format!("resume {i}")
                };
                let _ = writeln!(
                    s,
                    "{},{},{},{entry},{},{}",
                    csv_field(&c.task),
                    csv_field(&c.method),
                    run.seed,
                    csv_field(b.commit.as_deref().unwrap_or("")),
                    b.dirty.map_or(String::new(), |d| d.to_string())
                );
            }
        }
    }
    s
}

fn atari_csv(a: &Analysis, task: &str) -> String {
    let mut s = String::from("method,mean,pm,pm_is,seeds,step,t_lo,t_hi,source\n");
    for (name, mean, pm) in PUBLISHED_SPACE_INVADERS_5M {
        let _ = writeln!(s, "{name},{mean},{pm},as published,,5000000,,,published");
    }
    if let Some(t) = a.atari.iter().find(|t| t.task == task) {
        for (method, sum, (_, hi)) in &t.rows {
            let _ = writeln!(
                s,
                "{},{},{},std,{},{hi},{},{},this report",
                csv_field(method),
                csv_num(sum.mean),
                csv_num(sum.std),
                sum.n(),
                csv_num(sum.t.lo),
                csv_num(sum.t.hi)
            );
        }
    }
    s
}

/// Quotes a CSV field when it holds a comma, a quote or a line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn color_of(a: &Analysis, method: &str) -> Rgb {
    let i = a.methods.iter().position(|m| m == method).unwrap_or(0);
    method_color(i, method)
}

/// A figure of the report before it is drawn, so that tests can check its layout.
#[derive(Clone, Debug, PartialEq)]
pub enum Chart {
    Line(LineChart),
    Intervals(IntervalChart),
}

impl Chart {
    /// Draws it.
    pub fn figure(&self) -> Figure {
        match self {
            Chart::Line(c) => c.figure(),
            Chart::Intervals(c) => c.figure(),
        }
    }
}

/// Every figure of the report by file stem.
pub fn all_figures(a: &Analysis) -> Vec<(String, Figure)> {
    all_charts(a)
        .into_iter()
        .map(|(name, chart)| (name, chart.figure()))
        .collect()
}

/// Every chart of the report by file stem.
pub fn all_charts(a: &Analysis) -> Vec<(String, Chart)> {
    let mut out = Vec::new();
    for task in &a.tasks {
        let slug = slug(task);
        out.push((format!("curves-{slug}"), Chart::Line(curves_chart(a, task))));
        out.push((
            format!("intervals-{slug}"),
            Chart::Intervals(intervals_chart(a, task)),
        ));
    }
    for kind in ScoreKind::ALL {
        if let Some(c) = aggregates_chart(a, kind) {
            out.push((format!("aggregates-{}", kind.name()), Chart::Intervals(c)));
        }
    }
    if !a.improvements.is_empty() {
        out.push(("improvement".into(), Chart::Intervals(improvement_chart(a))));
    }
    if !a.profiles.is_empty() {
        out.push(("profile".into(), Chart::Line(profile_chart(a))));
    }
    for t in &a.atari {
        out.push((
            format!("final-{}", slug(&t.task)),
            Chart::Intervals(final_chart(a, t)),
        ));
    }
    out
}

/// rliable's aggregates of one score per method; `None` when no method has that score. The
/// axes are [0, 1] when every aggregated task is a grid task (scores in [0, 1], and so their
/// IQM, median, mean and optimality gap).
pub fn aggregates_chart(a: &Analysis, kind: ScoreKind) -> Option<IntervalChart> {
    let rows: Vec<_> = a.aggregates.iter().filter(|g| g.score == kind).collect();
    if rows.is_empty() {
        return None;
    }
    let bounded = a
        .tasks
        .iter()
        .filter(|t| !a.aggregate_tasks_left_out.contains(t))
        .all(|t| scores::return_bounds(t) == Some((0.0, 1.0)));
    let panels = AGGREGATE_NAMES
        .iter()
        .enumerate()
        .map(|(k, name)| IntervalPanel {
            title: name.to_string(),
            xlabel: if k == 3 {
                "gap to 1 (lower is better)"
            } else {
                "normalised score"
            }
            .into(),
            rows: rows
                .iter()
                .map(|g| interval_row(&g.method, color_of(a, &g.method), &g.values[k], vec![]))
                .collect(),
            reference: None,
            x_range: bounded.then_some((0.0, 1.0)),
        })
        .collect();
    Some(IntervalChart {
        title: format!("Aggregate {}", kind.label()),
        subtitle: format!(
            "over tasks; 95% stratified-bootstrap intervals ({} resamples)",
            a.options.bootstrap.reps
        ),
        panels,
    })
}

/// P(method > baseline) per score, on [0, 1] with 0.5 dashed.
pub fn improvement_chart(a: &Analysis) -> IntervalChart {
    let methods: Vec<&String> = a
        .methods
        .iter()
        .filter(|m| a.improvements.iter().any(|i| &i.method == *m))
        .collect();
    let panels = ScoreKind::ALL
        .iter()
        .map(|&kind| IntervalPanel {
            title: kind.label().to_string(),
            xlabel: format!("P(method > {})", a.baseline),
            rows: methods
                .iter()
                .map(|m| {
                    let iv = a
                        .improvements
                        .iter()
                        .find(|i| &i.method == *m && i.score == kind)
                        .map_or(Interval::point_only(f64::NAN), |i| i.value);
                    interval_row(m, color_of(a, m), &iv, vec![])
                })
                .collect(),
            reference: Some(0.5),
            x_range: Some((0.0, 1.0)),
        })
        .collect();
    IntervalChart {
        title: format!("Probability of improvement over {}", a.baseline),
        subtitle: "Mann–Whitney form averaged over tasks; 95% stratified-bootstrap intervals"
            .into(),
        panels,
    }
}

/// The performance profile of the normalised asymptote, fractions on [0, 1].
pub fn profile_chart(a: &Analysis) -> LineChart {
    LineChart {
        title: "Performance profile".into(),
        subtitle: "score distribution of the normalised asymptote; 95% bootstrap bands".into(),
        xlabel: "normalised score τ".into(),
        ylabel: "fraction of runs with score > τ".into(),
        series: a
            .profiles
            .iter()
            .map(|p| Series {
                label: p.method.clone(),
                color: color_of(a, &p.method),
                x: p.taus.clone(),
                y: p.values.iter().map(|v| v.point).collect(),
                lo: p.values.iter().map(|v| v.lo).collect(),
                hi: p.values.iter().map(|v| v.hi).collect(),
            })
            .collect(),
        hline: None,
        y_range: Some((0.0, 1.0)),
        x_range: p_range(a),
        x_steps: false,
    }
}

/// Space Invaders' final scores beside the published comparators of Table 5.1.
pub fn final_chart(a: &Analysis, t: &AtariTable) -> IntervalChart {
    let mut rows: Vec<IntervalRow> = PUBLISHED_SPACE_INVADERS_5M
        .iter()
        .map(|(name, mean, pm)| IntervalRow {
            label: format!("{name} (published)"),
            color: Rgb(175, 175, 175),
            point: *mean,
            lo: mean - pm,
            hi: mean + pm,
            seeds: vec![],
        })
        .collect();
    for (method, sum, _) in &t.rows {
        rows.push(interval_row(
            method,
            color_of(a, method),
            &sum.t,
            sum.values.clone(),
        ));
    }
    IntervalChart {
        title: format!("{}: final score", t.task),
        subtitle: "ours: mean, 95% t-interval and seeds; published: mean ± as printed in Table 5.1"
            .into(),
        panels: vec![IntervalPanel {
            title: "final evaluation return".into(),
            xlabel: "evaluation return".into(),
            rows,
            reference: None,
            x_range: None,
        }],
    }
}

fn p_range(a: &Analysis) -> Option<(f64, f64)> {
    let p = a.profiles.first()?;
    Some((*p.taus.first()?, *p.taus.last()?))
}

fn interval_row(label: &str, color: Rgb, iv: &Interval, seeds: Vec<f64>) -> IntervalRow {
    IntervalRow {
        label: label.to_string(),
        color,
        point: iv.point,
        lo: iv.lo,
        hi: iv.hi,
        seeds,
    }
}

/// Learning curves of one task: each method's mean over seeds with its 95% t band.
pub fn curves_figure(a: &Analysis, task: &str) -> Figure {
    curves_chart(a, task).figure()
}

/// The chart of [`curves_figure`]: grid tasks on a y axis of [0, 1].
pub fn curves_chart(a: &Analysis, task: &str) -> LineChart {
    let cells: Vec<&Cell> = a.methods.iter().filter_map(|m| a.cell(task, m)).collect();
    let seeds: Vec<usize> = cells.iter().map(|c| c.runs.len()).collect();
    let seeds_text = match (seeds.iter().min(), seeds.iter().max()) {
        (Some(a), Some(b)) if a == b => format!("{a} seeds"),
        (Some(a), Some(b)) => format!("{a}–{b} seeds"),
        _ => String::new(),
    };
    let grid = scores::is_grid(task);
    LineChart {
        title: task.to_string(),
        subtitle: format!("mean over {seeds_text}, shaded: 95% t-interval"),
        xlabel: "environment steps".into(),
        ylabel: "evaluation return".into(),
        series: cells
            .iter()
            .map(|c| Series {
                label: c.method.clone(),
                color: color_of(a, &c.method),
                x: c.band.steps.iter().map(|&s| s as f64).collect(),
                y: c.band.mean.clone(),
                lo: c
                    .band
                    .lo
                    .iter()
                    .map(|&v| if grid && v.is_finite() { v.max(0.0) } else { v })
                    .collect(),
                hi: c
                    .band
                    .hi
                    .iter()
                    .map(|&v| if grid && v.is_finite() { v.min(1.0) } else { v })
                    .collect(),
            })
            .collect(),
        hline: a
            .options
            .thresholds
            .for_task(task)
            .map(|t| (t, format!("threshold {t}"))),
        y_range: grid.then_some((0.0, 1.0)),
        x_range: None,
        x_steps: true,
    }
}

/// Interval plot of one task (thesis Figs. 5.3b, A.2): per method the zero-shot return, the
/// early return, the asymptote and the normalised AUC, each as mean (dark line), 95%
/// t-interval (bar) and the seeds (grey ticks).
pub fn intervals_figure(a: &Analysis, task: &str) -> Figure {
    intervals_chart(a, task).figure()
}

/// The chart of [`intervals_figure`]. Scores of a bounded task (grid returns and AUC in
/// [0, 1]) get that range as their axis, whatever the width of a few seeds' t-intervals (which
/// the analysis clips to it); other tasks' axes cover their values.
pub fn intervals_chart(a: &Analysis, task: &str) -> IntervalChart {
    let cells = a.task_cells(task);
    let bounds = scores::return_bounds(task);
    let panel =
        |title: &str, xlabel: &str, get: &dyn Fn(&Cell) -> Option<&Summary>| IntervalPanel {
            title: title.to_string(),
            xlabel: xlabel.to_string(),
            rows: cells
                .iter()
                .map(|c| {
                    let color = color_of(a, &c.method);
                    match get(c) {
                        Some(s) => interval_row(&c.method, color, &s.t, s.values.clone()),
                        None => {
                            interval_row(&c.method, color, &Interval::point_only(f64::NAN), vec![])
                        }
                    }
                })
                .collect(),
            reference: None,
            x_range: bounds,
        };
    let mut panels = Vec::new();
    if cells.iter().any(|c| c.start.is_some()) {
        panels.push(panel("zero-shot return", "return at step 0", &|c| {
            c.start.as_ref()
        }));
    }
    if cells.iter().any(|c| c.early.is_some()) {
        panels.push(panel(
            "early return",
            "mean return, steps ≤ budget/4",
            &|c| c.early.as_ref(),
        ));
    }
    panels.push(panel("asymptotic performance", "evaluation return", &|c| {
        Some(&c.asymptote)
    }));
    if cells.iter().any(|c| c.auc.is_some()) {
        panels.push(panel("area under the curve", "normalised AUC", &|c| {
            c.auc.as_ref()
        }));
    }
    IntervalChart {
        title: task.to_string(),
        subtitle: format!(
            "mean (dark line), 95% t-interval over seeds (bar{}), seeds (grey)",
            if bounds.is_some() {
                ", clipped to the score's range"
            } else {
                ""
            }
        ),
        panels,
    }
}

/// Writes the report's files under `out` (creating folders).
pub fn write(out: &Path, files: &[ReportFile]) -> Result<(), crate::EvalError> {
    for f in files {
        let path = out.join(&f.name);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(crate::error::write_err(dir))?;
        }
        std::fs::write(&path, &f.bytes).map_err(crate::error::write_err(&path))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sign_is_never_lost() {
        // Issue 29: claim 6's asymptote interval printed [0.000, 0.004] with its lower bound at
        // −0.0005, so the interval seemed to exclude 0.
        assert_eq!(fixed(-0.00047, 3), "-0.0005");
        assert_eq!(fixed(0.0004, 3), "0.0004");
        assert_eq!(fixed(-0.0012, 3), "-0.001");
        assert_eq!(fixed(4e-7, 6), "0.0000004");
        assert_eq!(fixed(-4.4e-7, 6), "-0.0000004");
        assert_eq!(fixed(1.5, 3), "1.500");
        // Zero has no sign, also when computed as −0.0.
        assert_eq!(fixed(0.0, 3), "0.000");
        assert_eq!(fixed(-0.0, 6), "0.000000");
        // Past 6 more decimals, scientific notation.
        assert_eq!(fixed(-3e-15, 3), "-3e-15");
        let iv = Interval {
            point: 0.002,
            lo: -0.00047,
            hi: 0.004,
        };
        assert_eq!(with_interval(&iv), "0.002 [-0.0005, 0.004]");
        assert_eq!(
            with_interval(&Interval {
                point: -0.002,
                lo: -0.004,
                hi: 0.0003
            }),
            "-0.002 [-0.004, 0.0003]"
        );
        assert_eq!(csv_num(-4.4e-7), "-0.0000004");
        assert_eq!(csv_num(0.25), "0.250000");
        assert_eq!(csv_num(f64::NAN), "");
        assert_eq!(num(-0.0), "0.000");
        assert_eq!(num(-250.04), "-250.0");
    }
}

//! The report of `maps report`: Markdown and CSV tables and PNG + SVG figures made from an
//! [`Analysis`], returned as named files so that the caller decides where they go (and tests
//! can compare them). docs/report.md describes every table and figure.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::aggregate::AGGREGATE_NAMES;
use crate::analysis::{Analysis, Cell, ScoreKind, Summary};
use crate::plot::charts::{IntervalChart, IntervalPanel, IntervalRow, LineChart, Series};
use crate::plot::{method_color, Figure, Rgb};
use crate::scores::{self, PUBLISHED_SPACE_INVADERS_5M};
use crate::stats::Interval;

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
        text_file("curves.csv", curves_csv(analysis)),
        text_file("profiles.csv", profiles_csv(analysis)),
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

/// A number for Markdown with `decimals` decimals; `—` for NaN.
fn num_with(x: f64, decimals: usize) -> String {
    if x.is_finite() {
        format!("{x:.decimals$}")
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

/// A number for CSV: 6 decimals, empty for NaN.
fn csv_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.6}")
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
    for task in &a.tasks {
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
        let _ = writeln!(
            s,
            "| method | seeds | final step | return at step 0 | jump-start | asymptote | normalised AUC | time to threshold |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        for method in &a.methods {
            let Some(c) = a.cell(task, method) else {
                continue;
            };
            let jump = if *method == a.baseline {
                "baseline".to_string()
            } else {
                c.jump_start
                    .as_ref()
                    .map_or("—".into(), |j| with_interval(&j.t))
            };
            let _ = writeln!(
                s,
                "| {method} | {} | {} | {} | {jump} | {} | {} | {} |",
                c.runs.len(),
                steps_text(c),
                c.start.as_ref().map_or("—".into(), |x| with_interval(&x.t)),
                with_interval(&c.asymptote.t),
                c.auc.as_ref().map_or("—".into(), |x| with_interval(&x.t)),
                threshold_text(c)
            );
        }
        let _ = writeln!(
            s,
            "\nMean [95% Student-t interval] over seeds; jump-start with Welch's interval. Bootstrap intervals: transfer.csv.\n"
        );
        if figures {
            let slug = slug(task);
            let _ = writeln!(
                s,
                "![learning curves: {task}](figures/curves-{slug}.png)\n\n![intervals: {task}](figures/intervals-{slug}.png)\n"
            );
        }
    }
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
    if !a.improvements.is_empty() {
        let _ = writeln!(s, "## Probability of improvement over `{}`\n", a.baseline);
        let _ = writeln!(
            s,
            "P(X > {}) as rliable's Mann–Whitney form, averaged over the tasks both were run on. [95% stratified-bootstrap interval]\n",
            a.baseline
        );
        let _ = writeln!(s, "| method | tasks | asymptote | AUC |");
        let _ = writeln!(s, "|---|---|---|---|");
        for method in &a.methods {
            let get = |k: ScoreKind| {
                a.improvements
                    .iter()
                    .find(|i| &i.method == method && i.score == k)
            };
            let (Some(x), y) = (get(ScoreKind::Asymptote), get(ScoreKind::Auc)) else {
                continue;
            };
            let _ = writeln!(
                s,
                "| {method} | {} | {} | {} |",
                x.tasks,
                with_interval(&x.value),
                y.map_or("—".into(), |y| with_interval(&y.value))
            );
        }
        let _ = writeln!(s);
        if figures {
            let _ = writeln!(
                s,
                "![probability of improvement](figures/improvement.png)\n"
            );
        }
    }
    if figures && !a.profiles.is_empty() {
        let _ = writeln!(s, "## Performance profile\n");
        let _ = writeln!(
            s,
            "Fraction of runs (all tasks) whose normalised asymptotic score exceeds τ, with 95% stratified-bootstrap bands.\n"
        );
        let _ = writeln!(s, "![performance profile](figures/profile.png)\n");
    }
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
    if !ctx.notes.is_empty() {
        let _ = writeln!(s, "## Notes\n");
        for n in &ctx.notes {
            let _ = writeln!(s, "- {n}");
        }
        let _ = writeln!(s);
    }
    s
}

fn summary_row(s: &mut String, task: &str, c: &Cell, metric: &str, sum: &Summary) {
    let (lo, hi) = c.final_steps();
    let _ = writeln!(
        s,
        "{},{},{metric},{},{lo},{hi},{},{},{},{},{},{}",
        csv_field(task),
        csv_field(&c.method),
        sum.n(),
        csv_num(sum.mean),
        csv_num(sum.std),
        csv_num(sum.t.lo),
        csv_num(sum.t.hi),
        csv_num(sum.boot.lo),
        csv_num(sum.boot.hi)
    );
}

fn transfer_csv(a: &Analysis) -> String {
    let mut s = String::from("task,method,metric,seeds,final_step_min,final_step_max,mean,std,t_lo,t_hi,boot_lo,boot_hi\n");
    for c in &a.cells {
        if let Some(x) = &c.start {
            summary_row(&mut s, &c.task, c, "start", x);
        }
        if let (Some(j), Some(start)) = (&c.jump_start, &c.start) {
            let (lo, hi) = c.final_steps();
            let _ = writeln!(
                s,
                "{},{},jump_start,{},{lo},{hi},{},,{},{},{},{}",
                csv_field(&c.task),
                csv_field(&c.method),
                start.n(),
                csv_num(j.t.point),
                csv_num(j.t.lo),
                csv_num(j.t.hi),
                csv_num(j.boot.lo),
                csv_num(j.boot.hi)
            );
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

/// Every figure of the report by file stem.
pub fn all_figures(a: &Analysis) -> Vec<(String, Figure)> {
    let mut out = Vec::new();
    for task in &a.tasks {
        let slug = slug(task);
        out.push((format!("curves-{slug}"), curves_figure(a, task)));
        out.push((format!("intervals-{slug}"), intervals_figure(a, task)));
    }
    for kind in ScoreKind::ALL {
        let rows: Vec<_> = a.aggregates.iter().filter(|g| g.score == kind).collect();
        if rows.is_empty() {
            continue;
        }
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
                x_range: None,
            })
            .collect();
        out.push((
            format!("aggregates-{}", kind.name()),
            IntervalChart {
                title: format!("Aggregate {}", kind.label()),
                subtitle: format!(
                    "over tasks; 95% stratified-bootstrap intervals ({} resamples)",
                    a.options.bootstrap.reps
                ),
                panels,
            }
            .figure(),
        ));
    }
    if !a.improvements.is_empty() {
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
        out.push((
            "improvement".into(),
            IntervalChart {
                title: format!("Probability of improvement over {}", a.baseline),
                subtitle:
                    "Mann–Whitney form averaged over tasks; 95% stratified-bootstrap intervals"
                        .into(),
                panels,
            }
            .figure(),
        ));
    }
    if !a.profiles.is_empty() {
        out.push((
            "profile".into(),
            LineChart {
                title: "Performance profile".into(),
                subtitle: "score distribution of the normalised asymptote; 95% bootstrap bands"
                    .into(),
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
            .figure(),
        ));
    }
    for t in &a.atari {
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
        out.push((
            format!("final-{}", slug(&t.task)),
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
            .figure(),
        ));
    }
    out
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
    .figure()
}

/// Interval plot of one task (thesis Figs. 5.3b, A.2): per method the return at step 0, the
/// asymptote and the normalised AUC, each as mean (dark line), 95% t-interval (bar) and the
/// seeds (grey ticks).
pub fn intervals_figure(a: &Analysis, task: &str) -> Figure {
    let cells: Vec<&Cell> = a.methods.iter().filter_map(|m| a.cell(task, m)).collect();
    let panel =
        |title: &str, xlabel: &str, get: &dyn Fn(&Cell) -> Option<&Summary>| IntervalPanel {
            title: title.to_string(),
            xlabel: xlabel.to_string(),
            rows: cells
                .iter()
                .map(|c| match get(c) {
                    Some(s) => {
                        interval_row(&c.method, color_of(a, &c.method), &s.t, s.values.clone())
                    }
                    None => interval_row(
                        &c.method,
                        color_of(a, &c.method),
                        &Interval::point_only(f64::NAN),
                        vec![],
                    ),
                })
                .collect(),
            reference: None,
            x_range: None,
        };
    let mut panels = Vec::new();
    if cells.iter().any(|c| c.start.is_some()) {
        panels.push(panel("return at step 0", "evaluation return", &|c| {
            c.start.as_ref()
        }));
    }
    panels.push(panel("asymptotic performance", "evaluation return", &|c| {
        Some(&c.asymptote)
    }));
    if cells.iter().any(|c| c.auc.is_some()) {
        let mut p = panel("area under the curve", "normalised AUC", &|c| {
            c.auc.as_ref()
        });
        if scores::is_grid(task) {
            p.x_range = Some((0.0, 1.0));
        }
        panels.push(p);
    }
    IntervalChart {
        title: task.to_string(),
        subtitle: "mean (dark line), 95% t-interval over seeds (bar), seeds (grey)".into(),
        panels,
    }
    .figure()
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

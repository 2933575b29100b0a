//! The report's numbers on runs made in memory, checked against values computed by hand:
//! early return and the early jump-start (issue 16), pairwise P(A > B), t-intervals clipped
//! to a bounded score's range, the warnings (fewer than 5 runs, settings that differ, early
//! windows without a budget or not complete), and figures whose marks stay in their panels.

mod common;

use common::mem_run;
use maps_eval::bootstrap::BootstrapConfig;
use maps_eval::pairwise;
use maps_eval::plot::{IntervalChart, Mark, Rect};
use maps_eval::report::{self, Chart, Context};
use maps_eval::transfer::ScoreKind;
use maps_eval::{Analysis, AnalysisOptions, Groups, Run};

fn analyse(runs: Vec<Run>) -> Analysis {
    let options = AnalysisOptions {
        bootstrap: BootstrapConfig {
            reps: 500,
            ..BootstrapConfig::default()
        },
        ..AnalysisOptions::default()
    };
    Analysis::new(&Groups::new(runs), options).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

/// `scipy.stats.t.ppf(0.975, 1)` and `(0.975, 2)`.
const T1: f64 = 12.706204736174694;
const T2: f64 = 4.302652729749462;

/// scratch and `wm` on MicroGrid, two seeds each, budget 40k: the early window is steps
/// ≤ 10k, the evaluations at 0, 5k and 10k.
fn two_seeds(task: &str) -> Vec<Run> {
    let run = |method: &str, seed: u64, evals: &[(u64, f64)]| {
        mem_run(task, method, seed, Some(40_000), evals)
    };
    vec![
        // early (0 + 0.1 + 0.2)/3 = 0.1
        run(
            "scratch",
            0,
            &[
                (0, 0.0),
                (5000, 0.1),
                (10_000, 0.2),
                (20_000, 0.5),
                (40_000, 0.9),
            ],
        ),
        // early (0 + 0.3 + 0.6)/3 = 0.3
        run(
            "scratch",
            1,
            &[
                (0, 0.0),
                (5000, 0.3),
                (10_000, 0.6),
                (20_000, 0.8),
                (40_000, 0.0),
            ],
        ),
        // early 0.5
        run(
            "wm",
            0,
            &[
                (0, 0.3),
                (5000, 0.5),
                (10_000, 0.7),
                (20_000, 0.9),
                (40_000, 1.0),
            ],
        ),
        // early 0.7
        run(
            "wm",
            1,
            &[
                (0, 0.5),
                (5000, 0.7),
                (10_000, 0.9),
                (20_000, 1.0),
                (40_000, 0.95),
            ],
        ),
    ]
}

#[test]
fn early_return_and_early_jump_start_by_hand() {
    let a = analyse(two_seeds("microgrid"));
    let scratch = a.cell("microgrid", "scratch").unwrap();
    let wm = a.cell("microgrid", "wm").unwrap();
    let early = |c: &maps_eval::analysis::Cell| c.early.as_ref().unwrap().values.clone();
    assert!(close(early(scratch)[0], 0.1) && close(early(scratch)[1], 0.3));
    assert!(close(early(wm)[0], 0.5) && close(early(wm)[1], 0.7));
    // wm's early return: 0.6 ± t(0.975, 1)·0.1 = [−0.67, 1.87], clipped to [0, 1].
    let e = wm.early.as_ref().unwrap();
    assert!(close(e.mean, 0.6) && close(e.std, 0.02f64.sqrt()));
    assert_eq!((e.t.lo, e.t.hi, e.t_clipped), (0.0, 1.0, true));
    // Early jump-start: 0.6 − 0.2 = 0.4; Welch: se² = 0.01 + 0.01, df 2; the upper end
    // 0.4 + t(0.975, 2)·√0.02 = 1.0085 is clipped to 1.
    let j = wm.early_jump_start.as_ref().unwrap();
    assert!(close(j.t.point, 0.4), "{j:?}");
    assert!(close(j.t.lo, 0.4 - T2 * 0.02f64.sqrt()), "{j:?}");
    assert_eq!((j.t.hi, j.t_clipped), (1.0, true));
    // Bootstrap: resampled means of {0.5, 0.7} minus those of {0.1, 0.3} lie in [0.2, 0.6],
    // each end with probability 1/16 > 2.5%.
    assert!(
        (j.boot.lo - 0.2).abs() < 1e-9 && (j.boot.hi - 0.6).abs() < 1e-9,
        "{j:?}"
    );
    // The zero-shot return keeps its jump-start: 0.4 − 0 with Welch df 1.
    let z = wm.jump_start.as_ref().unwrap();
    assert!(
        close(z.t.point, 0.4) && close(z.t.lo, 0.4 - T1 * 0.1),
        "{z:?}"
    );
    assert_eq!(z.t.hi, 1.0);
    assert!(scratch.jump_start.is_none() && scratch.early_jump_start.is_none());
    // The third score of the aggregates: normalised early return.
    let agg = a
        .aggregates
        .iter()
        .find(|g| g.method == "wm" && g.score == ScoreKind::Early)
        .unwrap();
    assert!(close(agg.values[2].point, 0.6), "{agg:?}");
    let imp = a
        .improvements
        .iter()
        .find(|i| i.method == "wm" && i.score == ScoreKind::Early)
        .unwrap();
    assert_eq!(imp.value.point, 1.0);
    assert!(a.warnings.contains(&"microgrid: fewer than 5 runs in scratch (2), wm (2): their bootstrap intervals and probabilities of improvement are degenerate (n runs have only C(2n−1, n) distinct resamples: 3 for 2, 35 for 4)".to_string()), "{:?}", a.warnings);
}

#[test]
fn tables_clip_bounded_t_intervals_and_say_so() {
    let a = analyse(two_seeds("microgrid"));
    let files = report::render(&a, &Context::default(), false);
    let text = |name: &str| {
        String::from_utf8(files.iter().find(|f| f.name == name).unwrap().bytes.clone()).unwrap()
    };
    let md = text("report.md");
    // t(0.975, 1)·s/√2 with s = |x1 − x2|/√2 is 12.706·|x1 − x2|/2. wm: zero-shot 0.4 ± 1.27
    // → [0, 1], its jump-start [−0.871, 1]; early 0.6 ± 1.27 → [0, 1], early jump-start
    // [−0.208, 1]; asymptote 0.975 ± 0.318 → [0.657, 1]; AUC (0.8 + 0.9)/2 ± 0.635 → [0.215, 1].
    assert!(
        md.contains("| wm | 2 | 40000 | 0.400 [0.000, 1.000] | 0.400 [-0.871, 1.000] | 0.600 [0.000, 1.000] | 0.400 [-0.208, 1.000] | 0.975 [0.657, 1.000] | 0.850 [0.215, 1.000] |"),
        "{md}"
    );
    // scratch: zero-shot [0, 0]; early 0.2 ± 1.27 and asymptote 0.45 ± 5.7 clipped; AUC
    // (0.4625 + 0.45)/2 ± 0.079 not. Clipped: scratch's 2, wm's 4 and its 2 jump-starts.
    assert!(md.contains("| scratch | 2 | 40000 | 0.000 [0.000, 0.000] | baseline | 0.200 [0.000, 1.000] | baseline | 0.450 [0.000, 1.000] | 0.456 [0.377, 0.536] |"), "{md}");
    assert!(
        md.contains("These scores lie in [0, 1], so their t-intervals are clipped to [0, 1] and the jump-starts' to [−1, 1]; intervals clipped in this table: 8."),
        "{md}"
    );
    let csv = text("transfer.csv");
    assert!(
        csv.lines().any(|l| l
            .starts_with("microgrid,wm,early,2,40000,40000,0.600000,0.141421,0.000000,1.000000,")
            && l.ends_with(",true")),
        "{csv}"
    );
    assert!(
        csv.lines().any(|l| l.starts_with(
            "microgrid,wm,early_jump_start,2,40000,40000,0.400000,,-0.208487,1.000000,"
        ) && l.ends_with(",true")),
        "{csv}"
    );
    // Settings per method, and the early window they give.
    assert!(
        md.contains("| wm | 2 | 5000 | 40000 | — | 10 | steps ≤ 10000 |"),
        "{md}"
    );
    // The warning is in report.md too.
    assert!(
        md.contains("## Warnings\n\n- microgrid: fewer than 5 runs in scratch (2), wm (2)"),
        "{md}"
    );
}

/// Whether a mark's geometry (bar corners, segment ends) lies inside `r`.
fn inside(m: &Mark, r: &Rect) -> bool {
    let eps = 1e-9;
    let within = |x: f64, y: f64| {
        x >= r.x - eps && x <= r.x + r.w + eps && y >= r.y - eps && y <= r.y + r.h + eps
    };
    match *m {
        Mark::Bar(b) => within(b.x, b.y) && within(b.x + b.w, b.y + b.h),
        Mark::Line { x, y0, y1, .. } => within(x, y0) && within(x, y1),
    }
}

fn interval_charts(a: &Analysis) -> Vec<(String, IntervalChart)> {
    report::all_charts(a)
        .into_iter()
        .filter_map(|(n, c)| match c {
            Chart::Intervals(c) => Some((n, c)),
            Chart::Line(_) => None,
        })
        .collect()
}

#[test]
fn every_mark_of_every_interval_figure_stays_in_its_panel() {
    // Two seeds: t-intervals of ±1.27 on [0, 1] scores; with Space Invaders as well.
    let mut runs = two_seeds("microgrid");
    runs.extend(
        two_seeds("gym:ALE/SpaceInvaders-v5")
            .into_iter()
            .map(|mut r| {
                for m in &mut r.metrics {
                    *m.values.get_mut("eval/return_mean").unwrap() *= 1000.0;
                }
                r
            }),
    );
    let grid_only = analyse(two_seeds("microgrid"));
    for a in [&grid_only, &analyse(runs)] {
        let charts = interval_charts(a);
        assert!(
            charts.len() >= 5,
            "{:?}",
            charts.iter().map(|c| &c.0).collect::<Vec<_>>()
        );
        for (name, chart) in &charts {
            let layout = chart.layout();
            for (k, p) in layout.panels.iter().enumerate() {
                assert!(!p.marks.is_empty(), "{name} panel {k} is empty");
                for (m, _) in &p.marks {
                    assert!(
                        inside(m, &p.rect),
                        "{name} panel {k}: {m:?} outside {:?}",
                        p.rect
                    );
                }
            }
            for w in layout.panels.windows(2) {
                assert!(
                    w[0].rect.x + w[0].rect.w < w[1].rect.x,
                    "{name}: panels overlap"
                );
            }
        }
    }
    // Bounded scores get their bounded axis: every panel of MicroGrid's interval figure, the
    // aggregates of grid tasks only, P(improvement); the curves' y axis.
    let axes = |a: &Analysis, name: &str| -> Vec<(f64, f64)> {
        let (_, c) = interval_charts(a)
            .into_iter()
            .find(|(n, _)| n == name)
            .unwrap();
        c.layout()
            .panels
            .iter()
            .map(|p| (p.axis.lo, p.axis.hi))
            .collect()
    };
    assert_eq!(axes(&grid_only, "intervals-microgrid"), vec![(0.0, 1.0); 4]);
    assert_eq!(axes(&grid_only, "aggregates-early"), vec![(0.0, 1.0); 4]);
    assert_eq!(axes(&grid_only, "improvement"), vec![(0.0, 1.0); 3]);
    let c = report::intervals_chart(&grid_only, "microgrid");
    let titles: Vec<&str> = c.panels.iter().map(|p| p.title.as_str()).collect();
    assert_eq!(
        titles,
        [
            "zero-shot return",
            "early return",
            "asymptotic performance",
            "area under the curve"
        ]
    );
    assert_eq!(
        report::curves_chart(&grid_only, "microgrid").y_range,
        Some((0.0, 1.0))
    );
    // Space Invaders' returns are not bounded: its axes cover its values (up to 1000).
    let mixed = analyse({
        let mut r = two_seeds("gym:ALE/SpaceInvaders-v5");
        for run in &mut r {
            for m in &mut run.metrics {
                *m.values.get_mut("eval/return_mean").unwrap() *= 1000.0;
            }
        }
        r
    });
    let atari = axes(&mixed, "intervals-gym-ALE-SpaceInvaders-v5");
    assert!(atari[2].1 >= 1000.0 && atari[2].0 < 0.0, "{atari:?}");
}

#[test]
fn early_window_without_a_budget_or_not_complete() {
    let evals = [
        (0, 0.0),
        (5000, 0.1),
        (10_000, 0.2),
        (20_000, 0.5),
        (40_000, 0.9),
    ];
    let mut still_going = mem_run("microgrid", "scratch", 1, Some(200_000), &evals[..4]);
    still_going.eval_every = Some(5000);
    let a = analyse(vec![
        mem_run("microgrid", "scratch", 0, None, &evals),
        still_going,
    ]);
    let c = a.cell("microgrid", "scratch").unwrap();
    // Seed 0: a quarter of its last evaluation (40k): steps ≤ 10k. Seed 1: evaluated to 20k of
    // a window that ends at 50k: none yet.
    let early = c.early.as_ref().unwrap();
    assert_eq!(early.n(), 1);
    assert!(close(early.values[0], 0.1));
    assert!(a.warnings.contains(&"microgrid/scratch: seed(s) 0 have no `train.steps` in config.toml: their early window is the first quarter of their last evaluation step".to_string()), "{:?}", a.warnings);
    assert!(a.warnings.contains(&"microgrid/scratch: no early return yet for seed 1 (evaluated to step 20000, window steps ≤ 50000): the early window is not complete".to_string()), "{:?}", a.warnings);
}

#[test]
fn warnings_for_few_runs_and_for_settings_that_differ() {
    let curve = [(0, 0.0), (5000, 0.5), (10_000, 0.9)];
    let mut runs: Vec<Run> = (0..5)
        .flat_map(|seed| {
            ["scratch", "maps"].map(|m| mem_run("microgrid", m, seed, Some(10_000), &curve))
        })
        .collect();
    // Five runs each: no warning.
    assert!(analyse(runs.clone()).warnings.is_empty());
    // One scratch run with another prefill, and a method of four runs.
    runs[0].prefill = Some(20_000);
    runs.pop();
    let w = analyse(runs).warnings;
    assert_eq!(
        w,
        vec![
            "microgrid: the methods trained with different `train.prefill` (scratch 5000, 20000; maps 5000): its figures compare arms that trained differently".to_string(),
            "microgrid: fewer than 5 runs in maps (4): their bootstrap intervals and probabilities of improvement are degenerate (n runs have only C(2n−1, n) distinct resamples: 3 for 2, 35 for 4)".to_string(),
        ]
    );
}

#[test]
fn pairwise_by_hand() {
    // Two evaluations (0, v0) and (40k, v1), budget 40k: early = v0, asymptote = v1,
    // AUC = (v0 + v1)/2.
    let run = |m: &str, seed: u64, v0: f64, v1: f64| {
        mem_run("microgrid", m, seed, Some(40_000), &[(0, v0), (40_000, v1)])
    };
    let a = analyse(vec![
        run("scratch", 0, 0.0, 0.2),
        run("scratch", 1, 0.1, 0.6),
        run("scratch", 2, 0.0, 0.9),
        run("x", 0, 0.1, 0.6),
        run("x", 1, 0.3, 0.8),
        run("y", 0, 0.2, 0.8),
    ]);
    let got: Vec<(&str, &str, &str, usize, usize, f64)> = a
        .pairwise
        .iter()
        .map(|p| {
            (
                p.a.as_str(),
                p.b.as_str(),
                p.score.name(),
                p.n_a,
                p.n_b,
                p.value.point,
            )
        })
        .collect();
    // scratch vs x: AUC [0.1, 0.35, 0.45] vs [0.35, 0.55]: (½ + 1)/6; early [0, 0.1, 0] vs
    // [0.1, 0.3]: ½/6; asymptote [0.2, 0.6, 0.9] vs [0.6, 0.8]: (½ + 2)/6. scratch vs y (AUC
    // 0.5, early 0.2, asymptote 0.8): 0, 0, 1/3. x vs y: ½, ½, (0 + ½)/2.
    let want = vec![
        ("scratch", "x", "auc", 3, 2, 1.5 / 6.0),
        ("scratch", "x", "early", 3, 2, 0.5 / 6.0),
        ("scratch", "x", "asymptote", 3, 2, 2.5 / 6.0),
        ("scratch", "y", "auc", 3, 1, 0.0),
        ("scratch", "y", "early", 3, 1, 0.0),
        ("scratch", "y", "asymptote", 3, 1, 1.0 / 3.0),
        ("x", "y", "auc", 2, 1, 0.5),
        ("x", "y", "early", 2, 1, 0.5),
        ("x", "y", "asymptote", 2, 1, 0.25),
    ];
    assert_eq!(got.len(), want.len(), "{got:?}");
    for (g, w) in got.iter().zip(&want) {
        assert!(
            g.0 == w.0 && g.1 == w.1 && g.2 == w.2 && g.3 == w.3 && g.4 == w.4 && close(g.5, w.5),
            "{g:?} vs {w:?}"
        );
    }
    for p in &a.pairwise {
        assert!(
            0.0 <= p.value.lo
                && p.value.lo <= p.value.point
                && p.value.point <= p.value.hi
                && p.value.hi <= 1.0,
            "{p:?}"
        );
    }
    // The other direction, read off the row: P(x > scratch) on the early return.
    let row = &a.pairwise[1];
    let back = pairwise::compare(&[0.1, 0.3], &[0.0, 0.1, 0.0], &a.options.bootstrap, "x");
    assert!(close(row.reversed().point, 11.0 / 12.0) && close(back.point, 11.0 / 12.0));
    let files = report::render(&a, &Context::default(), false);
    let csv = String::from_utf8(
        files
            .iter()
            .find(|f| f.name == "pairwise.csv")
            .unwrap()
            .bytes
            .clone(),
    )
    .unwrap();
    assert!(
        csv.starts_with("task,metric,a,b,n_a,n_b,p,lo,hi,diff,diff_lo,diff_hi\nmicrogrid,auc,scratch,x,3,2,0.250000,"),
        "{csv}"
    );
    assert!(
        csv.contains("\nmicrogrid,early,scratch,x,3,2,0.083333,"),
        "{csv}"
    );
    let md = String::from_utf8(files[0].bytes.clone()).unwrap();
    assert!(md.contains("### microgrid\n\n| A | B | runs | AUC | early return | asymptote |\n|---|---|---|---|---|---|\n| scratch | x | 3, 2 | 0.250 ["), "{md}");
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("maps-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Two arms of five runs with the same evaluations, written by the training loop
/// (`common::FakeRun`); the second arm's metrics.jsonl is `reorder`ed.
fn same_runs_reordered(name: &str, reorder: fn(&mut Vec<&str>)) -> Analysis {
    let root = temp_dir(name);
    for seed in 0..5 {
        let evals = common::learning_curve(0.0, 0.95, 40_000.0, 80_000, 2_500, seed, 7)
            .into_iter()
            .map(|(s, v)| (s, v.clamp(0.0, 1.0)))
            .collect::<Vec<_>>();
        for arm in ["a", "b"] {
            let dir = common::FakeRun {
                task: "microgrid",
                seed,
                label: Some(arm),
                kind: Some("finetune"),
                components: None,
                prefill: 5_000,
                evals: evals.clone(),
            }
            .write(&root.join(format!("{arm}/seed{seed}")));
            if arm == "b" {
                let path = dir.join("metrics.jsonl");
                let text = std::fs::read_to_string(&path).unwrap();
                let mut lines: Vec<&str> = text.lines().collect();
                reorder(&mut lines);
                std::fs::write(&path, lines.join("\n") + "\n").unwrap();
            }
        }
    }
    let found = maps_eval::discover(std::slice::from_ref(&root)).unwrap();
    let _ = std::fs::remove_dir_all(&root);
    let (a, b): (Vec<&Run>, Vec<&Run>) = found.runs.iter().partition(|r| r.label == "a");
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.evals(), y.evals(), "{}", y.dir.display());
        assert!(x.warnings.is_empty(), "{:?}", x.warnings);
        assert_eq!(y.warnings.len(), 1, "{:?}", y.warnings);
        assert!(
            y.warnings[0].contains("out of step order"),
            "{:?}",
            y.warnings
        );
    }
    analyse(found.runs)
}

/// Issue 29: an arm whose metrics.jsonl lists the same evaluations backwards (or shuffled)
/// is the same arm: the same metrics, P(A > B) = ½ exactly on every score, a difference of
/// exactly 0, and no "evaluated to step 0".
#[test]
fn issue29_the_same_evaluations_in_another_order_tie_exactly() {
    let reversed = same_runs_reordered("reversed", |l| l.reverse());
    // A fixed shuffle: every third line moved to the front, backwards.
    let shuffled = same_runs_reordered("shuffled", |l| {
        let mut front: Vec<&str> = l.iter().step_by(3).copied().collect();
        front.reverse();
        let rest = l
            .iter()
            .enumerate()
            .filter(|(i, _)| i % 3 != 0)
            .map(|(_, s)| *s);
        *l = front.into_iter().chain(rest).collect();
    });
    for a in [reversed, shuffled] {
        let (x, y) = (
            a.cell("microgrid", "a").unwrap(),
            a.cell("microgrid", "b").unwrap(),
        );
        assert_eq!(x.runs, y.runs);
        assert_eq!(x.runs[0].final_step, 80_000);
        assert!(
            a.warnings.iter().all(|w| !w.contains("evaluated to step")),
            "{:?}",
            a.warnings
        );
        let scores: Vec<&str> = a.pairwise.iter().map(|p| p.score.name()).collect();
        assert_eq!(scores, ["auc", "early", "asymptote"]);
        for p in &a.pairwise {
            assert_eq!((p.a.as_str(), p.b.as_str()), ("a", "b"));
            assert_eq!(p.value.point, 0.5, "{p:?}");
            assert_eq!(p.difference.point, 0.0, "{p:?}");
        }
    }
}

/// Issue 29: two arms whose runs evaluated the same numbers in another order within the
/// windows that make their scores (the early window's six points, the asymptote's last three)
/// have equal early returns and asymptotes, and P(A > B) counts them as ties: ½ exactly.
#[test]
fn issue29_equal_scores_from_numbers_in_another_order_tie() {
    let head = [0.0, 0.1, 0.2, 0.3, 0.4, 0.7];
    let tail = [0.1, 0.2, 0.3];
    let evals = |seed: u64, reversed: bool| -> Vec<(u64, f64)> {
        let (mut h, mut t) = (head, tail);
        if reversed {
            h.reverse();
            t.reverse();
        }
        let middle = [0.5 + seed as f64 / 100.0; 12];
        h.iter()
            .chain(&middle)
            .chain(&t)
            .enumerate()
            .map(|(i, &v)| (i as u64 * 1000, v))
            .collect()
    };
    // Budget 20k: the early window is steps ≤ 5000.
    let runs = (0..5)
        .flat_map(|seed| {
            [
                mem_run("microgrid", "a", seed, Some(20_000), &evals(seed, false)),
                mem_run("microgrid", "b", seed, Some(20_000), &evals(seed, true)),
            ]
        })
        .collect();
    let a = analyse(runs);
    for score in [ScoreKind::Early, ScoreKind::Asymptote] {
        let p = a.pairwise.iter().find(|p| p.score == score).unwrap();
        assert_eq!((p.a.as_str(), p.b.as_str()), ("a", "b"));
        assert_eq!(p.value.point, 0.5, "{p:?}");
        assert_eq!(p.difference.point, 0.0, "{p:?}");
    }
    let (x, y) = (
        a.cell("microgrid", "a").unwrap(),
        a.cell("microgrid", "b").unwrap(),
    );
    assert_eq!(x.asymptote.values, y.asymptote.values);
    assert_eq!(x.asymptote.values[0], (0.1 + 0.2 + 0.3) / 3.0);
}

/// Issue 29: an interval whose bound rounds to zero at the printed precision keeps its sign,
/// in report.md's tables and in the CSV files.
#[test]
fn issue29_bounds_near_zero_keep_their_sign() {
    // Every score of a run is its one value v (evaluations at 0 and at the budget). x − scratch
    // = 0.005953 with Welch df 1: half width t(0.975, 1)·0.0005 = 0.0063531, so the interval
    // is [−0.0004001, 0.0123061].
    let run = |m: &str, seed: u64, v: f64| {
        mem_run("microgrid", m, seed, Some(40_000), &[(0, v), (40_000, v)])
    };
    let a = analyse(vec![
        run("scratch", 0, 0.4995),
        run("scratch", 1, 0.5005),
        run("x", 0, 0.505953),
        run("x", 1, 0.505953),
    ]);
    let x = a.cell("microgrid", "x").unwrap();
    let j = x.early_jump_start.as_ref().unwrap();
    assert!(close(j.t.lo, 0.005953 - T1 * 0.0005), "{j:?}");
    let files = report::render(&a, &Context::default(), false);
    let text = |name: &str| {
        String::from_utf8(files.iter().find(|f| f.name == name).unwrap().bytes.clone()).unwrap()
    };
    let md = text("report.md");
    // The jump-starts in the task's table, x − scratch.
    assert!(
        md.contains("| x | 2 | 40000 | 0.506 [0.506, 0.506] | 0.006 [-0.0004, 0.012] | 0.506 [0.506, 0.506] | 0.006 [-0.0004, 0.012] |"),
        "{md}"
    );
    // The pairwise table, scratch − x: the upper bound +0.0004 is not "0.000".
    assert!(md.contains("<br>Δ -0.006 [-0.012, 0.0004] |"), "{md}");
    let csv = text("pairwise.csv");
    assert!(
        csv.contains("\nmicrogrid,asymptote,scratch,x,2,2,0.000000,0.000000,0.000000,-0.005953,-0.012306,0.000400\n"),
        "{csv}"
    );
}

/// Issue 29: one task's runs from several builds (run.json's `git_commit`, `git_dirty`) are
/// warned about, with the runs each build wrote per method; report.md lists each method's
/// builds and provenance.csv every run.json entry.
#[test]
fn issue29_runs_of_one_task_from_several_builds_are_warned() {
    use maps_eval::run::Build;
    let curve = [(0, 0.0), (5000, 0.5), (10_000, 0.9)];
    let mut runs: Vec<Run> = (0..5)
        .flat_map(|seed| {
            ["scratch", "maps"].map(|m| mem_run("microgrid", m, seed, Some(10_000), &curve))
        })
        .collect();
    runs.extend((0..5).map(|seed| mem_run("other", "scratch", seed, Some(10_000), &curve)));
    let build = |commit: Option<&str>, dirty: Option<bool>| Build {
        commit: commit.map(str::to_string),
        dirty,
    };
    // maps seed 1 started by another, dirty build; maps seed 2 resumed by it; scratch seed 4
    // has no run.json.
    let other = build(Some("8377505aaaabbbbccccddddeeeeffff000011112"), Some(true));
    runs[3].builds = vec![other.clone()];
    runs[5].builds.push(other.clone());
    runs[8].builds = vec![Build::default()];
    assert_eq!(
        (
            runs[3].method(),
            runs[3].seed,
            runs[8].method(),
            runs[8].seed
        ),
        ("maps".to_string(), 1, "scratch".to_string(), 4)
    );
    let a = analyse(runs);
    assert_eq!(
        a.warnings,
        vec!["microgrid: its runs come from 3 builds (run.json `git_commit`, `git_dirty`; a resumed run counts under each build that wrote it): unknown (scratch 1); 8377505-dirty (maps 2); e704190 (scratch 4, maps 4): its figures may compare code that changed between them".to_string()]
    );
    let files = report::render(&a, &Context::default(), false);
    let text = |name: &str| {
        String::from_utf8(files.iter().find(|f| f.name == name).unwrap().bytes.clone()).unwrap()
    };
    let md = text("report.md");
    assert!(
        md.contains("| microgrid | maps | 5 | 8377505-dirty (2), e704190 (4) |\n| other | scratch | 5 | e704190 (5) |"),
        "{md}"
    );
    let csv = text("provenance.csv");
    assert!(
        csv.contains("\nmicrogrid,maps,1,start,8377505aaaabbbbccccddddeeeeffff000011112,true\nmicrogrid,maps,2,start,e704190c0ffee0ddba11ad0be5eed5ca1ab1e000,false\nmicrogrid,maps,2,resume 1,8377505aaaabbbbccccddddeeeeffff000011112,true\n"),
        "{csv}"
    );
    assert!(csv.contains("\nmicrogrid,scratch,4,start,,\n"), "{csv}");
}

//! maps-eval against rliable 1.2.0 on the same score matrices (fixtures written by
//! `python/rliable_reference.py`; the committed one is `tests/fixtures/rliable.json`, and
//! `MAPS_RLIABLE_FIXTURE=FILE` points at one made live on a fresh seed, as scripts/test.sh does).
//!
//! - Point estimates (IQM, median, mean, optimality gap, probability of improvement, score
//!   distributions) equal rliable's within 1e-9.
//! - Replayed resamples: applying the resample indices rliable drew, the percentile intervals
//!   equal rliable's `get_interval_estimates` within 1e-9 (everything but the random numbers).
//! - Own resamples (20,000, our generator): each endpoint of our 95% interval lies between
//!   rliable's bootstrap percentiles at 0.5% and 4.5% (lower end) or 95.5% and 99.5% (upper
//!   end). That band is ±2 percentage points of quantile level; with rliable's 1,000 or more
//!   resamples its percentile levels have a standard error of at most 0.5 points, so the band
//!   is at least 4 standard errors wide on each side, and it holds on lattice-valued statistics
//!   (ties in grid scores) where a tolerance in score units would not.
//! - Pairwise comparisons (`maps_eval::pairwise::compare`, the report's per-task P(A > B)):
//!   on the one-task case with every pair of three methods, the point equals rliable's
//!   `probability_of_improvement` and the interval lies in the same band.
//! - Student-t quantiles equal scipy.stats.t.ppf within 1e-11 relative.

use std::collections::BTreeMap;
use std::path::PathBuf;

use maps_eval::aggregate::{self, ScoreMatrix};
use maps_eval::bootstrap::{self, BootstrapConfig, Resample};
use maps_eval::pairwise;
use maps_eval::stats::t_quantile;
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    seed: u64,
    reps: usize,
    poi_reps: usize,
    taus: Vec<f64>,
    levels: Vec<f64>,
    cases: BTreeMap<String, Case>,
    t_quantiles: Vec<[f64; 3]>,
}

#[derive(Deserialize)]
struct Case {
    methods: BTreeMap<String, Method>,
    improvement: Vec<Improvement>,
}

#[derive(Deserialize)]
struct Method {
    scores: Vec<Vec<f64>>,
    aggregates: Vec<f64>,
    /// Per output, the percentiles at `levels`.
    aggregates_bootstrap: Vec<Vec<f64>>,
    profile: Vec<f64>,
    profile_bootstrap: Vec<Vec<f64>>,
    replay: Replay,
}

#[derive(Deserialize)]
struct Replay {
    /// One entry per np.random.choice call: `[run][task]` run indices.
    indices: Vec<Vec<Vec<usize>>>,
    #[serde(default)]
    aggregates: Vec<[f64; 3]>,
    #[serde(default)]
    value: Option<[f64; 3]>,
}

#[derive(Deserialize)]
struct Improvement {
    x: String,
    y: String,
    value: f64,
    bootstrap: Vec<f64>,
    replay: Replay,
}

fn fixture() -> (Fixture, String) {
    let path = std::env::var_os("MAPS_RLIABLE_FIXTURE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/rliable.json")
        });
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (see python/rliable_reference.py)", path.display()));
    (
        serde_json::from_str(&text).unwrap(),
        path.display().to_string(),
    )
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

/// rliable's `(runs, tasks)` index draw as our per-task resample.
fn resample(draw: &[Vec<usize>]) -> Resample {
    let tasks = draw.first().map_or(0, Vec::len);
    (0..tasks)
        .map(|m| draw.iter().map(|row| row[m]).collect())
        .collect()
}

/// Checks one 95% interval of ours against rliable's percentiles at `levels`
/// (0.5, 2.5, 4.5, 95.5, 97.5, 99.5).
fn within_band(what: &str, lo: f64, hi: f64, q: &[f64], failures: &mut Vec<String>) {
    let eps = 1e-9;
    let width = q[4] - q[1];
    if width > 0.0 {
        let d = ((lo - q[1]).abs()).max((hi - q[4]).abs()) / width;
        MAX_DEVIATION.with(|m| {
            let mut m = m.borrow_mut();
            if d > m.0 {
                *m = (
                    d,
                    format!(
                        "{what}: ours [{lo:.4}, {hi:.4}], rliable [{:.4}, {:.4}]",
                        q[1], q[4]
                    ),
                );
            }
        });
    }
    if !(lo >= q[0] - eps && lo <= q[2] + eps && hi >= q[3] - eps && hi <= q[5] + eps) {
        failures.push(format!(
            "{what}: ours [{lo:.6}, {hi:.6}], rliable 95% [{:.6}, {:.6}], allowed lower [{:.6}, {:.6}], upper [{:.6}, {:.6}]",
            q[1], q[4], q[0], q[2], q[3], q[5]
        ));
    }
}

thread_local! {
    /// Largest |ours − rliable| of a 95% endpoint, relative to rliable's interval width.
    static MAX_DEVIATION: std::cell::RefCell<(f64, String)> = const { std::cell::RefCell::new((0.0, String::new())) };
}

#[test]
fn equals_rliable() {
    let (f, path) = fixture();
    assert_eq!(f.levels, vec![0.5, 2.5, 4.5, 95.5, 97.5, 99.5]);
    assert!(
        f.reps >= 1000 && f.poi_reps >= 1000,
        "{path}: too few resamples for the band"
    );
    let ours = BootstrapConfig {
        reps: 20_000,
        confidence: 0.95,
        seed: f.seed,
    };
    let mut failures = Vec::new();
    let mut checked = 0;
    let mut pairwise_checked = 0;
    for (case_name, case) in &f.cases {
        let mut matrices = BTreeMap::new();
        for (name, m) in &case.methods {
            let what = format!("{case_name}/{name}");
            let s = ScoreMatrix::from_rows(&m.scores);
            // Point estimates.
            for (k, (got, want)) in aggregate::aggregates(&s)
                .iter()
                .zip(&m.aggregates)
                .enumerate()
            {
                assert!(
                    close(*got, *want, 1e-9),
                    "{what} {}: {got} vs rliable {want}",
                    aggregate::AGGREGATE_NAMES[k]
                );
            }
            let profile = aggregate::score_distribution(&s, &f.taus);
            for (got, want) in profile.iter().zip(&m.profile) {
                assert!(close(*got, *want, 1e-12), "{what} profile: {got} vs {want}");
            }
            // Replayed resamples.
            let reps: Vec<Vec<f64>> = m
                .replay
                .indices
                .iter()
                .map(|d| aggregate::aggregates(&bootstrap::apply(&s, &resample(d))))
                .collect();
            let ivs = bootstrap::percentile_intervals(&aggregate::aggregates(&s), &reps, 0.95);
            for (iv, want) in ivs.iter().zip(&m.replay.aggregates) {
                assert!(
                    close(iv.point, want[0], 1e-9)
                        && close(iv.lo, want[1], 1e-9)
                        && close(iv.hi, want[2], 1e-9),
                    "{what} replay: {iv:?} vs rliable {want:?}"
                );
            }
            // Own resamples.
            let ivs = bootstrap::stratified(&s, aggregate::aggregates, &ours, &what);
            for (k, (iv, q)) in ivs.iter().zip(&m.aggregates_bootstrap).enumerate() {
                within_band(
                    &format!("{what} {}", aggregate::AGGREGATE_NAMES[k]),
                    iv.lo,
                    iv.hi,
                    q,
                    &mut failures,
                );
                checked += 1;
            }
            let taus = f.taus.clone();
            let ivs = bootstrap::stratified(
                &s,
                |x| aggregate::score_distribution(x, &taus),
                &ours,
                &format!("{what}/profile"),
            );
            for (k, (iv, q)) in ivs.iter().zip(&m.profile_bootstrap).enumerate() {
                within_band(
                    &format!("{what} profile τ={}", f.taus[k]),
                    iv.lo,
                    iv.hi,
                    q,
                    &mut failures,
                );
                checked += 1;
            }
            matrices.insert(name.clone(), s);
        }
        for imp in &case.improvement {
            let what = format!("{case_name} P({} > {})", imp.x, imp.y);
            let (x, y) = (&matrices[&imp.x], &matrices[&imp.y]);
            let point = aggregate::probability_of_improvement(x, y);
            assert!(
                close(point, imp.value, 1e-9),
                "{what}: {point} vs rliable {}",
                imp.value
            );
            // Replay: rliable draws x's indices, then y's, for every resample.
            let reps: Vec<Vec<f64>> = imp
                .replay
                .indices
                .chunks(2)
                .map(|d| {
                    vec![aggregate::probability_of_improvement(
                        &bootstrap::apply(x, &resample(&d[0])),
                        &bootstrap::apply(y, &resample(&d[1])),
                    )]
                })
                .collect();
            let iv = bootstrap::percentile_intervals(&[point], &reps, 0.95)[0];
            let want = imp.replay.value.expect("replay value");
            assert!(
                close(iv.lo, want[1], 1e-9) && close(iv.hi, want[2], 1e-9),
                "{what} replay: {iv:?} vs rliable {want:?}"
            );
            let iv = bootstrap::stratified_pair(
                x,
                y,
                |a, b| vec![aggregate::probability_of_improvement(a, b)],
                &ours,
                &what,
            )[0];
            within_band(&what, iv.lo, iv.hi, &imp.bootstrap, &mut failures);
            checked += 1;
            if x.tasks.len() == 1 {
                // The report's pairwise comparison of two methods on one task.
                let p =
                    pairwise::compare(&x.tasks[0], &y.tasks[0], &ours, &format!("{what}/pairwise"));
                assert!(
                    close(p.point, imp.value, 1e-9),
                    "{what} pairwise: {p:?} vs rliable {}",
                    imp.value
                );
                within_band(
                    &format!("{what} pairwise"),
                    p.lo,
                    p.hi,
                    &imp.bootstrap,
                    &mut failures,
                );
                pairwise_checked += 1;
            }
        }
    }
    // The one-task case: every pair of its three methods (the atari case adds one more).
    assert!(pairwise_checked >= 4, "{path}: only {pairwise_checked} one-task pairs (regenerate it with python/rliable_reference.py)");
    assert!(checked > 50, "only {checked} intervals checked");
    eprintln!(
        "{checked} bootstrap intervals vs rliable ({path}, {} / {} resamples there): largest endpoint difference {:.3} of rliable's interval width ({})",
        f.reps,
        f.poi_reps,
        MAX_DEVIATION.with(|m| m.borrow().0),
        MAX_DEVIATION.with(|m| m.borrow().1.clone())
    );
    assert!(
        failures.is_empty(),
        "{} of {checked} intervals outside rliable's bootstrap band ({path}):\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn t_quantiles_equal_scipy() {
    let (f, _) = fixture();
    assert!(f.t_quantiles.len() > 100);
    for [p, df, want] in f.t_quantiles {
        let got = t_quantile(p, df);
        assert!(
            (got - want).abs() <= 1e-11 * want.abs().max(1.0),
            "t({p}, {df}) = {got}, scipy {want}"
        );
    }
}

//! Pairwise comparisons of methods on one task: P(A > B), rliable's Mann–Whitney form of the
//! probability of improvement ([`aggregate::probability_of_improvement`]) on a one-task score
//! matrix, with its percentile interval from resampling both methods' runs independently
//! ([`bootstrap::stratified_pair`], rliable's `StratifiedIndependentBootstrap`).
//!
//! Each unordered pair appears once, A before B in the report's method order (`scratch` first,
//! then the others sorted). The other direction is read off it: with ties counted ½,
//! P(B > A) = 1 − P(A > B) exactly, on the data and on every resample, so its interval is
//! `[1 − hi, 1 − lo]`.
//!
//! Beside it, the difference of the two means with its Welch interval (the comparison
//! docs/findings.md's verdicts read, since P(A > B)'s bootstrap has few distinct resamples at
//! a handful of seeds).

use crate::aggregate::{self, ScoreMatrix};
use crate::bootstrap::{self, BootstrapConfig};
use crate::stats::{self, Interval};
use crate::transfer::ScoreKind;

/// P(A > B) on one task and one score.
#[derive(Clone, Debug, PartialEq)]
pub struct Pairwise {
    pub task: String,
    pub score: ScoreKind,
    pub a: String,
    pub b: String,
    /// Runs of A and of B with this score.
    pub n_a: usize,
    pub n_b: usize,
    /// P(A > B) with its 95% bootstrap interval.
    pub value: Interval,
    /// `mean(A) − mean(B)` with its Welch interval (NaN bounds when either side has fewer
    /// than two runs).
    pub difference: Interval,
}

impl Pairwise {
    /// P(B > A): `1 − P(A > B)`, interval `[1 − hi, 1 − lo]`.
    pub fn reversed(&self) -> Interval {
        Interval {
            point: 1.0 - self.value.point,
            lo: 1.0 - self.value.hi,
            hi: 1.0 - self.value.lo,
        }
    }
}

/// P(A > B) of two methods' scores on one task and its bootstrap interval; `purpose` names
/// the random stream.
pub fn compare(a: &[f64], b: &[f64], config: &BootstrapConfig, purpose: &str) -> Interval {
    let one_task = |v: &[f64]| ScoreMatrix {
        tasks: vec![v.to_vec()],
    };
    bootstrap::stratified_pair(
        &one_task(a),
        &one_task(b),
        |x, y| vec![aggregate::probability_of_improvement(x, y)],
        config,
        purpose,
    )[0]
}

/// Every pair of `methods` (in their order: A before B) on one task, for each score, from
/// `scores(method, kind)` (a method's per-run scores; empty when it has none); `level` is the
/// coverage of the Welch intervals.
pub fn all_pairs(
    task: &str,
    methods: &[&str],
    scores: &dyn Fn(&str, ScoreKind) -> Vec<f64>,
    config: &BootstrapConfig,
    level: f64,
) -> Vec<Pairwise> {
    let mut out = Vec::new();
    for (i, a) in methods.iter().enumerate() {
        for b in &methods[i + 1..] {
            for score in ScoreKind::PAIRWISE {
                let (sa, sb) = (scores(a, score), scores(b, score));
                if sa.is_empty() || sb.is_empty() {
                    continue;
                }
                out.push(Pairwise {
                    task: task.to_string(),
                    score,
                    a: a.to_string(),
                    b: b.to_string(),
                    n_a: sa.len(),
                    n_b: sb.len(),
                    value: compare(
                        &sa,
                        &sb,
                        config,
                        &format!("pairwise/{}/{task}/{a}/{b}", score.name()),
                    ),
                    difference: stats::welch_interval(&sa, &sb, level),
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_pairs() {
        // A = [0.2, 0.6, 0.6], B = [0.6, 0.1]: pairs (0.2,0.6) 0, (0.2,0.1) 1, (0.6,0.6) ½ twice,
        // (0.6,0.1) 1 twice → 4 / 6.
        let c = BootstrapConfig::default();
        let iv = compare(&[0.2, 0.6, 0.6], &[0.6, 0.1], &c, "t");
        assert_eq!(iv.point, 4.0 / 6.0);
        assert!(
            0.0 <= iv.lo && iv.lo < iv.point && iv.point < iv.hi && iv.hi <= 1.0,
            "{iv:?}"
        );
        // Separated samples: 1 on the data and on every resample.
        let sep = compare(&[0.9, 0.8], &[0.1, 0.2, 0.3], &c, "t");
        assert_eq!((sep.point, sep.lo, sep.hi), (1.0, 1.0, 1.0));
        let p = Pairwise {
            task: "t".into(),
            score: ScoreKind::Auc,
            a: "a".into(),
            b: "b".into(),
            n_a: 3,
            n_b: 2,
            value: iv,
            difference: stats::welch_interval(&[0.2, 0.6, 0.6], &[0.6, 0.1], 0.95),
        };
        let r = p.reversed();
        assert_eq!(
            (r.point, r.lo, r.hi),
            (1.0 - iv.point, 1.0 - iv.hi, 1.0 - iv.lo)
        );
        // The reverse of the statistic on every resample is exactly 1 − it, so the reversed
        // interval is the interval of P(B > A) itself.
        let back = compare(&[0.6, 0.1], &[0.2, 0.6, 0.6], &c, "t");
        assert!((back.point - r.point).abs() < 1e-12);
    }

    #[test]
    fn every_pair_once_in_method_order() {
        let scores = |m: &str, k: ScoreKind| -> Vec<f64> {
            match (m, k) {
                ("scratch", _) => vec![0.1, 0.2],
                ("x", ScoreKind::Early) => vec![],
                ("x", _) => vec![0.5, 0.6, 0.7],
                _ => vec![0.3],
            }
        };
        let c = BootstrapConfig {
            reps: 50,
            ..BootstrapConfig::default()
        };
        let p = all_pairs("microgrid", &["scratch", "x", "y"], &scores, &c, 0.95);
        let got: Vec<(&str, &str, &str)> = p
            .iter()
            .map(|q| (q.a.as_str(), q.b.as_str(), q.score.name()))
            .collect();
        assert_eq!(
            got,
            vec![
                ("scratch", "x", "auc"),
                ("scratch", "x", "asymptote"),
                ("scratch", "y", "auc"),
                ("scratch", "y", "early"),
                ("scratch", "y", "asymptote"),
                ("x", "y", "auc"),
                ("x", "y", "asymptote"),
            ]
        );
        assert_eq!(p[0].value.point, 0.0);
        assert_eq!((p[5].n_a, p[5].n_b, p[5].value.point), (3, 1, 1.0));
        // Welch: x − scratch = 0.6 − 0.15; one run of y gives a point.
        let d = p[0].difference;
        assert!((d.point - (0.15 - 0.6)).abs() < 1e-12);
        // se² = 0.005/2 + 0.01/3, df = se⁴ / ((0.0025)²/1 + (0.01/3)²/2); t(0.975, df) · se.
        let se2: f64 = 0.0025 + 0.01 / 3.0;
        let df = se2 * se2 / (0.0025f64.powi(2) + (0.01f64 / 3.0).powi(2) / 2.0);
        let half = stats::t_quantile(0.975, df) * se2.sqrt();
        assert!((d.hi - d.point - half).abs() < 1e-9, "{d:?}");
        // One run of y: the difference has no interval.
        assert!((p[5].difference.point - 0.3).abs() < 1e-12);
        assert!(p[5].difference.lo.is_nan() && p[5].difference.hi.is_nan());
    }
}

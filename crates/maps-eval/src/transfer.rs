//! The transfer metrics of Taylor & Stone (2009) with spec §8's definitions:
//!
//! - **jump-start**: the mean greedy return of the evaluation at step 0 (before any update)
//!   minus the same for the baseline (computed per (task, method) in [`crate::analysis`]);
//! - **asymptotic performance**: the mean over the last 10% of a run's evaluation points
//!   (`⌈n/10⌉` points, at least one);
//! - **normalised area under the curve**: the trapezoid integral of the normalised score over
//!   the evaluation points divided by the step span (last − first evaluation step); with
//!   scores in [0, 1] (grid tasks) it lies in [0, 1];
//! - **time to threshold**: the first evaluation step at which the mean over seeds reaches
//!   the threshold, counting only steps where every seed has a value; "not reached" is `None`,
//!   never the budget.

use crate::curve::{Band, Curve};
use crate::scores::Normalizer;

/// The per-run numbers the transfer metrics are made of.
#[derive(Clone, Debug, PartialEq)]
pub struct RunMetrics {
    pub seed: u64,
    /// Return of the evaluation at step 0 (`None` when the run has none).
    pub start: Option<f64>,
    /// Mean return over the last 10% of evaluation points.
    pub asymptote: f64,
    /// Normalised area under the curve (`None` with fewer than two evaluation points).
    pub auc: Option<f64>,
    /// Return of the last evaluation, and its step.
    pub final_return: f64,
    pub final_step: u64,
    /// Number of evaluation points.
    pub points: usize,
}

/// Mean of the last 10% of the values (`⌈n/10⌉`, at least one); NaN for none.
pub fn asymptote(values: &[f64]) -> f64 {
    let k = values.len().div_ceil(10).max(1).min(values.len());
    crate::stats::mean(&values[values.len() - k..])
}

/// Trapezoid integral of the normalised curve divided by its step span; `None` with fewer
/// than two points.
pub fn normalized_auc(curve: &Curve, norm: &Normalizer) -> Option<f64> {
    if curve.len() < 2 {
        return None;
    }
    let span = (curve.steps[curve.len() - 1] - curve.steps[0]) as f64;
    let area: f64 = curve
        .steps
        .windows(2)
        .zip(curve.values.windows(2))
        .map(|(s, v)| (s[1] - s[0]) as f64 * (norm.score(v[0]) + norm.score(v[1])) / 2.0)
        .sum();
    Some(area / span)
}

/// First step at which the mean over all `seeds` reaches `threshold` (steps where fewer
/// seeds contribute are skipped); `None`: not reached.
pub fn time_to_threshold(band: &Band, threshold: f64, seeds: usize) -> Option<u64> {
    (0..band.steps.len())
        .find(|&i| band.n[i] == seeds && band.mean[i] >= threshold)
        .map(|i| band.steps[i])
}

/// The metrics of one run's curve; `None` for a run without evaluations yet.
pub fn run_metrics(seed: u64, curve: &Curve, norm: &Normalizer) -> Option<RunMetrics> {
    let last = curve.len().checked_sub(1)?;
    Some(RunMetrics {
        seed,
        start: (curve.steps[0] == 0).then(|| curve.values[0]),
        asymptote: asymptote(&curve.values),
        auc: normalized_auc(curve, norm),
        final_return: curve.values[last],
        final_step: curve.steps[last],
        points: curve.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curve::align;
    use crate::scores::normalizer;

    fn curve(points: &[(u64, f64)]) -> Curve {
        Curve::from_points(points)
    }

    #[test]
    fn hand_computed_curve() {
        // 0 → 0.2 → 0.6 → 1.0 → 1.0 at steps 0, 10, 20, 40, 50.
        let c = curve(&[(0, 0.2), (10, 0.6), (20, 1.0), (40, 1.0), (50, 1.0)]);
        let m = run_metrics(3, &c, &normalizer("microgrid")).unwrap();
        assert_eq!(m.start, Some(0.2));
        // ⌈5/10⌉ = 1 point.
        assert_eq!(m.asymptote, 1.0);
        // area: 10·0.4 + 10·0.8 + 20·1 + 10·1 = 42 over 50 steps.
        assert!((m.auc.unwrap() - 42.0 / 50.0).abs() < 1e-15);
        assert_eq!((m.final_return, m.final_step, m.points), (1.0, 50, 5));
        // 11 points: the last ⌈1.1⌉ = 2.
        let v: Vec<f64> = (0..11).map(f64::from).collect();
        assert_eq!(asymptote(&v), 9.5);
    }

    #[test]
    fn auc_of_atari_is_human_normalised() {
        let c = curve(&[(0, 148.0), (100, 1668.7)]);
        let auc = normalized_auc(&c, &normalizer("gym:ALE/SpaceInvaders-v5")).unwrap();
        assert!((auc - 0.5).abs() < 1e-12);
    }

    #[test]
    fn threshold_needs_every_seed() {
        let a = curve(&[(0, 0.0), (10, 0.95), (20, 0.95), (30, 0.99)]);
        let b = curve(&[(0, 0.0), (10, 0.7), (20, 0.9)]);
        let band = align(&[a, b], 0.95);
        // step 10: mean 0.825; step 20: 0.925 ≥ 0.9; step 30 has one seed only.
        assert_eq!(time_to_threshold(&band, 0.9, 2), Some(20));
        assert_eq!(time_to_threshold(&band, 0.97, 2), None);
        // No step-0 evaluation: no start.
        let late = curve(&[(5, 0.1), (10, 0.2)]);
        assert_eq!(
            run_metrics(0, &late, &normalizer("microgrid"))
                .unwrap()
                .start,
            None
        );
    }
}

//! The transfer metrics of Taylor & Stone (2009) with spec §8's definitions:
//!
//! - **zero-shot return**: the greedy return of the evaluation at step 0, before any update;
//!   its **jump-start** is a method's mean minus the baseline's (computed per (task, method) in
//!   [`crate::analysis`]);
//! - **early return**: the mean of a run's evaluations at steps ≤ budget/4 (step 0 included),
//!   the budget being the run's `train.steps`; the **early jump-start** is a method's mean
//!   minus the baseline's. With a fresh actor the zero-shot return is ≈ 0 for every arm; the
//!   early return is the jump-start the thesis' figures show (spec §8);
//! - **asymptotic performance**: the mean over the last 10% of a run's evaluation points
//!   (`⌈n/10⌉` points, at least one);
//! - **normalised area under the curve**: the trapezoid integral of the normalised score over
//!   the evaluation points divided by the step span (last − first evaluation step); with
//!   scores in [0, 1] (grid tasks) it lies in [0, 1];
//! - **time to threshold**: the first evaluation step at which the mean over seeds reaches
//!   the threshold, counting only steps where every seed has a value; "not reached" is `None`,
//!   never the budget.
//!
//! Each is computed once per run, from its curve in step order, and every mean and sum adds
//! its terms in one order ([`crate::stats::sum`]): equal numbers give equal bits, so that
//! equal scores tie exactly in P(A > B).

use crate::curve::{Band, Curve};
use crate::scores::Normalizer;

/// Which per-run score an aggregate or a comparison is of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ScoreKind {
    /// Normalised asymptotic performance.
    Asymptote,
    /// Normalised area under the curve.
    Auc,
    /// Normalised early return.
    Early,
}

impl ScoreKind {
    /// The scores aggregated over tasks, in the report's order.
    pub const ALL: [ScoreKind; 3] = [ScoreKind::Asymptote, ScoreKind::Auc, ScoreKind::Early];

    /// The scores of the pairwise comparisons, in the report's order.
    pub const PAIRWISE: [ScoreKind; 3] = [ScoreKind::Auc, ScoreKind::Early, ScoreKind::Asymptote];

    /// Short name, as in tables and file names.
    pub fn name(self) -> &'static str {
        match self {
            ScoreKind::Asymptote => "asymptote",
            ScoreKind::Auc => "auc",
            ScoreKind::Early => "early",
        }
    }

    /// Axis label.
    pub fn label(self) -> &'static str {
        match self {
            ScoreKind::Asymptote => "normalised asymptotic score",
            ScoreKind::Auc => "normalised area under the curve",
            ScoreKind::Early => "normalised early return",
        }
    }

    /// Column heading in tables.
    pub fn heading(self) -> &'static str {
        match self {
            ScoreKind::Asymptote => "asymptote",
            ScoreKind::Auc => "AUC",
            ScoreKind::Early => "early return",
        }
    }
}

/// The per-run numbers the transfer metrics are made of.
#[derive(Clone, Debug, PartialEq)]
pub struct RunMetrics {
    pub seed: u64,
    /// Return of the evaluation at step 0, the zero-shot return (`None` when the run has none).
    pub start: Option<f64>,
    /// Mean return of the evaluations in the early window (`None` when the window is not
    /// complete yet or holds no evaluation).
    pub early: Option<f64>,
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

/// Mean of the curve's values at steps ≤ `budget`/4 (step 0 included); `None` when there is
/// none.
pub fn early_return(curve: &Curve, budget: u64) -> Option<f64> {
    let v: Vec<f64> = curve
        .steps
        .iter()
        .zip(&curve.values)
        .filter(|(&s, _)| s.saturating_mul(4) <= budget)
        .map(|(_, &v)| v)
        .collect();
    (!v.is_empty()).then(|| crate::stats::mean(&v))
}

/// The early window of one run: the budget whose first quarter it is, and where that budget
/// comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EarlyWindow {
    /// The run's own budget (`train.steps`).
    Budget(u64),
    /// The run's config has no budget: its last evaluation step stands in for it.
    LastEvaluation(u64),
    /// The run has not evaluated to the end of its window yet (a run still going, or one
    /// killed early): it has no early return, which would be biased towards its first
    /// evaluations.
    Incomplete { budget: u64, last: u64 },
}

impl EarlyWindow {
    /// The budget whose first quarter is averaged, when the window is complete.
    pub fn budget(self) -> Option<u64> {
        match self {
            EarlyWindow::Budget(b) | EarlyWindow::LastEvaluation(b) => Some(b),
            EarlyWindow::Incomplete { .. } => None,
        }
    }
}

/// The early window of a run with this budget and evaluation cadence (from its config) and
/// curve; `None` for a curve without points. The window is complete once the run has
/// evaluated at or past budget/4, or when its next evaluation (`eval_every` on) would fall
/// past it.
pub fn early_window(
    budget: Option<u64>,
    eval_every: Option<u64>,
    curve: &Curve,
) -> Option<EarlyWindow> {
    let last = *curve.steps.last()?;
    let Some(budget) = budget else {
        return Some(EarlyWindow::LastEvaluation(last));
    };
    let past = |step: u64| step.saturating_mul(4) >= budget;
    let next_past =
        eval_every.is_some_and(|e| e > 0 && last.saturating_add(e).saturating_mul(4) > budget);
    Some(if past(last) || next_past {
        EarlyWindow::Budget(budget)
    } else {
        EarlyWindow::Incomplete { budget, last }
    })
}

/// Trapezoid integral of the normalised curve divided by its step span; `None` with fewer
/// than two points.
pub fn normalized_auc(curve: &Curve, norm: &Normalizer) -> Option<f64> {
    if curve.len() < 2 {
        return None;
    }
    let span = (curve.steps[curve.len() - 1] - curve.steps[0]) as f64;
    let trapezoids: Vec<f64> = curve
        .steps
        .windows(2)
        .zip(curve.values.windows(2))
        .map(|(s, v)| (s[1] - s[0]) as f64 * (norm.score(v[0]) + norm.score(v[1])) / 2.0)
        .collect();
    Some(crate::stats::sum(&trapezoids) / span)
}

/// First step at which the mean over all `seeds` reaches `threshold` (steps where fewer
/// seeds contribute are skipped); `None`: not reached.
pub fn time_to_threshold(band: &Band, threshold: f64, seeds: usize) -> Option<u64> {
    (0..band.steps.len())
        .find(|&i| band.n[i] == seeds && band.mean[i] >= threshold)
        .map(|i| band.steps[i])
}

/// The metrics of one run's curve, its early return over the first quarter of
/// `early_budget` (none: no early return); `None` for a run without evaluations yet.
pub fn run_metrics(
    seed: u64,
    curve: &Curve,
    norm: &Normalizer,
    early_budget: Option<u64>,
) -> Option<RunMetrics> {
    let last = curve.len().checked_sub(1)?;
    Some(RunMetrics {
        seed,
        start: (curve.steps[0] == 0).then(|| curve.values[0]),
        early: early_budget.and_then(|b| early_return(curve, b)),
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
        let m = run_metrics(3, &c, &normalizer("microgrid"), Some(40)).unwrap();
        assert_eq!(m.start, Some(0.2));
        // Budget 40: steps ≤ 10, i.e. 0 and 10.
        assert_eq!(m.early, Some((0.2 + 0.6) / 2.0));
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
    fn the_same_numbers_in_another_order_give_the_same_bits() {
        // Issue 29. Added in their own order, 0.1 + 0.2 + 0.3 and 0.3 + 0.2 + 0.1 differ in
        // the last bit; the asymptote (the last 3 of 21 points) and the early return do not.
        assert_ne!(0.1f64 + 0.2 + 0.3, 0.3f64 + 0.2 + 0.1);
        let head = [0.0, 0.1, 0.2, 0.3, 0.4, 0.7];
        let tail = [0.1, 0.2, 0.3];
        let points = |head: &[f64], tail: &[f64]| -> Vec<(u64, f64)> {
            let middle = [0.5; 12];
            head.iter()
                .chain(&middle)
                .chain(tail)
                .enumerate()
                .map(|(i, &v)| (i as u64 * 1000, v))
                .collect()
        };
        let (mut rhead, mut rtail) = (head, tail);
        rhead.reverse();
        rtail.reverse();
        let (a, b) = (curve(&points(&head, &tail)), curve(&points(&rhead, &rtail)));
        assert_eq!(a.len(), 21);
        let norm = normalizer("microgrid");
        // Budget 20k: steps ≤ 5000, the six points of `head`.
        let (ma, mb) = (
            run_metrics(0, &a, &norm, Some(20_000)).unwrap(),
            run_metrics(0, &b, &norm, Some(20_000)).unwrap(),
        );
        assert_eq!(ma.asymptote, mb.asymptote);
        assert_eq!(ma.asymptote, crate::stats::sum(&tail) / 3.0);
        assert_eq!(ma.early, mb.early);
        assert_ne!(
            head.iter().sum::<f64>(),
            rhead.iter().sum::<f64>(),
            "the test needs numbers whose order shows"
        );
        // A curve and its mirror image have the same trapezoids.
        let mirror: Vec<(u64, f64)> = a
            .steps
            .iter()
            .zip(a.values.iter().rev())
            .map(|(&s, &v)| (s, v))
            .collect();
        assert_eq!(
            normalized_auc(&a, &norm),
            normalized_auc(&curve(&mirror), &norm)
        );
    }

    #[test]
    fn early_return_by_hand() {
        // Evaluations every 2500 steps to 80k: the window is steps ≤ 20k, nine points.
        let pts: Vec<(u64, f64)> = (0..=32)
            .map(|i| (i * 2500, f64::from(i as u32) / 32.0))
            .collect();
        let c = curve(&pts);
        let want = (0..=8).map(|i| f64::from(i) / 32.0).sum::<f64>() / 9.0;
        assert!((early_return(&c, 80_000).unwrap() - want).abs() < 1e-15);
        // A budget that is not a multiple of 4: steps ≤ 6250 of 25k are 0, 2500, 5000.
        assert_eq!(
            early_return(&c, 25_000),
            Some((0.0 + 1.0 / 32.0 + 2.0 / 32.0) / 3.0)
        );
        // Step 0 alone when budget/4 falls before the second evaluation; none without step 0.
        assert_eq!(early_return(&c, 9_999), Some(0.0));
        assert_eq!(early_return(&curve(&[(5000, 0.5)]), 4_000), None);
    }

    #[test]
    fn early_window_waits_for_its_end() {
        let c = curve(&[(0, 0.0), (2500, 0.1), (5000, 0.2)]);
        // Budget 40k: the window ends at 10k, and the next evaluation (7500) still falls in it.
        assert_eq!(
            early_window(Some(40_000), Some(2500), &c),
            Some(EarlyWindow::Incomplete {
                budget: 40_000,
                last: 5000
            })
        );
        // The last evaluation is at the window's end, 20000/4: complete.
        assert_eq!(
            early_window(Some(20_000), None, &c),
            Some(EarlyWindow::Budget(20_000))
        );
        // Budget 25k: the window ends at 6250 and the next evaluation (7500) is past it.
        assert_eq!(
            early_window(Some(25_000), Some(2500), &c),
            Some(EarlyWindow::Budget(25_000))
        );
        assert_eq!(early_window(Some(25_000), None, &c).unwrap().budget(), None);
        // No budget in the config: the last evaluation stands in.
        assert_eq!(
            early_window(None, Some(2500), &c),
            Some(EarlyWindow::LastEvaluation(5000))
        );
        assert_eq!(early_window(None, None, &Curve::default()), None);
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
            run_metrics(0, &late, &normalizer("microgrid"), None)
                .unwrap()
                .start,
            None
        );
    }
}

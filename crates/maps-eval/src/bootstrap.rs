//! Stratified bootstrap confidence intervals, as rliable's `StratifiedBootstrap` (over runs,
//! within each task) with arch's percentile method.
//!
//! One resample draws, for every task independently, as many runs as the task has, uniformly
//! with replacement from that task's runs; the statistic is computed on each of `reps`
//! resamples, and the interval is the (α/2, 1 − α/2) percentiles of those values with
//! numpy's linear interpolation. The point estimate is the statistic on the original scores.
//! Two-sample statistics (probability of improvement) resample both sides independently, as
//! rliable's `StratifiedIndependentBootstrap`.

use crate::aggregate::ScoreMatrix;
use crate::rng::Rng;
use crate::stats::Interval;

/// How intervals are bootstrapped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BootstrapConfig {
    /// Resamples (2000 by default, spec §8).
    pub reps: usize,
    /// Coverage of the interval, 0.95 by default.
    pub confidence: f64,
    /// Seed of the resampling; with the same seed a report's intervals repeat exactly.
    pub seed: u64,
}

impl Default for BootstrapConfig {
    fn default() -> Self {
        BootstrapConfig {
            reps: 2000,
            confidence: 0.95,
            seed: 0,
        }
    }
}

/// The indices of one stratified resample: `indices[m][n]` is the run of task m that takes
/// the place of run n.
pub type Resample = Vec<Vec<usize>>;

/// Draws the indices of one stratified resample of `scores`.
pub fn draw(scores: &ScoreMatrix, rng: &mut Rng) -> Resample {
    scores
        .tasks
        .iter()
        .map(|t| (0..t.len()).map(|_| rng.below(t.len())).collect())
        .collect()
}

/// The scores a resample selects.
pub fn apply(scores: &ScoreMatrix, resample: &Resample) -> ScoreMatrix {
    ScoreMatrix {
        tasks: scores
            .tasks
            .iter()
            .zip(resample)
            .map(|(t, idx)| idx.iter().map(|&i| t[i]).collect())
            .collect(),
    }
}

/// `np.percentile(values, q)` with the default linear interpolation; `values` sorted, q in
/// percent.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let rank = q / 100.0 * (n - 1) as f64;
    let lo = rank.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    let t = rank - lo as f64;
    let (a, b) = (sorted[lo], sorted[hi]);
    // numpy's lerp, which is exact at both ends.
    if t >= 0.5 {
        b - (b - a) * (1.0 - t)
    } else {
        a + (b - a) * t
    }
}

/// Percentile intervals from the statistic's values on each resample: `replicates[r][k]` is
/// output k on resample r; `point[k]` the statistic on the original data.
pub fn percentile_intervals(
    point: &[f64],
    replicates: &[Vec<f64>],
    confidence: f64,
) -> Vec<Interval> {
    let alpha = (1.0 - confidence) / 2.0;
    (0..point.len())
        .map(|k| {
            let mut v: Vec<f64> = replicates.iter().map(|r| r[k]).collect();
            v.sort_by(f64::total_cmp);
            Interval {
                point: point[k],
                lo: percentile(&v, 100.0 * alpha),
                hi: percentile(&v, 100.0 * (1.0 - alpha)),
            }
        })
        .collect()
}

/// Stratified-bootstrap intervals of a statistic with one or more outputs (e.g.
/// [`crate::aggregate::aggregates`]). `purpose` names the random stream, so that different
/// statistics of one report draw different resamples.
pub fn stratified(
    scores: &ScoreMatrix,
    statistic: impl Fn(&ScoreMatrix) -> Vec<f64>,
    config: &BootstrapConfig,
    purpose: &str,
) -> Vec<Interval> {
    let mut rng = Rng::derive(config.seed, purpose);
    let replicates: Vec<Vec<f64>> = (0..config.reps)
        .map(|_| statistic(&apply(scores, &draw(scores, &mut rng))))
        .collect();
    percentile_intervals(&statistic(scores), &replicates, config.confidence)
}

/// Intervals of a two-sample statistic, each side resampled independently (stratified by
/// task within each side).
pub fn stratified_pair(
    x: &ScoreMatrix,
    y: &ScoreMatrix,
    statistic: impl Fn(&ScoreMatrix, &ScoreMatrix) -> Vec<f64>,
    config: &BootstrapConfig,
    purpose: &str,
) -> Vec<Interval> {
    let mut rng = Rng::derive(config.seed, purpose);
    let replicates: Vec<Vec<f64>> = (0..config.reps)
        .map(|_| {
            let rx = apply(x, &draw(x, &mut rng));
            let ry = apply(y, &draw(y, &mut rng));
            statistic(&rx, &ry)
        })
        .collect();
    percentile_intervals(&statistic(x, y), &replicates, config.confidence)
}

/// Percentile interval of the mean of one sample (one task, the seeds), bootstrapped.
pub fn mean_interval(values: &[f64], config: &BootstrapConfig, purpose: &str) -> Interval {
    let m = ScoreMatrix {
        tasks: vec![values.to_vec()],
    };
    stratified(&m, |s| vec![crate::aggregate::mean(s)], config, purpose)[0]
}

/// Percentile interval of the difference of means of two samples, resampled independently.
pub fn mean_difference_interval(
    a: &[f64],
    b: &[f64],
    config: &BootstrapConfig,
    purpose: &str,
) -> Interval {
    let (a, b) = (
        ScoreMatrix {
            tasks: vec![a.to_vec()],
        },
        ScoreMatrix {
            tasks: vec![b.to_vec()],
        },
    );
    stratified_pair(
        &a,
        &b,
        |x, y| vec![crate::aggregate::mean(x) - crate::aggregate::mean(y)],
        config,
        purpose,
    )[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_matches_numpy() {
        // np.percentile([1, 2, 3, 4], [2.5, 50, 97.5]) = [1.075, 2.5, 3.925]
        let v = [1.0, 2.0, 3.0, 4.0];
        assert!((percentile(&v, 2.5) - 1.075).abs() < 1e-15);
        assert_eq!(percentile(&v, 50.0), 2.5);
        assert!((percentile(&v, 97.5) - 3.925).abs() < 1e-15);
        assert_eq!(percentile(&v, 100.0), 4.0);
    }

    #[test]
    fn resamples_stay_within_their_task() {
        let s = ScoreMatrix {
            tasks: vec![vec![0.0, 0.0, 0.0], vec![1.0, 1.0]],
        };
        let mut rng = Rng::derive(1, "t");
        for _ in 0..100 {
            let r = apply(&s, &draw(&s, &mut rng));
            assert_eq!(r.tasks[0], vec![0.0; 3]);
            assert_eq!(r.tasks[1], vec![1.0; 2]);
        }
    }

    #[test]
    fn mean_interval_covers_the_mean_and_repeats() {
        let v = [0.1, 0.4, 0.35, 0.8, 0.5, 0.45];
        let c = BootstrapConfig::default();
        let a = mean_interval(&v, &c, "x");
        assert_eq!(a, mean_interval(&v, &c, "x"));
        assert!(a.lo < a.point && a.point < a.hi, "{a:?}");
        assert!(a.lo >= 0.1 && a.hi <= 0.8);
    }
}

//! Learning curves: evaluation return against environment steps, per run and aligned across
//! the seeds of a (task, method).
//!
//! Alignment: the steps of the aligned curve are the union of the seeds' evaluation steps. At
//! each step a seed contributes its value when it evaluated there, or the linear interpolation
//! between its two neighbouring evaluations when the step lies inside its own range; it never
//! contributes before its first or after its last evaluation (a run still going, or cut
//! short, is not extrapolated). Each step records how many seeds contributed.

use crate::run::EvalPoint;
use crate::stats::{mean, t_interval};

/// One run's curve: strictly increasing steps and the value at each.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Curve {
    pub steps: Vec<u64>,
    pub values: Vec<f64>,
}

impl Curve {
    /// The curve of a run's evaluations (mean greedy return per evaluation), in step order
    /// whatever their order in `evals`; of two at the same step the later in `evals` is kept.
    pub fn from_evals(evals: &[EvalPoint]) -> Self {
        let mut sorted: Vec<&EvalPoint> = evals.iter().collect();
        // Stable: evaluations at the same step keep their order.
        sorted.sort_by_key(|e| e.step);
        let mut c = Curve::default();
        for e in sorted {
            if c.steps.last() == Some(&e.step) {
                *c.values.last_mut().expect("values follow steps") = e.return_mean;
            } else {
                c.steps.push(e.step);
                c.values.push(e.return_mean);
            }
        }
        c
    }

    /// A curve from (step, value) points in increasing step order.
    #[cfg(test)]
    pub(crate) fn from_points(points: &[(u64, f64)]) -> Self {
        Curve {
            steps: points.iter().map(|p| p.0).collect(),
            values: points.iter().map(|p| p.1).collect(),
        }
    }

    /// The value at `step`: exact, interpolated inside the curve's range, `None` outside.
    pub fn at(&self, step: u64) -> Option<f64> {
        let i = self.steps.partition_point(|&s| s < step);
        if i == self.steps.len() {
            return None;
        }
        if self.steps[i] == step {
            return Some(self.values[i]);
        }
        if i == 0 {
            return None;
        }
        let (s0, s1) = (self.steps[i - 1] as f64, self.steps[i] as f64);
        let t = (step as f64 - s0) / (s1 - s0);
        Some(self.values[i - 1] + t * (self.values[i] - self.values[i - 1]))
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether the curve has no points.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }
}

/// Curves of several seeds on common steps: the mean and the Student-t 95% band.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Band {
    pub steps: Vec<u64>,
    /// Seeds contributing at each step.
    pub n: Vec<usize>,
    pub mean: Vec<f64>,
    /// `mean ∓ t(0.975, n−1)·s/√n`; NaN where fewer than two seeds contribute.
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

/// Aligns curves as the module docs say, with a `level` (0.95) Student-t band.
pub fn align(curves: &[Curve], level: f64) -> Band {
    let mut steps: Vec<u64> = curves
        .iter()
        .flat_map(|c| c.steps.iter().copied())
        .collect();
    steps.sort_unstable();
    steps.dedup();
    let mut band = Band::default();
    for step in steps {
        let values: Vec<f64> = curves.iter().filter_map(|c| c.at(step)).collect();
        let iv = t_interval(&values, level);
        band.steps.push(step);
        band.n.push(values.len());
        band.mean.push(mean(&values));
        band.lo.push(iv.lo);
        band.hi.push(iv.hi);
    }
    band
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(points: &[(u64, f64)]) -> Curve {
        Curve::from_points(points)
    }

    #[test]
    fn interpolates_inside_never_outside() {
        let c = curve(&[(0, 0.0), (10, 1.0), (30, 0.0)]);
        assert_eq!(c.at(5), Some(0.5));
        assert_eq!(c.at(20), Some(0.5));
        assert_eq!(c.at(30), Some(0.0));
        assert_eq!(c.at(31), None);
    }

    #[test]
    fn evaluations_in_any_order_give_one_curve() {
        let e = |step, return_mean| EvalPoint {
            step,
            return_mean,
            return_std: None,
            episodes: None,
        };
        let forward = Curve::from_evals(&[e(0, 0.0), e(10, 0.5), e(10, 0.6), e(20, 1.0)]);
        assert_eq!(forward.steps, vec![0, 10, 20]);
        assert_eq!(forward.values, vec![0.0, 0.6, 1.0]);
        let shuffled = Curve::from_evals(&[e(20, 1.0), e(10, 0.5), e(0, 0.0), e(10, 0.6)]);
        assert_eq!(shuffled, forward);
    }

    #[test]
    fn union_of_steps_with_counts() {
        let a = curve(&[(0, 0.0), (10, 1.0), (20, 1.0)]);
        let b = curve(&[(0, 0.0), (5, 0.5), (10, 0.0)]);
        let band = align(&[a, b], 0.95);
        assert_eq!(band.steps, vec![0, 5, 10, 20]);
        assert_eq!(band.n, vec![2, 2, 2, 1]);
        // a at 5 is interpolated to 0.5.
        assert_eq!(band.mean, vec![0.0, 0.5, 0.5, 1.0]);
        assert!(band.lo[3].is_nan());
        // Two values 1 and 0: s = √½, half width t(0.975, 1)·s/√2 = 12.7062…/2.
        assert!((band.hi[2] - (0.5 + 12.706204736174694 / 2.0)).abs() < 1e-12);
    }
}

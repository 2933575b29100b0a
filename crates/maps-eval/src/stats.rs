//! Summary statistics over seeds: mean, sample standard deviation, and the Student-t interval
//! `mean ± t(0.975, n−1)·s/√n` the thesis plots. The t quantile is computed here (no
//! dependency): the CDF through the regularised incomplete beta function, inverted by a
//! bracketed Newton iteration; it agrees with SciPy within 1e-11 relative for 1 to 1000 degrees
//! of freedom (tests/rliable.rs).

use std::f64::consts::PI;

/// The sum of the values, added in one order whatever their order in `xs`: ascending
/// (`f64::total_cmp`). The same numbers in any order give the same bits, so two runs with the
/// same evaluations tie exactly in P(A > B) (issue 29: equal asymptotes summed in two orders
/// differed in the last bit and counted as a win).
pub fn sum(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    v.iter().fold(0.0, |acc, x| acc + x)
}

/// Mean of the values (NaN for none), from [`sum`]: independent of their order.
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    sum(xs) / xs.len() as f64
}

/// Sample standard deviation (n − 1 in the denominator; NaN for fewer than two values),
/// independent of the values' order.
pub fn std(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return f64::NAN;
    }
    let m = mean(xs);
    let squares: Vec<f64> = xs.iter().map(|x| (x - m) * (x - m)).collect();
    (sum(&squares) / (xs.len() - 1) as f64).sqrt()
}

/// Median (the mean of the two middle values for an even count; NaN for none).
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Some values with their mean and sample standard deviation (none for a single value), as
/// [`mean`] and [`std()`] compute them: `maps reconstruct`'s mean squared errors over episodes.
#[derive(Clone, Debug, PartialEq)]
pub struct MeanSd {
    pub mean: f64,
    /// `None` for fewer than two values.
    pub sd: Option<f64>,
    pub values: Vec<f64>,
}

impl MeanSd {
    /// The mean and sample standard deviation of `values` (the mean is NaN for none).
    pub fn of(values: Vec<f64>) -> MeanSd {
        MeanSd {
            mean: mean(&values),
            sd: (values.len() > 1).then(|| std(&values)),
            values,
        }
    }

    /// `0.225 ± 0.031 (10 episodes)` with `unit` the values' noun (`episode`): three decimals,
    /// one from 10 on; no `±` for one value.
    pub fn text(&self, unit: &str) -> String {
        let n = self.values.len();
        let digits = if self.mean >= 10.0 { 1 } else { 3 };
        match self.sd {
            Some(sd) => format!("{:.*} ± {:.*} ({n} {unit}s)", digits, self.mean, digits, sd),
            None => format!("{:.*} ({n} {unit})", digits, self.mean),
        }
    }
}

/// A point estimate with a two-sided interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub point: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    /// An interval with unknown bounds (NaN), e.g. from a single seed.
    pub fn point_only(point: f64) -> Self {
        Interval {
            point,
            lo: f64::NAN,
            hi: f64::NAN,
        }
    }
}

/// The interval with its bounds clipped to `[lo, hi]` (the range of a bounded score), and
/// whether a bound moved. NaN bounds stay NaN.
pub fn clip(iv: Interval, bounds: Option<(f64, f64)>) -> (Interval, bool) {
    let Some((lo, hi)) = bounds else {
        return (iv, false);
    };
    let c = Interval {
        point: iv.point,
        lo: if iv.lo < lo { lo } else { iv.lo },
        hi: if iv.hi > hi { hi } else { iv.hi },
    };
    (c, iv.lo < lo || iv.hi > hi)
}

/// `mean ± t(1 − (1−level)/2, n−1) · s/√n` over the values (the bounds are NaN for n < 2).
pub fn t_interval(xs: &[f64], level: f64) -> Interval {
    let m = mean(xs);
    if xs.len() < 2 {
        return Interval::point_only(m);
    }
    let half = t_quantile(1.0 - (1.0 - level) / 2.0, (xs.len() - 1) as f64) * std(xs)
        / (xs.len() as f64).sqrt();
    Interval {
        point: m,
        lo: m - half,
        hi: m + half,
    }
}

/// Welch's interval for the difference of means `mean(a) − mean(b)`, with the
/// Welch–Satterthwaite degrees of freedom (bounds NaN when either side has fewer than two
/// values). When both variances are zero the interval is the point itself.
pub fn welch_interval(a: &[f64], b: &[f64], level: f64) -> Interval {
    let d = mean(a) - mean(b);
    if a.len() < 2 || b.len() < 2 {
        return Interval::point_only(d);
    }
    let (va, vb) = (
        std(a).powi(2) / a.len() as f64,
        std(b).powi(2) / b.len() as f64,
    );
    let se2 = va + vb;
    if se2 == 0.0 {
        return Interval {
            point: d,
            lo: d,
            hi: d,
        };
    }
    let df = se2 * se2 / (va * va / (a.len() - 1) as f64 + vb * vb / (b.len() - 1) as f64);
    let half = t_quantile(1.0 - (1.0 - level) / 2.0, df) * se2.sqrt();
    Interval {
        point: d,
        lo: d - half,
        hi: d + half,
    }
}

/// Natural logarithm of the gamma function for x > 0 (Lanczos, g = 7, 9 terms; ~1e-15).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x)Γ(1−x) = π / sin(πx).
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised incomplete beta function I_x(a, b), by its continued fraction (modified
/// Lentz), using the symmetry I_x(a, b) = 1 − I_{1−x}(b, a) where the fraction converges
/// slowly.
pub fn inc_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - inc_beta(1.0 - x, b, a);
    }
    const TINY: f64 = 1e-300;
    let mut f = 1.0;
    let mut c = 1.0;
    let mut d = 0.0;
    for i in 0..=400 {
        let m = (i / 2) as f64;
        let num = if i == 0 {
            1.0
        } else if i % 2 == 0 {
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m))
        } else {
            -((a + m) * (a + b + m) * x) / ((a + 2.0 * m) * (a + 2.0 * m + 1.0))
        };
        d = 1.0 + num * d;
        if d.abs() < TINY {
            d = TINY;
        }
        d = 1.0 / d;
        c = 1.0 + num / c;
        if c.abs() < TINY {
            c = TINY;
        }
        let cd = c * d;
        f *= cd;
        if (1.0 - cd).abs() < 1e-16 {
            break;
        }
    }
    ln_front.exp() * (f - 1.0) / a
}

/// CDF of Student's t distribution with `df` degrees of freedom (any df > 0).
pub fn t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * inc_beta(df / (df + t * t), df / 2.0, 0.5);
    if t > 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// Density of Student's t distribution.
fn t_pdf(t: f64, df: f64) -> f64 {
    (ln_gamma((df + 1.0) / 2.0)
        - ln_gamma(df / 2.0)
        - 0.5 * (df * PI).ln()
        - (df + 1.0) / 2.0 * (1.0 + t * t / df).ln())
    .exp()
}

/// The p-quantile of Student's t distribution with `df` degrees of freedom (df > 0, not
/// necessarily whole), e.g. `t_quantile(0.975, 4.0) ≈ 2.7764451051977934`.
pub fn t_quantile(p: f64, df: f64) -> f64 {
    assert!(p > 0.0 && p < 1.0, "t_quantile: p = {p} is outside (0, 1)");
    assert!(df > 0.0, "t_quantile: df = {df} must be positive");
    if p < 0.5 {
        return -t_quantile(1.0 - p, df);
    }
    if p == 0.5 {
        return 0.0;
    }
    // Closed forms for one and two degrees of freedom.
    if df == 1.0 {
        return (PI * (p - 0.5)).tan();
    }
    if df == 2.0 {
        return (2.0 * p - 1.0) / (2.0 * p * (1.0 - p)).sqrt();
    }
    // Bracket, then Newton steps kept inside the bracket (bisection when one leaves it).
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while t_cdf(hi, df) < p {
        lo = hi;
        hi *= 2.0;
    }
    let mut t = 0.5 * (lo + hi);
    for _ in 0..200 {
        let f = t_cdf(t, df) - p;
        if f < 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        let mut next = t - f / t_pdf(t, df);
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - t).abs() <= 1e-15 * t.abs().max(1e-300) {
            return next;
        }
        t = next;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sd_of_values_and_their_text() {
        let two = MeanSd::of(vec![1.0, 4.0]);
        assert_eq!((two.mean, two.values.len()), (2.5, 2));
        assert!((two.sd.unwrap() - 4.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(two.text("episode"), "2.500 ± 2.121 (2 episodes)");
        let large = MeanSd::of(vec![16.0, 4.0]);
        assert_eq!(large.text("episode"), "10.0 ± 8.5 (2 episodes)");
        let one = MeanSd::of(vec![0.25]);
        assert_eq!((one.mean, one.sd), (0.25, None));
        assert_eq!(one.text("episode"), "0.250 (1 episode)");
    }

    #[test]
    fn clip_to_a_bounded_range() {
        let iv = Interval {
            point: 0.35,
            lo: -4.08,
            hi: 4.78,
        };
        let (c, moved) = clip(iv, Some((0.0, 1.0)));
        assert_eq!((c.point, c.lo, c.hi, moved), (0.35, 0.0, 1.0, true));
        let inside = Interval {
            point: 0.5,
            lo: 0.4,
            hi: 0.6,
        };
        assert_eq!(clip(inside, Some((0.0, 1.0))), (inside, false));
        assert_eq!(clip(iv, None), (iv, false));
        // One seed: no bounds to clip, nothing moved.
        let (c, moved) = clip(Interval::point_only(0.2), Some((0.0, 1.0)));
        assert!(c.lo.is_nan() && c.hi.is_nan() && !moved);
    }

    /// `scipy.stats.t.ppf(p, df)` (SciPy 1.17.1), printed with repr.
    const SCIPY: &[(f64, f64, f64)] = &[
        (0.975, 1.0, 12.706204736174694),
        (0.975, 2.0, 4.302652729749462),
        (0.975, 3.0, 3.1824463052837078),
        (0.975, 4.0, 2.7764451051977934),
        (0.975, 9.0, 2.262157162798205),
        (0.975, 29.0, 2.045229642132703),
        (0.975, 1000.0, 1.9623390808264083),
        (0.995, 5.0, 4.032142983555228),
        (0.9, 7.5, 1.4052118464159533),
        (0.6, 3.0, 0.2766706623326898),
        (0.025, 4.0, -2.7764451051977943),
    ];

    #[test]
    fn t_quantiles_equal_scipy() {
        for &(p, df, want) in SCIPY {
            let got = t_quantile(p, df);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs(),
                "t({p}, {df}) = {got}, scipy {want}"
            );
        }
    }

    #[test]
    fn t_interval_by_hand() {
        // mean 2, s = 1, n = 4: half width t(0.975, 3) / 2.
        let iv = t_interval(&[1.0, 2.0, 2.0, 3.0], 0.95);
        let s = (2.0f64 / 3.0).sqrt();
        let half = 3.1824463052837078 * s / 2.0;
        assert!((iv.point - 2.0).abs() < 1e-15);
        assert!((iv.hi - (2.0 + half)).abs() < 1e-12, "{iv:?}");
        assert!(t_interval(&[1.0], 0.95).lo.is_nan());
    }

    #[test]
    fn ln_gamma_known_values() {
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-13);
        assert!((ln_gamma(0.1) - 2.252712651734206).abs() < 1e-12);
    }
}

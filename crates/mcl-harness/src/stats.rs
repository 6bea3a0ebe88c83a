//! Summary statistics of run results: mean, 95% confidence half-width of the mean (Student's t), median.

use std::f64::consts::{FRAC_PI_2, PI};

/// Mean, 95% confidence half-width of the mean (Student's t with n − 1 degrees of freedom) and median of a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// t₀.₉₇₅(n − 1) · s / √n with s the sample standard deviation: 12.7 standard errors at n = 2, 2.26 at n = 10,
    /// 1.96 for large n (0 for n < 2).
    pub ci95: f64,
    /// Median (mean of the two middle values for even n).
    pub median: f64,
}

/// Summarises a sample; NaN for every statistic of an empty one.
pub fn summarize(values: &[f64]) -> Summary {
    let n = values.len();
    if n == 0 {
        return Summary { n, mean: f64::NAN, ci95: f64::NAN, median: f64::NAN };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let ci95 = if n > 1 {
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
        student_t_quantile(0.975, (n - 1) as u64) * (var / n as f64).sqrt()
    } else {
        0.0
    };
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = if n % 2 == 1 { sorted[n / 2] } else { 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]) };
    Summary { n, mean, ci95, median }
}

/// The quantile `t_p(ν)` of Student's t distribution with `ν ≥ 1` degrees of freedom, for `p` in `[0.5, 1)`, to
/// about 1e-12 relative: bisection on `θ = atan(t / √ν)` of the central mass `P(|T| ≤ t)` (`2p − 1`), which for
/// integer `ν` is a finite sum (Abramowitz and Stegun 26.7.3 and 26.7.4). NaN outside that domain.
pub fn student_t_quantile(p: f64, nu: u64) -> f64 {
    if nu == 0 || !(0.5..1.0).contains(&p) {
        return f64::NAN;
    }
    let target = 2.0 * p - 1.0;
    let (mut lo, mut hi) = (0.0f64, FRAC_PI_2);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if t_central_mass(mid, nu) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (nu as f64).sqrt() * (0.5 * (lo + hi)).tan()
}

/// `P(|T| ≤ √ν tan θ)` for Student's t with `ν` degrees of freedom, `θ` in `[0, π/2)`.
fn t_central_mass(theta: f64, nu: u64) -> f64 {
    let (s, c) = theta.sin_cos();
    let c2 = c * c;
    if nu % 2 == 1 {
        // (2/π)(θ + sin θ (cos θ + (2/3) cos³ θ + … + (2·4···(ν−3))/(1·3···(ν−2)) cos^(ν−2) θ)).
        let mut sum = 0.0;
        if nu > 1 {
            let mut term = c;
            sum = term;
            let mut k = 3;
            while k < nu {
                term *= c2 * (k - 1) as f64 / k as f64;
                sum += term;
                k += 2;
            }
        }
        2.0 / PI * (theta + s * sum)
    } else {
        // sin θ (1 + (1/2) cos² θ + (1·3)/(2·4) cos⁴ θ + … + (1·3···(ν−3))/(2·4···(ν−2)) cos^(ν−2) θ).
        let mut term = 1.0;
        let mut sum = 1.0;
        let mut k = 2;
        while k < nu {
            term *= c2 * (k - 1) as f64 / k as f64;
            sum += term;
            k += 2;
        }
        s * sum
    }
}

/// The median of the finite values, NaN if there are none.
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    mcl_filter::math::median_in_place(&mut v)
}

/// Per-step summaries of runs that recorded a value after each step (over the steps every run has).
pub fn per_step<V: AsRef<[f64]>>(runs: &[V]) -> Vec<Summary> {
    let steps = runs.iter().map(|c| c.as_ref().len()).min().unwrap_or(0);
    (0..steps).map(|t| summarize(&runs.iter().map(|c| c.as_ref()[t]).collect::<Vec<f64>>())).collect()
}

/// Mean of the per-step means over steps `from..=to` (1-based, clipped to the curve).
pub fn window_mean(curve: &[Summary], from: usize, to: usize) -> f64 {
    let w = &curve[(from - 1).min(curve.len())..to.min(curve.len())];
    w.iter().map(|s| s.mean).sum::<f64>() / w.len() as f64
}

/// First step after `after` from which the mean stays within 1.5× of its mean over the 20 steps up to `after` for
/// ten steps in a row (1-based), if any.
pub fn recovery_step(curve: &[Summary], after: usize) -> Option<usize> {
    let level = 1.5 * window_mean(curve, after.saturating_sub(19).max(1), after);
    let mut run = 0;
    for (t, step) in curve.iter().enumerate().skip(after) {
        if step.mean <= level {
            run += 1;
            if run == 10 {
                return Some(t + 1 - 9);
            }
        } else {
            run = 0;
        }
    }
    None
}

/// The percentage of the values above `threshold` (0 for none).
pub fn percent_above(values: &[f64], threshold: f64) -> f64 {
    100.0 * values.iter().filter(|&&v| v > threshold).count() as f64 / values.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_a_known_sample() {
        let s = summarize(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(s.n, 4);
        assert!((s.mean - 2.5).abs() < 1e-12);
        assert!((s.median - 2.5).abs() < 1e-12);
        // s = sqrt(5/3), ci = t₀.₉₇₅(3) · s / 2 with t₀.₉₇₅(3) = 3.182446305284263.
        assert!((s.ci95 - 3.182_446_305_284_263 * (5.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-9);
        assert!(summarize(&[]).mean.is_nan());
        assert_eq!(summarize(&[7.0]).ci95, 0.0);
        assert_eq!(median(&[3.0, f64::NAN, 1.0, 2.0]), 2.0);
        assert!(median(&[f64::NAN]).is_nan());
    }

    #[test]
    fn student_t_quantiles_match_tables() {
        // Two-sided 95% critical values (t₀.₉₇₅) and others, to the digits of standard tables.
        for (p, nu, t) in [
            (0.975, 1, 12.706_204_736_174_7),
            (0.975, 2, 4.302_652_729_749_46),
            (0.975, 3, 3.182_446_305_284_26),
            (0.975, 4, 2.776_445_105_197_8),
            (0.975, 9, 2.262_157_162_798_2),
            (0.975, 19, 2.093_024_054_408_3),
            (0.975, 29, 2.045_229_642_132_7),
            (0.975, 999, 1.962_341_461_133_9),
            (0.95, 10, 1.812_461_122_811_7),
            (0.995, 5, 4.032_142_983_557_5),
            (0.5, 7, 0.0),
        ] {
            let got = student_t_quantile(p, nu);
            assert!((got - t).abs() < 1e-9 * t.max(1.0), "t_{p}({nu}) = {got}, expected {t}");
        }
        // Large ν tends to the normal quantile.
        assert!((student_t_quantile(0.975, 100_000) - 1.959_963_984_540_054).abs() < 1e-4);
        assert!(student_t_quantile(0.975, 0).is_nan());
        assert!(student_t_quantile(1.0, 5).is_nan());
        assert!(student_t_quantile(0.2, 5).is_nan());
    }

    #[test]
    fn student_t_interval_covers_the_mean_95_percent_of_the_time() {
        // Samples of 3 from N(0, 1), drawn by a fixed linear congruential generator through Box–Muller: the interval
        // contains 0 in about 95% of 20000 samples (1.96 standard errors would cover about 82%).
        let mut state: u64 = 12345;
        let mut uniform = || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut covered = 0;
        let trials = 20_000;
        for _ in 0..trials {
            let v: Vec<f64> =
                (0..3).map(|_| (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos()).collect();
            let s = summarize(&v);
            if s.mean.abs() <= s.ci95 {
                covered += 1;
            }
        }
        let rate = f64::from(covered) / f64::from(trials);
        assert!((rate - 0.95).abs() < 0.01, "coverage {rate}");
    }

    #[test]
    fn per_step_windows_recovery_and_shares() {
        let runs = vec![vec![1.0, 10.0, 1.0, 1.0], vec![3.0, 30.0, 3.0, 3.0, 5.0]];
        let curve = per_step(&runs);
        assert_eq!(curve.len(), 4);
        assert_eq!(curve.iter().map(|s| s.mean).collect::<Vec<_>>(), vec![2.0, 20.0, 2.0, 2.0]);
        assert_eq!(window_mean(&curve, 1, 2), 11.0);
        assert_eq!(window_mean(&curve, 3, 9), 2.0);
        // Ten steps back at the level of the first: recovered at step 3 after a spike at step 2.
        let long: Vec<Summary> =
            [2.0, 20.0].into_iter().chain([2.0; 12]).map(|m| Summary { n: 1, mean: m, ci95: 0.0, median: m }).collect();
        assert_eq!(recovery_step(&long, 1), Some(3));
        assert_eq!(recovery_step(&long[..8], 1), None);
        assert_eq!(percent_above(&[1.0, 250.0, 300.0, 100.0], 200.0), 50.0);
        assert_eq!(percent_above(&[], 200.0), 0.0);
    }
}

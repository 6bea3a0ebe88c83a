//! Small numerical helpers shared by the filter and the model crates: the median, `ln(eᵃ + eᵇ)`, and the standard
//! normal distribution function, its upper tail and its quantile.

use std::f64::consts::TAU;

/// The median of a slice (the mean of the two middle values for even lengths), found by selection; the slice is
/// reordered. NaN of an empty slice. NaNs order after every number ([`f64::total_cmp`]); filter them out first when
/// they mean "missing".
pub fn median_in_place(v: &mut [f64]) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let (_, &mut hi, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return hi;
    }
    let lo = v[..n / 2].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    0.5 * (lo + hi)
}

/// Terms smaller than e^−40 of the larger change `ln(eᵃ + eᵇ)` by less than 5e−18 and are dropped.
const NEGLIGIBLE_LOG_RATIO: f64 = -40.0;

/// `ln(eᵃ + eᵇ)` without overflow or underflow: exact when either is −∞ (−∞ when both are); the smaller term is
/// dropped when it is below e^−40 of the larger. A NaN argument is dropped like −∞.
#[inline]
pub fn log_add_exp(a: f64, b: f64) -> f64 {
    let (hi, lo) = if a >= b || b.is_nan() { (a, b) } else { (b, a) };
    let diff = lo - hi;
    // NaN (from −∞ − (−∞), or a NaN argument) and negligible terms fall through to `hi`.
    if diff >= NEGLIGIBLE_LOG_RATIO { hi + diff.exp().ln_1p() } else { hi }
}

/// The standard normal cumulative distribution Φ(x), accurate to about 1e-15 (absolute) everywhere and to about
/// 1e-14 relative in the tails: a Taylor series `Φ(x) = 1/2 + φ(x) Σ x^(2n+1) / (2n+1)!!` for |x| < 3 and the
/// continued fraction of the Mills ratio, `Q(x) = φ(x) / (x + 1/(x + 2/(x + 3/(x + …))))`, beyond.
pub fn normal_cdf(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x.abs() < 3.0 {
        0.5 + normal_pdf(x) * odd_double_factorial_series(x)
    } else if x > 0.0 {
        1.0 - upper_tail(x)
    } else {
        upper_tail(-x)
    }
}

/// The upper tail `Q(x) = 1 − Φ(x)`, computed without cancellation for large `x`.
pub fn normal_upper_tail(x: f64) -> f64 {
    if x.abs() < 3.0 {
        0.5 - normal_pdf(x) * odd_double_factorial_series(x)
    } else if x > 0.0 {
        upper_tail(x)
    } else {
        1.0 - upper_tail(-x)
    }
}

#[inline]
fn normal_pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (TAU).sqrt()
}

/// Σ x^(2n+1) / (1·3·5···(2n+1)); every term is positive for x > 0, so the sum is stable.
fn odd_double_factorial_series(x: f64) -> f64 {
    let x2 = x * x;
    let mut term = x;
    let mut sum = x;
    let mut n = 1.0;
    while term.abs() > 1e-17 * sum.abs() {
        n += 2.0;
        term *= x2 / n;
        sum += term;
        if n > 400.0 {
            break;
        }
    }
    sum
}

/// Q(x) for x ≥ 3 by the continued fraction of the Mills ratio, evaluated with the modified Lentz method.
fn upper_tail(x: f64) -> f64 {
    if x > 40.0 {
        return 0.0;
    }
    // R(x) = 1 / (x + 1/(x + 2/(x + 3/(x + …)))).
    let tiny = 1e-300;
    let mut f = x;
    let mut c = x;
    let mut d = 0.0;
    for k in 1..500 {
        let a = k as f64;
        d = x + a * d;
        if d.abs() < tiny {
            d = tiny;
        }
        c = x + a / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    normal_pdf(x) / f
}

/// The standard normal quantile Φ⁻¹(p) for p in (0, 1): Acklam's rational approximation (relative error below
/// 1.2e-9) refined by two Halley steps against [`normal_cdf`], which brings it to about 1e-15. Returns −∞ at 0,
/// +∞ at 1 and NaN outside [0, 1].
pub fn inverse_normal_cdf(p: f64) -> f64 {
    if p.is_nan() || !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::NEG_INFINITY;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.38357751867269e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00];
    const P_LOW: f64 = 0.02425;
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let mut x = if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    };
    // Halley refinement; in the upper half work with the tail 1 − p to keep precision.
    for _ in 0..2 {
        // e = Φ(x) − p, written as (1 − p) − Q(x) in the upper half.
        let e = if p > 0.5 { (1.0 - p) - normal_upper_tail(x) } else { normal_cdf(x) - p };
        let u = e * (TAU).sqrt() * (0.5 * x * x).exp();
        if !u.is_finite() {
            break;
        }
        x -= u / (1.0 + 0.5 * x * u);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_of_odd_even_and_empty_slices() {
        assert_eq!(median_in_place(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median_in_place(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median_in_place(&mut [-1.0]), -1.0);
        assert!(median_in_place(&mut []).is_nan());
        // Against sorting, on a scrambled sequence with repeats.
        let mut v: Vec<f64> = (0..101).map(|i| ((i * 37) % 17) as f64).collect();
        let mut sorted = v.clone();
        sorted.sort_by(f64::total_cmp);
        assert_eq!(median_in_place(&mut v), sorted[50]);
    }

    #[test]
    fn log_add_exp_is_exact_stable_and_symmetric() {
        assert!((log_add_exp(-1000.0, -1000.0) - (-1000.0 + 2f64.ln())).abs() < 1e-12);
        assert!((log_add_exp(700.0, 700.0) - (700.0 + 2f64.ln())).abs() < 1e-12);
        assert!((log_add_exp(1.0, 2.0) - (1f64.exp() + 2f64.exp()).ln()).abs() < 1e-15);
        assert_eq!(log_add_exp(1.0, 2.0), log_add_exp(2.0, 1.0));
        assert_eq!(log_add_exp(f64::NEG_INFINITY, f64::NEG_INFINITY), f64::NEG_INFINITY);
        assert_eq!(log_add_exp(f64::NEG_INFINITY, -3.0), -3.0);
        assert_eq!(log_add_exp(-3.0, f64::NEG_INFINITY), -3.0);
        assert_eq!(log_add_exp(f64::NAN, -3.0), -3.0);
        assert_eq!(log_add_exp(-3.0, f64::NAN), -3.0);
        assert_eq!(log_add_exp(0.0, -50.0), 0.0);
    }
}

//! Fitting the beam mixture's parameters to real readings taken at known poses, by expectation–maximisation
//! (Probabilistic Robotics §6.3.3, table 6.2 `learn_intrinsic_parameters`; the article's §2.2 says its parameters
//! were "estimated using an algorithm similar to EM").
//!
//! The data are pairs `(zⱼ, gⱼ)`: a reading and the expected range of its beam at the known pose
//! ([`crate::laser::BeamModel::beam_samples`]). Each iteration:
//!
//! - **E-step**: the responsibility of each component for each reading, `e_k,j = z_k p_k(zⱼ | gⱼ) / p(zⱼ | gⱼ)`
//!   with the densities of [`crate::mixture`]. (Table 6.2 as printed leaves out the weights `z_k` in the
//!   numerator; with them this is the standard EM for a mixture, and the log-likelihood cannot decrease.)
//! - **M-step**: `z_k = Σⱼ e_k,j / N`; `σ_hit` and `λ_short` maximise the expected complete-data log-likelihood of
//!   their components *including* their truncation: the Gaussian is normalised over `[0, R]` and the exponential
//!   over `[0, gⱼ]`. The book's closed forms, `σ² = Σ e_hit (z − g)² / Σ e_hit` and `λ = Σ e_short / Σ e_short z`,
//!   ignore the truncation; they are the starting points here. λ solves `Σ e_short,j (m(λ, ĝⱼ) − zⱼ) = 0`, where
//!   `m(λ, G) = 1/λ − G / (e^(λG) − 1)` is the mean of the exponential truncated to `[0, G]` (decreasing in λ), by
//!   a safeguarded Newton iteration; σ by a golden-section search on `ln σ` (only readings within 8.5 σ of either
//!   end of the range feel the truncation, so the search costs little).
//!
//! The maximum range R and the band width w are not fitted. Iteration stops when the mean log-likelihood per
//! reading improves by less than `tolerance`, or after `max_iterations`.

use crate::mixture::{Mixture, MixtureParams, SensorParamsError};
use mcl_filter::math::normal_upper_tail;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// One reading and the expected range of its beam at the known pose, metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeamSample {
    /// The reading (clamped to the maximum range by the density).
    pub z: f64,
    /// The expected (ray-cast) range.
    pub g: f64,
}

/// Configuration of the EM fit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmConfig {
    /// At most this many iterations. Default 500.
    pub max_iterations: usize,
    /// Stop when the mean log-likelihood per reading improves by less than this. Default 1e-9.
    pub tolerance: f64,
    /// Lower bound on the fitted σ_hit, metres, so that a few exact readings cannot collapse the Gaussian.
    /// Default 1e-3.
    pub min_sigma_hit: f64,
}

impl Default for EmConfig {
    fn default() -> Self {
        Self { max_iterations: 500, tolerance: 1e-9, min_sigma_hit: 1e-3 }
    }
}

/// The result of an EM fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmFit {
    /// The fitted parameters (w as given; the maximum range is the one given to [`fit_mixture`]).
    pub params: MixtureParams,
    /// Mean log-likelihood per reading: first under the initial parameters, then after each iteration.
    pub log_likelihood: Vec<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the tolerance was reached before the iteration cap.
    pub converged: bool,
}

/// Why an EM fit could not run.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EmError {
    /// No usable sample (every reading NaN or negative, or none given).
    #[error("EM: no usable reading (NaN and negative readings are ignored)")]
    NoSamples,
    /// The initial parameters are invalid.
    #[error("EM: initial parameters: {0}")]
    Initial(#[from] SensorParamsError),
    /// A configuration field is out of range.
    #[error("EM: {field} = {value} is out of range ({expected})")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
}

/// Mean log-likelihood per reading.
fn mean_log_likelihood(m: &Mixture, samples: &[BeamSample]) -> f64 {
    samples.iter().map(|s| m.log_density(s.z, s.g)).sum::<f64>() / samples.len() as f64
}

/// Fits the mixture weights, σ_hit and λ_short to `samples` by EM, starting from `initial` (module
/// documentation). Samples with NaN or negative readings or non-finite expected ranges are ignored.
pub fn fit_mixture(
    samples: &[BeamSample],
    initial: &MixtureParams,
    max_range: f64,
    cfg: &EmConfig,
) -> Result<EmFit, EmError> {
    if cfg.max_iterations == 0 {
        return Err(EmError::Config { field: "max_iterations", value: 0.0, expected: ">= 1" });
    }
    if cfg.tolerance.is_nan() || cfg.tolerance < 0.0 {
        return Err(EmError::Config { field: "tolerance", value: cfg.tolerance, expected: ">= 0" });
    }
    if !(cfg.min_sigma_hit > 0.0 && cfg.min_sigma_hit.is_finite()) {
        return Err(EmError::Config { field: "min_sigma_hit", value: cfg.min_sigma_hit, expected: "> 0" });
    }
    let mut mixture = initial.validate(max_range)?;
    let data: Vec<BeamSample> = samples
        .iter()
        .filter(|s| s.z >= 0.0 && s.g.is_finite())
        .map(|s| BeamSample { z: mixture.clamp_reading(s.z), g: mixture.clamp_expected(s.g) })
        .collect();
    if data.is_empty() {
        return Err(EmError::NoSamples);
    }
    let mut trace = vec![mean_log_likelihood(&mixture, &data)];
    let mut hit_resp = vec![0.0; data.len()];
    let mut short_resp = vec![0.0; data.len()];
    let mut converged = false;
    let mut iterations = 0;
    while iterations < cfg.max_iterations {
        iterations += 1;
        // E-step.
        let mut sums = [0.0f64; 4];
        for (j, s) in data.iter().enumerate() {
            let w = mixture.weighted_components(s.z, s.g);
            let total: f64 = w.iter().sum();
            if total.is_nan() || total <= 0.0 {
                hit_resp[j] = 0.0;
                short_resp[j] = 0.0;
                continue;
            }
            let e = w.map(|v| v / total);
            for (acc, v) in sums.iter_mut().zip(e) {
                *acc += v;
            }
            hit_resp[j] = e[0];
            short_resp[j] = e[1];
        }
        // M-step.
        let old = *mixture.params();
        let total: f64 = sums.iter().sum();
        let weights =
            if total > 0.0 { sums.map(|v| v / total) } else { [old.z_hit, old.z_short, old.z_max, old.z_rand] };
        let sigma_hit = if sums[0] > 0.0 {
            fit_sigma(&data, &hit_resp, old.sigma_hit, max_range, cfg.min_sigma_hit)
        } else {
            old.sigma_hit
        };
        let lambda_short =
            if sums[1] > 0.0 { fit_lambda(&data, &short_resp, old.lambda_short) } else { old.lambda_short };
        let next = MixtureParams {
            z_hit: weights[0],
            z_short: weights[1],
            z_max: weights[2],
            z_rand: weights[3],
            sigma_hit,
            lambda_short,
            ..old
        };
        mixture = next.validate(max_range)?;
        let ll = mean_log_likelihood(&mixture, &data);
        let previous = *trace.last().unwrap_or(&ll);
        trace.push(ll);
        if (ll - previous).abs() < cfg.tolerance {
            converged = true;
            break;
        }
    }
    Ok(EmFit { params: *mixture.params(), log_likelihood: trace, iterations, converged })
}

/// The σ maximising `Σ eⱼ [−ln σ − (zⱼ − gⱼ)² / 2σ² − ln c(gⱼ; σ)]`, `c` the Gaussian's mass on `[0, R]`.
fn fit_sigma(data: &[BeamSample], resp: &[f64], previous: f64, max_range: f64, min_sigma: f64) -> f64 {
    let (mut w, mut sq) = (0.0, 0.0);
    for (s, &e) in data.iter().zip(resp) {
        w += e;
        sq += e * (s.z - s.g) * (s.z - s.g);
    }
    if w.is_nan() || w <= 0.0 {
        return previous;
    }
    let closed = (sq / w).sqrt().max(min_sigma);
    let objective = |sigma: f64| {
        let mut q = -w * sigma.ln() - sq / (2.0 * sigma * sigma);
        let edge = 8.5 * sigma;
        for (s, &e) in data.iter().zip(resp) {
            if e > 0.0 && (s.g <= edge || s.g >= max_range - edge) {
                let mass = 1.0 - normal_upper_tail(s.g / sigma) - normal_upper_tail((max_range - s.g) / sigma);
                q -= e * mass.max(f64::MIN_POSITIVE).ln();
            }
        }
        q
    };
    // Truncation can only shrink the variance of what is observed, so the maximiser lies at or above about the
    // closed form; search ln σ over [closed / 2, 4 · closed].
    let (mut a, mut b) = ((0.5 * closed).max(min_sigma).ln(), (4.0 * closed).max(min_sigma).ln());
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - phi * (b - a), a + phi * (b - a));
    let (mut fc, mut fd) = (objective(c.exp()), objective(d.exp()));
    for _ in 0..60 {
        if fc >= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = objective(c.exp());
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = objective(d.exp());
        }
        if (b - a).abs() < 1e-10 {
            break;
        }
    }
    (0.5 * (a + b)).exp().max(min_sigma)
}

/// Mean of the exponential of rate λ truncated to `[0, G]` and its derivative in λ (minus the variance).
fn truncated_exp_mean(lambda: f64, big_g: f64) -> (f64, f64) {
    let x = lambda * big_g;
    if x < 1e-4 {
        // Series: G/2 − λG²/12 + …, derivative −G²/12.
        return (big_g / 2.0 - lambda * big_g * big_g / 12.0, -big_g * big_g / 12.0);
    }
    if x > 700.0 {
        return (1.0 / lambda, -1.0 / (lambda * lambda));
    }
    let em1 = x.exp_m1();
    let mean = 1.0 / lambda - big_g / em1;
    let deriv = -1.0 / (lambda * lambda) + big_g * big_g * (em1 + 1.0) / (em1 * em1);
    (mean, deriv)
}

/// The λ solving `Σ eⱼ (m(λ, ĝⱼ) − zⱼ) = 0` (module documentation), by Newton steps on `ln λ` kept inside a
/// shrinking bracket.
fn fit_lambda(data: &[BeamSample], resp: &[f64], previous: f64) -> f64 {
    let support = |g: f64| g.max(crate::mixture::MIN_SHORT_RANGE);
    let f = |lambda: f64| {
        let (mut v, mut dv) = (0.0, 0.0);
        for (s, &e) in data.iter().zip(resp) {
            if e > 0.0 {
                let (m, dm) = truncated_exp_mean(lambda, support(s.g));
                v += e * (m - s.z);
                dv += e * dm;
            }
        }
        (v, dv)
    };
    let (mut lo, mut hi) = (1e-6f64, 1e6f64);
    // f is decreasing in λ: f(lo) > 0 > f(hi) brackets the root; outside, the bound is the answer.
    if f(lo).0 <= 0.0 {
        return lo;
    }
    if f(hi).0 >= 0.0 {
        return hi;
    }
    let mut lambda = previous.clamp(lo, hi);
    for _ in 0..100 {
        let (v, dv) = f(lambda);
        if v > 0.0 {
            lo = lambda;
        } else {
            hi = lambda;
        }
        if v == 0.0 || hi / lo < 1.0 + 1e-12 {
            break;
        }
        // Newton step in λ; fall back to bisection in ln λ when it leaves the bracket.
        let step = if dv < 0.0 { lambda - v / dv } else { f64::NAN };
        lambda = if step > lo && step < hi { step } else { (lo * hi).sqrt() };
        if (step - lambda).abs() <= 1e-13 * lambda && (v / dv).abs() <= 1e-12 * lambda {
            break;
        }
    }
    lambda
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncated_exponential_mean_matches_quadrature() {
        for (lambda, g) in [(0.1, 3.0), (2.0, 1.5), (1e-6, 2.0), (5.0, 40.0)] {
            let n = 200_000;
            let h = g / n as f64;
            let (mut mass, mut first) = (0.0, 0.0);
            for k in 0..n {
                let z = (k as f64 + 0.5) * h;
                let p = lambda * (-lambda * z).exp();
                mass += p * h;
                first += z * p * h;
            }
            let (m, _) = truncated_exp_mean(lambda, g);
            assert!((m - first / mass).abs() < 1e-6 * g, "λ {lambda} G {g}: {m} vs {}", first / mass);
        }
    }

    #[test]
    fn bad_configuration_is_an_error() {
        let p = MixtureParams {
            z_hit: 0.7,
            z_short: 0.1,
            z_max: 0.1,
            z_rand: 0.1,
            sigma_hit: 0.2,
            lambda_short: 0.5,
            max_range_width: 0.1,
        };
        let s = [BeamSample { z: 1.0, g: 1.0 }];
        let cfg = EmConfig { max_iterations: 0, ..Default::default() };
        assert!(matches!(fit_mixture(&s, &p, 10.0, &cfg), Err(EmError::Config { field: "max_iterations", .. })));
        assert_eq!(fit_mixture(&[], &p, 10.0, &EmConfig::default()), Err(EmError::NoSamples));
        let nan = [BeamSample { z: f64::NAN, g: 1.0 }];
        assert_eq!(fit_mixture(&nan, &p, 10.0, &EmConfig::default()), Err(EmError::NoSamples));
        let bad = MixtureParams { sigma_hit: -1.0, ..p };
        assert!(matches!(fit_mixture(&s, &bad, 10.0, &EmConfig::default()), Err(EmError::Initial(_))));
    }
}

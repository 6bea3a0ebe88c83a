//! Helpers shared by the integration tests: sampling into vectors, moments, the two-sample Kolmogorov–Smirnov
//! statistic, χ² quantiles, and grid integration of the model's density.

#![allow(dead_code)]

use mcl_filter::{BackwardMotion, MotionModel, ParticleSet, Rng, seeded};
use mcl_geometry::Pose2;
use mcl_motion::{Drive, Odometry, OdometryModel, OdometryParams};

/// A model with the given drive and `alpha1..alpha5`, default noise floors.
pub fn model(drive: Drive, alphas: [f64; 5]) -> OdometryModel {
    let [alpha1, alpha2, alpha3, alpha4, alpha5] = alphas;
    OdometryParams { alpha1, alpha2, alpha3, alpha4, alpha5, drive, ..OdometryParams::default() }
        .validate()
        .expect("test parameters are valid")
}

/// `n` forward samples from `from` through the batched `MotionModel::sample`.
pub fn forward(model: &OdometryModel, action: &Odometry, from: Pose2, n: usize, rng: &mut Rng) -> Vec<Pose2> {
    let mut set = ParticleSet::from_poses(&vec![from; n]);
    model.sample(action, set.poses_mut(), rng);
    (0..n).map(|i| set.pose(i)).collect()
}

/// `n` backward samples from `to` through `MotionModel::sample_backward`.
pub fn backward(model: &OdometryModel, action: &Odometry, to: Pose2, n: usize, seed: u64) -> Vec<Pose2> {
    let mut rng = seeded(seed);
    (0..n).map(|_| model.sample_backward(&to, action, &mut rng)).collect()
}

/// Sample mean and unbiased sample variance.
pub fn mean_var(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    (mean, var)
}

/// Checks that the sample mean and variance of `v` agree with a Gaussian `N(mean, sd²)` within `k` standard errors
/// (the standard error of a sample variance of a normal sample is σ² √(2 / (n − 1))).
pub fn assert_gaussian_moments(name: &str, v: &[f64], mean: f64, sd: f64, k: f64) {
    let n = v.len() as f64;
    let (m, var) = mean_var(v);
    let se_mean = sd / n.sqrt();
    let se_var = sd * sd * (2.0 / (n - 1.0)).sqrt();
    assert!((m - mean).abs() < k * se_mean, "{name}: mean {m}, expected {mean} ± {}", k * se_mean);
    assert!((var - sd * sd).abs() < k * se_var, "{name}: variance {var}, expected {} ± {}", sd * sd, k * se_var);
}

/// The two-sample Kolmogorov–Smirnov statistic `sup |F_a − F_b|`.
pub fn ks_statistic(a: &[f64], b: &[f64]) -> f64 {
    let mut a = a.to_vec();
    let mut b = b.to_vec();
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j, mut d) = (0usize, 0usize, 0.0f64);
    while i < a.len() && j < b.len() {
        let v = a[i].min(b[j]);
        while i < a.len() && a[i] <= v {
            i += 1;
        }
        while j < b.len() && b[j] <= v {
            j += 1;
        }
        d = d.max((i as f64 / na - j as f64 / nb).abs());
    }
    d
}

/// The critical value of the two-sample KS statistic at significance `alpha` (asymptotic Kolmogorov law).
pub fn ks_critical(na: usize, nb: usize, alpha: f64) -> f64 {
    let c = (-0.5 * (alpha / 2.0).ln()).sqrt();
    c * ((na + nb) as f64 / (na as f64 * nb as f64)).sqrt()
}

/// The χ² quantile with `dof` degrees of freedom at `z` standard normal deviations (Wilson–Hilferty).
pub fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Pearson's χ² of observed against expected counts over bins, after merging every bin expected below 5 into one
/// pooled bin together with `overflow_observed` samples that fell outside every bin. Returns (χ², dof).
pub fn pearson_chi2(observed: &[f64], expected: &[f64], overflow_observed: f64, n_total: f64) -> (f64, f64) {
    let mut chi2 = 0.0;
    let mut n_bins = 0usize;
    let (mut pool_o, mut pool_e) = (overflow_observed, n_total - expected.iter().sum::<f64>());
    for (&o, &e) in observed.iter().zip(expected) {
        if e >= 5.0 {
            chi2 += (o - e) * (o - e) / e;
            n_bins += 1;
        } else {
            pool_o += o;
            pool_e += e;
        }
    }
    if pool_e >= 5.0 {
        chi2 += (pool_o - pool_e) * (pool_o - pool_e) / pool_e;
        n_bins += 1;
    }
    (chi2, (n_bins - 1) as f64)
}

/// Midpoint-rule nodes of `[lo, hi]` with `n` cells: (node, weight) pairs.
pub fn midpoints(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = (f64, f64)> {
    let h = (hi - lo) / n as f64;
    (0..n).map(move |i| (lo + (i as f64 + 0.5) * h, h))
}

//! EM fitting of the beam mixture (Probabilistic Robotics table 6.2): recovery of the parameters that generated
//! the readings, monotone log-likelihood, and the full path from simulated office scans at known poses.

mod range_common;

use mcl_filter::Rng;
use mcl_sensors::{BeamModelParams, BeamSample, EmConfig, MixtureParams, ScanGeometry, fit_mixture};
use rand::RngExt;
use range_common::*;

fn truth() -> MixtureParams {
    MixtureParams {
        z_hit: 0.7,
        z_short: 0.15,
        z_max: 0.05,
        z_rand: 0.1,
        sigma_hit: 0.15,
        lambda_short: 0.8,
        max_range_width: 0.1,
    }
}

/// The maximum range of the generated readings, metres.
const MAX_RANGE: f64 = 12.0;

/// A crude start, as the article's "crude initial model": equal weights, wide Gaussian, slow exponential.
fn crude(p: &MixtureParams) -> MixtureParams {
    MixtureParams { z_hit: 0.25, z_short: 0.25, z_max: 0.25, z_rand: 0.25, sigma_hit: 0.5, lambda_short: 0.2, ..*p }
}

fn draw(p: &MixtureParams, n: usize, rng: &mut Rng) -> Vec<BeamSample> {
    let m = p.validate(MAX_RANGE).unwrap();
    (0..n)
        .map(|_| {
            let g = 0.5 + 11.0 * rng.random::<f64>();
            BeamSample { z: m.sample(g, rng), g }
        })
        .collect()
}

/// Checks a fit against the generating parameters with tolerances of `k` standard errors: binomial for the
/// weights, `σ / √(2 n z_hit)` for σ_hit and `λ / √(n z_short)` for λ_short (the errors of the fully observed
/// problem; EM's are larger where components overlap, which `k` absorbs).
fn check_fit(fit: &MixtureParams, truth: &MixtureParams, n: usize, k: f64) {
    let n = n as f64;
    for (name, got, want) in [
        ("z_hit", fit.z_hit, truth.z_hit),
        ("z_short", fit.z_short, truth.z_short),
        ("z_max", fit.z_max, truth.z_max),
        ("z_rand", fit.z_rand, truth.z_rand),
    ] {
        let se = (want * (1.0 - want) / n).sqrt();
        assert!((got - want).abs() <= k * se, "{name}: fitted {got:.4}, true {want}, tolerance {:.4}", k * se);
    }
    let se = truth.sigma_hit / (2.0 * n * truth.z_hit).sqrt();
    assert!((fit.sigma_hit - truth.sigma_hit).abs() <= k * se, "sigma_hit {} vs {}", fit.sigma_hit, truth.sigma_hit);
    let se = truth.lambda_short / (n * truth.z_short).sqrt();
    assert!(
        (fit.lambda_short - truth.lambda_short).abs() <= k * se,
        "lambda_short {} vs {} (tolerance {})",
        fit.lambda_short,
        truth.lambda_short,
        k * se
    );
}

#[test]
fn em_recovers_the_generating_parameters() {
    let mut rng = rng(1);
    let n = if heavy() { 400_000 } else { 60_000 };
    for truth in [
        truth(),
        MixtureParams {
            z_hit: 0.5,
            z_short: 0.3,
            z_max: 0.15,
            z_rand: 0.05,
            sigma_hit: 0.05,
            lambda_short: 2.0,
            ..truth()
        },
    ] {
        let samples = draw(&truth, n, &mut rng);
        let fit = fit_mixture(&samples, &crude(&truth), MAX_RANGE, &EmConfig::default()).unwrap();
        println!("EM on {n} draws: {:?} after {} iterations (converged {})", fit.params, fit.iterations, fit.converged);
        assert!(fit.converged);
        check_fit(&fit.params, &truth, n, 5.0);
        // Each iteration raises the mean log-likelihood (up to rounding).
        for w in fit.log_likelihood.windows(2) {
            assert!(w[1] >= w[0] - 1e-12, "{:?}", fit.log_likelihood);
        }
        assert_eq!(fit.log_likelihood.len(), fit.iterations + 1);
    }
}

#[test]
fn iteration_cap_and_tolerance_are_honoured() {
    let mut rng = rng(2);
    let samples = draw(&truth(), 5000, &mut rng);
    let fit = fit_mixture(&samples, &crude(&truth()), MAX_RANGE, &EmConfig { max_iterations: 3, ..Default::default() })
        .unwrap();
    assert_eq!((fit.iterations, fit.converged, fit.log_likelihood.len()), (3, false, 4));
    let loose = fit_mixture(&samples, &crude(&truth()), MAX_RANGE, &EmConfig { tolerance: 1e-2, ..Default::default() })
        .unwrap();
    let tight = fit_mixture(&samples, &crude(&truth()), MAX_RANGE, &EmConfig::default()).unwrap();
    assert!(loose.converged && tight.converged && loose.iterations < tight.iterations);
    let last = loose.log_likelihood.len() - 1;
    assert!((loose.log_likelihood[last] - loose.log_likelihood[last - 1]).abs() < 1e-2);
}

#[test]
fn em_recovers_parameters_from_simulated_office_scans() {
    // The full path: scans simulated in the office at known poses, (z, g) pairs from the model's ray casting.
    let map = office();
    let sim_params = BeamModelParams {
        mixture: MixtureParams {
            z_hit: 0.75,
            z_short: 0.1,
            z_max: 0.05,
            z_rand: 0.1,
            sigma_hit: 0.1,
            lambda_short: 0.5,
            max_range_width: 0.1,
        },
        laser_max_range: 20.0,
        max_beams: 181,
        ..Default::default()
    };
    let model = sim_params.validate(&map).unwrap();
    let mut rng = rng(3);
    let geometry = ScanGeometry::front_180(181);
    let mut samples = Vec::new();
    let n_scans = if heavy() { 1000 } else { 300 };
    for pose in free_poses(&map, n_scans, 4) {
        let scan = model.simulate(&pose, &geometry, &mut rng);
        model.beam_samples(&scan, &pose, &mut samples);
    }
    assert_eq!(samples.len(), n_scans * 181);
    let start = MixtureParams {
        z_hit: 0.4,
        z_short: 0.2,
        z_max: 0.2,
        z_rand: 0.2,
        sigma_hit: 0.5,
        lambda_short: 0.1,
        ..sim_params.mixture
    };
    let fit = fit_mixture(&samples, &start, sim_params.laser_max_range, &EmConfig::default()).unwrap();
    println!("EM on {} simulated office beams: {:?}", samples.len(), fit.params);
    // Beams of one scan share a pose, so they are not independent draws of g; the tolerance is widened to 6.
    check_fit(&fit.params, &sim_params.mixture, samples.len(), 6.0);
    // The fitted parameters plug back into a model.
    assert!(BeamModelParams { mixture: fit.params, ..sim_params }.validate(&map).is_ok());
}

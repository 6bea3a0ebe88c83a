//! Training of learned dual samplers: synthetic training sets are deterministic for any number of threads,
//! importance-sampled sets weight uniform poses by the likelihood of real-like readings, and the `LearnedDual`
//! adaptor declines unusable scans and reports a density that integrates to one.

mod common;

use common::{SimpleLaser, build_grid, near, uniform_near_fraction};
use mcl_density_tree::{PoseSampler, sample_in_box};
use mcl_filter::{DualSampler, Poses, SensorModel, seeded};
use mcl_geometry::{BlockMask, Pose2, RayCastConfig};
use mcl_sensors::learned::{pose_bounds, uniform_free_pose};
use mcl_sensors::{
    ArticleFeatures, ImportanceConfig, LearnedDual, LearnedDualError, RangeScan, RobustFeatureConfig, SyntheticConfig,
    free_space_of, importance_training_set, synthetic_training_set,
};

#[test]
fn synthetic_training_is_deterministic_for_any_number_of_threads() {
    let map = mcl_maps::office();
    let free = free_space_of(&map).unwrap();
    let laser = SimpleLaser::new(&map, 60, 30.0);
    let config = SyntheticConfig { scans: 5_000, seed: 12 };
    let run = |threads: usize, config: &SyntheticConfig| {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
            synthetic_training_set(&ArticleFeatures, &free, |x, rng| laser.simulate(x, rng), config).unwrap()
        })
    };
    let mut one = run(1, &config);
    let mut two = run(2, &config);
    assert_eq!(one.len(), 5_000);
    assert_eq!(one.report.readings, 5_000);
    // Timings differ; everything else is identical.
    one.report.seconds = 0.0;
    two.report.seconds = 0.0;
    assert_eq!(one, two);
    let other = run(2, &SyntheticConfig { seed: 13, ..config });
    assert_ne!(one.get(0).1, other.get(0).1);
    // Every pose is free, every weight one, and the features are those of a scan simulated at the pose.
    for i in 0..one.len() {
        let (f, x, w) = one.get(i);
        assert!(free.contains(x.x, x.y));
        assert_eq!(w, 1.0);
        assert!(f[0] >= 0.0 && f[1].abs() <= std::f64::consts::PI && (f[2] > 0.0 || f[2].is_nan()));
    }
    assert!(
        synthetic_training_set(
            &ArticleFeatures,
            &free,
            |x, rng| laser.simulate(x, rng),
            &SyntheticConfig { scans: 0, seed: 0 }
        )
        .is_err()
    );
}

/// A toy range likelihood: per beam a Gaussian of σ = 0.3 m around the ray-cast range, mixed with a 10% uniform
/// over [0, 30 m]; no-returns compare with 30 m.
struct ToyLaser {
    mask: BlockMask,
}

impl SensorModel for ToyLaser {
    type Reading = RangeScan;
    type Prepared = RangeScan;

    fn prepare(&self, reading: &RangeScan) -> RangeScan {
        reading.clone()
    }

    fn log_likelihoods(&self, scan: &RangeScan, poses: Poses<'_>, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            let x = poses.get(i);
            let mut l = 0.0;
            for (b, &r) in scan.ranges.iter().enumerate() {
                let g = self.mask.cast(x.position(), x.theta + scan.angle(b), 30.0);
                let z = r.min(30.0);
                let gauss = (-0.5 * ((z - g) / 0.3f64).powi(2)).exp() / (0.3 * (2.0 * std::f64::consts::PI).sqrt());
                l += (0.9 * gauss + 0.1 / 30.0).ln();
            }
            *o = l;
        }
    }
}

#[test]
fn importance_sampled_training_weights_poses_by_the_likelihood() {
    let map = mcl_maps::office();
    let free = free_space_of(&map).unwrap();
    let laser = SimpleLaser::new(&map, 20, 30.0);
    let model = ToyLaser { mask: map.block_mask(&RayCastConfig::default()) };
    let mut rng = seeded(21);
    let truths: Vec<Pose2> = (0..40).map(|_| uniform_free_pose(&free, &mut rng)).collect();
    let readings: Vec<RangeScan> = truths.iter().map(|t| laser.simulate(t, &mut rng)).collect();
    let config = ImportanceConfig { poses_per_reading: 4000, min_relative_weight: 1e-9, seed: 3 };
    let set = importance_training_set(&ArticleFeatures, &free, &model, &readings, &config).unwrap();
    assert_eq!(set.report.readings, 40);
    // The tuples of one reading share its features; weights per reading sum to one, and the weighted fraction of
    // poses near the (unknown to training) true pose is far above the uniform fraction.
    let mut i = 0;
    let (mut near_weight, mut uniform) = (0.0, 0.0);
    for (reading, truth) in readings.iter().zip(&truths) {
        let mut f = [0.0; 3];
        mcl_sensors::ScanFeatures::compute(&ArticleFeatures, reading, &mut f);
        let mut total = 0.0;
        while i < set.len() && set.get(i).0.iter().zip(&f).all(|(a, b)| a == b || (a.is_nan() && b.is_nan())) {
            let (_, x, w) = set.get(i);
            total += w;
            if near(&x, truth) {
                near_weight += w;
            }
            i += 1;
        }
        assert!((total - 1.0).abs() < 1e-9, "weights of one reading sum to {total}");
        uniform += uniform_near_fraction(&free, truth);
    }
    assert_eq!(i, set.len());
    // Averaged over the readings.
    let (near_weight, uniform) = (near_weight / 40.0, uniform / 40.0);
    assert!(near_weight > 50.0 * uniform, "weighted near fraction {near_weight}, uniform {uniform}");
    // The set trains a sampler like any other.
    let sampler = build_grid(&set, &map);
    assert!(sampler.stats().input.accepted as usize == set.len());
    // Configuration errors name the field.
    for bad in
        [ImportanceConfig { poses_per_reading: 0, ..config }, ImportanceConfig { min_relative_weight: 1.0, ..config }]
    {
        let err = importance_training_set(&ArticleFeatures, &free, &model, &readings, &bad).unwrap_err();
        assert!(matches!(err, LearnedDualError::Config { .. }), "{err}");
    }
}

#[test]
fn learned_dual_declines_unusable_scans_and_its_density_integrates_to_one() {
    let map = mcl_maps::office();
    let free = free_space_of(&map).unwrap();
    let laser = SimpleLaser::new(&map, 60, 30.0);
    let set = synthetic_training_set(
        &ArticleFeatures,
        &free,
        |x, rng| laser.simulate(x, rng),
        &SyntheticConfig { scans: 30_000, seed: 2 },
    )
    .unwrap();
    let dual = LearnedDual::new(ArticleFeatures, build_grid(&set, &map), 0).unwrap();
    let mut rng = seeded(4);
    let truth = uniform_free_pose(&free, &mut rng);
    let scan = laser.simulate(&truth, &mut rng);
    // A NaN range, a negative range and an all-no-return scan propose nothing; the reason is reported.
    let mut bad = scan.clone();
    bad.ranges[3] = f64::NAN;
    assert!(dual.prepare(&bad).is_none());
    assert!(matches!(dual.try_prepare(&bad), Err(LearnedDualError::Scan(_))));
    bad.ranges[3] = -1.0;
    assert!(dual.prepare(&bad).is_none());
    let mut blind = scan.clone();
    blind.ranges.iter_mut().for_each(|r| *r = f64::INFINITY);
    assert!(matches!(dual.try_prepare(&blind), Err(LearnedDualError::Features(_))));
    // The robust features still place an all-no-return scan (everything far).
    let robust = RobustFeatureConfig::default().validate().unwrap();
    let rset = synthetic_training_set(
        &robust,
        &free,
        |x, rng| laser.simulate(x, rng),
        &SyntheticConfig { scans: 10_000, seed: 2 },
    )
    .unwrap();
    let rdual = LearnedDual::new(robust, build_grid(&rset, &map), 0).unwrap();
    assert!(rdual.prepare(&blind).is_some());

    // ∫ q̄ = E_{x ~ U(bounds)}[q̄(x)] · V, by Monte Carlo over the pose box (6σ bound from the sample itself).
    let p = dual.prepare(&scan).unwrap();
    let bounds = pose_bounds(&map);
    let n = 200_000;
    let values: Vec<f64> = (0..n)
        .map(|_| {
            let b = sample_in_box(&bounds, &mut rng);
            dual.log_density(&p, &Pose2::new(b[0], b[1], b[2])).unwrap().exp() * bounds.volume()
        })
        .collect();
    let mean = values.iter().sum::<f64>() / n as f64;
    let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    assert!((mean - 1.0).abs() < 6.0 * sd / (n as f64).sqrt() + 1e-3, "∫ q̄ ≈ {mean} (sd {sd})");
    // Draws have a positive density, the one the sampler's own query gives.
    for _ in 0..1000 {
        let x = dual.sample(&p, &mut rng);
        assert!(dual.log_density(&p, &x).unwrap().is_finite());
        assert_eq!(dual.log_density(&p, &x), Some(dual.sampler().log_density_prepared(p.query(), &x)));
    }
}

#[test]
fn the_beam_models_simulator_trains_a_sampler() {
    // The beam model's own simulator (nav2-like defaults: z_short 0.1, z_max 0.05, z_rand 0.05, σ 0.2 m, 100 m)
    // drives training through the same closure; its parameters give the sensor fingerprint.
    let map = mcl_maps::office();
    let free = free_space_of(&map).unwrap();
    let params = mcl_sensors::BeamModelParams::default();
    let model = params.validate(&map).unwrap();
    let geometry = mcl_sensors::ScanGeometry::front_180(60);
    let features = RobustFeatureConfig::default().validate().unwrap();
    let simulate = |x: &Pose2, rng: &mut mcl_filter::Rng| model.simulate(x, &geometry, rng);
    let set = synthetic_training_set(&features, &free, simulate, &SyntheticConfig { scans: 50_000, seed: 5 }).unwrap();
    let fp = mcl_sensors::beam_model_fingerprint(&params, &geometry);
    let other = mcl_sensors::BeamModelParams {
        mixture: mcl_sensors::MixtureParams { sigma_hit: 0.1, ..params.mixture },
        ..params
    };
    assert_ne!(fp, mcl_sensors::beam_model_fingerprint(&other, &geometry));
    let dual = LearnedDual::new(features, build_grid(&set, &map), fp).unwrap();
    let mut rng = seeded(6);
    let cases: Vec<_> = (0..100)
        .map(|_| {
            let t = uniform_free_pose(&free, &mut rng);
            (model.simulate(&t, &geometry, &mut rng), t)
        })
        .collect();
    let e = common::enrichment(&dual, &free, &cases, 500, &mut rng);
    println!("office, beam-model training, robust features, 5e4 scans: {}", e.summary());
    // Even this noisy laser and a small training set do much better than uniform.
    assert!(e.mean() > 3.0, "{}", e.summary());
}

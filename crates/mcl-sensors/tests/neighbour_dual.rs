//! Training, saving and loading the nearest-neighbour dual sampler on the office map: the training scans have the
//! beams (and so the features) that `Subsampled` takes from a real scan, training does not depend on the thread
//! count, a saved file loads back to the same sampler and is refused for another map or another training
//! configuration, bad configurations are errors, and dual samples concentrate near the pose of a simulated scan
//! with an exact density of what is drawn.

use mcl_density_tree::{FingerprintKind, PersistError, PoseSampler};
use mcl_filter::{DualSampler, seeded};
use mcl_geometry::{Occupancy, Pose2, RayCastConfig, RayFan};
use mcl_sensors::learned::uniform_free_pose;
use mcl_sensors::{
    LearnedDualError, NeighbourDualConfig, RangeScan, ScanFeatures, ScanGeometry, TrainingScanner, free_space_of,
    load_neighbour_dual, train_neighbour_dual,
};

/// A laser like the CSAIL one: 361 beams over 180°, 30 m here (the office is small).
fn config(scans: usize, seed: u64) -> NeighbourDualConfig {
    let mut c = NeighbourDualConfig::new(ScanGeometry::front_180(361), 30.0, seed);
    c.scans = scans;
    c
}

#[test]
fn training_scans_have_the_beams_real_scans_are_subsampled_to() {
    let mut c = config(10, 1);
    c.laser.sigma = 0.0;
    same_features_as_full_casts(&c, true);
    // With a no-return range the rays are cast only that far, and the features do not change.
    c.features.no_return_range = 4.0;
    same_features_as_full_casts(&c, false);
}

/// Simulated scans give the features of noise-free casts of every beam of the real laser (to 30 m), and with
/// `same_scan` the very scan `Subsampled` makes of them.
fn same_features_as_full_casts(c: &NeighbourDualConfig, same_scan: bool) {
    let map = mcl_maps::office();
    let mut c = c.clone();
    c.geometry = c.geometry.with_sensor(Pose2::new(0.12, -0.03, 0.02));
    let scanner = TrainingScanner::new(&map, &c).unwrap();
    let features = c.feature_map().unwrap();
    assert_eq!(c.used_beams().len(), 60);
    let free = free_space_of(&map).unwrap();
    let mut rng = seeded(3);
    // A noise-free "real" scan of all 361 beams, cast with the same rule (occupied cells block).
    let mask = map.block_mask(&RayCastConfig { unknown_blocks: false, outside_blocks: false });
    let g = c.geometry;
    let fan = RayFan::new(&(0..g.n_beams).map(|i| g.angle(i)).collect::<Vec<_>>());
    for _ in 0..50 {
        let x = uniform_free_pose(&free, &mut rng);
        let mut ranges = vec![0.0; g.n_beams];
        mask.cast_fan(&x.compose(&g.sensor_in_robot), &fan, 30.0, &mut ranges);
        let real = RangeScan {
            angle_min: g.angle_min,
            angle_increment: g.angle_increment,
            max_range: 30.0,
            sensor_in_robot: g.sensor_in_robot,
            ranges,
        };
        let simulated = scanner.simulate(&x, &mut rng);
        if same_scan {
            assert_eq!(features.subsample(&real), simulated);
        }
        let (mut a, mut b) = (vec![0.0; features.dim()], vec![0.0; features.dim()]);
        features.compute(&real, &mut a);
        features.compute(&simulated, &mut b);
        assert_eq!(a, b);
    }
}

#[test]
fn training_does_not_depend_on_the_thread_count() {
    let map = mcl_maps::office();
    let c = config(20_000, 2);
    let train = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| train_neighbour_dual(&map, &c).unwrap().0)
    };
    assert!(train(1) == train(2));
}

#[test]
fn dual_samples_concentrate_near_the_pose_with_an_exact_density() {
    let map = mcl_maps::office();
    let c = config(60_000, 3);
    let (dual, report) = train_neighbour_dual(&map, &c).unwrap();
    assert_eq!(report.scans, 60_000);
    assert_eq!(dual.sampler().config().scales[0].neighbours, 60, "k = scans / 1000");
    let free = free_space_of(&map).unwrap();
    let scanner = TrainingScanner::new(&map, &c).unwrap();
    let mut rng = seeded(4);
    let mut near = 0;
    for _ in 0..50 {
        let truth = uniform_free_pose(&free, &mut rng);
        let p = dual.prepare(&scanner.simulate(&truth, &mut rng)).expect("a usable scan");
        for _ in 0..100 {
            let x = dual.sample(&p, &mut rng);
            assert!(free.contains(x.x, x.y));
            let l = dual.log_density(&p, &x).unwrap();
            assert!(l.is_finite());
            assert_eq!(l.to_bits(), dual.sampler().log_density_prepared(p.query(), &x).to_bits());
            near += usize::from(x.position().distance(truth.position()) < 0.5);
        }
    }
    // Uniform sampling puts about 0.2% of the draws within 0.5 m (385 m² of free space); the office's rooms look
    // alike and its plan has a symmetric twin of every pose, so even good features leave most draws elsewhere.
    // Seeds 3 to 6 put 164 to 210 of the 5000 draws there.
    assert!(near >= 100, "{near} of 5000 draws within 0.5 m");
    // A scan without beams has NaN features: no dual samples.
    let empty = RangeScan { ranges: vec![], ..scanner.simulate(&Pose2::new(5.0, 5.0, 0.0), &mut rng) };
    assert!(dual.prepare(&empty).is_none());
}

#[test]
fn files_load_back_and_are_refused_for_another_map_or_training() {
    let map = mcl_maps::office();
    let c = config(20_000, 5);
    let (dual, _) = train_neighbour_dual(&map, &c).unwrap();
    let mut file = Vec::new();
    dual.save(&mut file, &map).unwrap();
    let back = load_neighbour_dual(&file[..], &map, &c).unwrap();
    assert!(back == dual);
    let free = free_space_of(&map).unwrap();
    let scanner = TrainingScanner::new(&map, &c).unwrap();
    let mut rng = seeded(6);
    let scan = scanner.simulate(&uniform_free_pose(&free, &mut rng), &mut rng);
    let (pa, pb) = (dual.prepare(&scan).unwrap(), back.prepare(&scan).unwrap());
    let (mut r1, mut r2) = (seeded(7), seeded(7));
    for _ in 0..100 {
        let (a, b) = (dual.sample(&pa, &mut r1), back.sample(&pb, &mut r2));
        assert_eq!(a, b);
        assert_eq!(dual.log_density(&pa, &a), back.log_density(&pb, &b));
    }
    // Another map: one free cell made occupied.
    let mut other = map.clone();
    let (ix, iy) = (0..other.width())
        .flat_map(|ix| (0..other.height()).map(move |iy| (ix, iy)))
        .find(|&c| other[c] == Occupancy::Free)
        .unwrap();
    other[(ix, iy)] = Occupancy::Occupied;
    match load_neighbour_dual(&file[..], &other, &c) {
        Err(LearnedDualError::Persist(PersistError::FingerprintMismatch { which: FingerprintKind::Map, .. })) => {}
        r => panic!("expected a map fingerprint mismatch, got {:?}", r.err()),
    }
    // Another training: each of these changes the sensor/feature fingerprint.
    let mut changes: Vec<NeighbourDualConfig> = Vec::new();
    changes.push(NeighbourDualConfig { seed: 6, ..c.clone() });
    changes.push(NeighbourDualConfig { beams: 90, ..c.clone() });
    changes.push(NeighbourDualConfig { feature_cap: 0.1, ..c.clone() });
    let mut laser = c.clone();
    laser.laser.sigma = 0.05;
    changes.push(laser);
    let mut features = c.clone();
    features.features.sectors = 6;
    changes.push(features);
    let mut mount = c.clone();
    mount.geometry = mount.geometry.with_sensor(Pose2::new(0.2, 0.0, 0.0));
    changes.push(mount);
    for (k, other) in changes.iter().enumerate() {
        match load_neighbour_dual(&file[..], &map, other) {
            Err(LearnedDualError::Persist(PersistError::FingerprintMismatch {
                which: FingerprintKind::Features,
                ..
            })) => {}
            r => panic!("change {k}: expected a sensor/feature fingerprint mismatch, got {:?}", r.err()),
        }
    }
    // The mounting read from a log varies in its last digits between logs of one robot: still the same laser.
    let mut jitter = c.clone();
    jitter.geometry = jitter.geometry.with_sensor(Pose2::new(1e-6, -1e-6, 1e-7));
    assert!(load_neighbour_dual(&file[..], &map, &jitter).is_ok());
    // Truncated files are errors.
    for len in [0, 10, 45, file.len() / 2, file.len() - 1] {
        assert!(load_neighbour_dual(&file[..len], &map, &c).is_err(), "a file cut at {len} bytes was accepted");
    }
}

#[test]
fn bad_configurations_are_refused() {
    let map = mcl_maps::office();
    let base = config(1000, 1);
    let mut cases: Vec<(&str, NeighbourDualConfig)> = vec![
        ("scans", NeighbourDualConfig { scans: 0, ..base.clone() }),
        ("neighbour_fraction", NeighbourDualConfig { neighbour_fraction: 0.0, ..base.clone() }),
        ("beams", NeighbourDualConfig { beams: 1, ..base.clone() }),
    ];
    let mut c = base.clone();
    c.laser.sigma = -1.0;
    cases.push(("laser.sigma", c));
    let mut c = base.clone();
    c.laser.p_short = 0.7;
    c.laser.p_no_return = 0.7;
    cases.push(("laser.p_short + laser.p_no_return", c));
    let mut c = base.clone();
    c.laser.max_range = f64::NAN;
    cases.push(("laser.max_range", c));
    let mut c = base.clone();
    c.features.quantiles = vec![1.5];
    cases.push(("quantiles", c));
    let mut c = base.clone();
    c.geometry.angle_increment = f64::INFINITY;
    cases.push(("geometry", c));
    for (field, c) in cases {
        match train_neighbour_dual(&map, &c) {
            Err(LearnedDualError::Config { field: f, .. }) => assert_eq!(f, field),
            r => panic!("{field}: expected a configuration error, got {:?}", r.err()),
        }
    }
    let mut c = base;
    c.scales[0].half_width = 0.0;
    assert!(matches!(train_neighbour_dual(&map, &c), Err(LearnedDualError::Sampler(_))));
}

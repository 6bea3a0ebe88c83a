//! Saving and loading learned dual samplers: a round trip gives an identical sampler (the same draws for the same
//! seed), and a file for another map, another feature map or other sensor parameters is refused with an error
//! that says which fingerprint differs.

mod common;

use common::{SimpleLaser, build_grid, build_pool};
use mcl_density_tree::{FingerprintKind, LearnedSampler, PersistError, PoolSampler};
use mcl_filter::{DualSampler, seeded};
use mcl_geometry::Pose2;
use mcl_sensors::learned::uniform_free_pose;
use mcl_sensors::{
    ArticleFeatures, LearnedDual, LearnedDualError, RobustFeatureConfig, SyntheticConfig, free_space_of,
    synthetic_training_set,
};

fn trained() -> (mcl_geometry::OccupancyGrid, SimpleLaser, mcl_sensors::TrainingSet) {
    let map = mcl_maps::office();
    let free = free_space_of(&map).unwrap();
    let laser = SimpleLaser::new(&map, 60, 30.0);
    let set = synthetic_training_set(
        &ArticleFeatures,
        &free,
        |x, rng| laser.simulate(x, rng),
        &SyntheticConfig { scans: 20_000, seed: 4 },
    )
    .unwrap();
    (map, laser, set)
}

fn draws<D: DualSampler<Reading = mcl_sensors::RangeScan>>(
    dual: &D,
    scan: &mcl_sensors::RangeScan,
) -> Vec<(Pose2, f64)> {
    let p = dual.prepare(scan).unwrap();
    let mut rng = seeded(5);
    (0..200)
        .map(|_| {
            let x = dual.sample(&p, &mut rng);
            (x, dual.log_density(&p, &x).unwrap())
        })
        .collect()
}

#[test]
fn round_trip_gives_an_identical_sampler_and_other_maps_are_refused() {
    let (map, laser, set) = trained();
    let dual = LearnedDual::new(ArticleFeatures, build_grid(&set, &map), laser.fingerprint()).unwrap();
    let mut file = Vec::new();
    dual.save(&mut file, &map).unwrap();
    let loaded: LearnedDual<ArticleFeatures, LearnedSampler> =
        LearnedDual::load(&file[..], ArticleFeatures, laser.fingerprint(), &map).unwrap();
    assert_eq!(loaded, dual);
    let free = free_space_of(&map).unwrap();
    let mut rng = seeded(8);
    for _ in 0..5 {
        let scan = laser.simulate(&uniform_free_pose(&free, &mut rng), &mut rng);
        assert_eq!(draws(&loaded, &scan), draws(&dual, &scan));
    }

    // Another map.
    let museum = mcl_maps::museum();
    let err =
        LearnedDual::<ArticleFeatures, LearnedSampler>::load(&file[..], ArticleFeatures, laser.fingerprint(), &museum)
            .unwrap_err();
    assert!(
        matches!(err, LearnedDualError::Persist(PersistError::FingerprintMismatch { which: FingerprintKind::Map, .. })),
        "{err}"
    );
    let message = err.to_string();
    assert!(message.contains("map fingerprint"), "{message}");
    println!("refused: {message}");
    // An edited map (one cell changed) is another map too.
    let mut edited = map.clone();
    edited.data_mut()[0] = mcl_geometry::Occupancy::Free;
    assert!(LearnedDual::<ArticleFeatures, LearnedSampler>::load(&file[..], ArticleFeatures, 1, &edited).is_err());

    // Other features or other sensor parameters.
    let robust = RobustFeatureConfig::default().validate().unwrap();
    let err = LearnedDual::<_, LearnedSampler>::load(&file[..], robust, laser.fingerprint(), &map).unwrap_err();
    assert!(
        matches!(
            err,
            LearnedDualError::Persist(PersistError::FingerprintMismatch { which: FingerprintKind::Features, .. })
        ),
        "{err}"
    );
    let err =
        LearnedDual::<_, LearnedSampler>::load(&file[..], ArticleFeatures, laser.fingerprint() ^ 1, &map).unwrap_err();
    assert!(matches!(err, LearnedDualError::Persist(PersistError::FingerprintMismatch { .. })), "{err}");
    // A truncated file.
    let err =
        LearnedDual::<_, LearnedSampler>::load(&file[..file.len() / 2], ArticleFeatures, laser.fingerprint(), &map)
            .unwrap_err();
    assert!(matches!(err, LearnedDualError::Persist(PersistError::Truncated { .. })), "{err}");
}

#[test]
fn pool_samplers_round_trip_through_files() {
    let (map, laser, set) = trained();
    let dual = LearnedDual::new(ArticleFeatures, build_pool(&set, &map, 300), laser.fingerprint()).unwrap();
    let dir = tempfile::Builder::new().prefix("mcl-sensors-persist-").tempdir().unwrap();
    let path = dir.path().join("office.tree");
    let mut bytes = Vec::new();
    dual.save(&mut bytes, &map).unwrap();
    std::fs::write(&path, bytes).unwrap();
    let loaded: LearnedDual<ArticleFeatures, PoolSampler> =
        LearnedDual::load_from_path(&path, ArticleFeatures, laser.fingerprint(), &map).unwrap();
    let free = free_space_of(&map).unwrap();
    let mut rng = seeded(9);
    let scan = laser.simulate(&uniform_free_pose(&free, &mut rng), &mut rng);
    assert_eq!(draws(&loaded, &scan), draws(&dual, &scan));
    let missing = LearnedDual::<ArticleFeatures, PoolSampler>::load_from_path(
        &dir.path().join("missing.tree"),
        ArticleFeatures,
        laser.fingerprint(),
        &map,
    )
    .unwrap_err();
    assert!(missing.to_string().contains("missing.tree"), "{missing}");
    dir.close().unwrap();
}

#[test]
fn a_sampler_for_other_features_is_refused_at_construction() {
    let (map, laser, set) = trained();
    let rich = RobustFeatureConfig::rich().validate().unwrap();
    let err = LearnedDual::new(rich, build_grid(&set, &map), laser.fingerprint()).unwrap_err();
    assert!(matches!(err, LearnedDualError::Dimension { features: 11, sampler: 3 }), "{err}");
}

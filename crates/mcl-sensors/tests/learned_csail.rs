//! Acceptance test of issue 5 on real data: a sampler learned from synthetic scans of the CSAIL map (60 beams over
//! 180°, 3 × 10⁵ training scans; 10⁶ with `MCL_HEAVY_TESTS=1`), queried with the 406 real CSAIL scans whose
//! corrected pose is known, puts dual samples within 0.5 m and 30° of the true pose at least 20× as often as
//! uniform sampling over the free space, on average over the scans. Reports the mean and median enrichment and
//! the fraction of scans that get any sample near the truth, for the article's features and the robust ones
//! (grid samplers), and for the rich set with nearest-neighbour pools; also build time and memory (the target: at
//! most 20 MB). Run with `--nocapture` to see the figures.
//!
//! The training laser is the tests' simple simulator with the real sensor's 81.83 m range: σ = 5 cm, 3%
//! no-returns, 3% unexpected short readings. The real scans (361 beams) are subsampled to the same 60 beams.

mod common;

use common::{Kind, SimpleLaser, csail, heavy, measure};
use mcl_sensors::{
    ArticleFeatures, RobustFeatureConfig, ScanFeatures, Subsampled, SyntheticConfig, free_space_of,
    synthetic_training_set,
};

fn check<F: ScanFeatures + Clone>(name: &str, features: F, kind: Kind) -> common::Measured {
    let (map, cases) = csail();
    let free = free_space_of(&map).unwrap();
    let mut laser = SimpleLaser::new(&map, 60, 81.83);
    laser.sigma = 0.05;
    laser.p_max = 0.03;
    laser.p_short = 0.03;
    let scans = if heavy() { 1_000_000 } else { 300_000 };
    let features = Subsampled::new(features, 60).unwrap();
    let simulate = |x: &_, rng: &mut _| laser.simulate(x, rng);
    let set = synthetic_training_set(&features, &free, simulate, &SyntheticConfig { scans, seed: 3 }).unwrap();
    let m = measure(features, &set, &map, kind, &cases, 1000, 11);
    println!(
        "CSAIL real scans, {name}, {kind:?}: {scans} training scans ({:.1} s to simulate, {:.1} s to build, {} \
         leaves, {:.1} MB): {}",
        set.report.seconds,
        m.build_seconds,
        m.leaves,
        m.memory_bytes as f64 / 1e6,
        m.enrichment.summary()
    );
    m
}

#[test]
fn csail_article_features_enrich_real_scans_twenty_fold() {
    let m = check("article features", ArticleFeatures, Kind::Grid);
    assert!(m.enrichment.mean() >= 20.0, "{}", m.enrichment.summary());
    assert!(m.memory_bytes <= 20_000_000 || heavy(), "{} bytes", m.memory_bytes);
}

#[test]
fn csail_robust_features_enrich_real_scans_twenty_fold() {
    let m = check("robust features", RobustFeatureConfig::default().validate().unwrap(), Kind::Grid);
    assert!(m.enrichment.mean() >= 20.0, "{}", m.enrichment.summary());
    assert!(m.memory_bytes <= 20_000_000 || heavy(), "{} bytes", m.memory_bytes);
}

#[test]
fn csail_rich_features_with_pools_enrich_real_scans() {
    let m = check("rich features", RobustFeatureConfig::rich().validate().unwrap(), Kind::Pool(500));
    assert!(m.enrichment.mean() >= 15.0, "{}", m.enrichment.summary());
}

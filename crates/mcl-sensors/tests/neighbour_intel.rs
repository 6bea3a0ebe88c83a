//! The nearest-neighbour dual sampler on the 910 real Intel Research Lab scans (`data/intel_lab/`, 180 beams over
//! 180°) against the map built from the corrected log (`fixtures/maps/intel-corrected.yaml`), trained with its
//! defaults for the log's laser, and beside it the article's features on a grid, under the protocol of
//! `neighbour_csail.rs` (1000 dual samples per scan; enrichment within 0.5 m and 30° over uniform; served = at least
//! one sample near the truth).
//!
//! Asserted: a median enrichment of at least 50×, no sample outside the free space, a file of at most 20 MB, and
//! the density of real queries integrates to one (quadrature). Run with `--nocapture` to see the figures.

mod common;
mod neighbour_common;

use common::{Kind, SimpleLaser, intel, measure};
use mcl_sensors::{ArticleFeatures, Subsampled, SyntheticConfig, free_space_of, synthetic_training_set};
use neighbour_common::{
    Prepared, assert_densities_integrate_to_one, block_bootstrap_median, enrichment, prepare, simulated_enrichment,
};
use std::sync::OnceLock;

fn setup() -> &'static Prepared {
    static SETUP: OnceLock<Prepared> = OnceLock::new();
    SETUP.get_or_init(|| {
        let (map, cases) = intel();
        prepare("Intel", map, cases)
    })
}

#[test]
fn intel_real_scans_meet_the_acceptance_figures() {
    let s = setup();
    let (e, outside) = enrichment(&s.trained.dual, &s.map, &s.cases, 1000, 11);
    let (lo, hi) = block_bootstrap_median(&e.per_scan, 20, 2000, 1);
    println!("Intel real scans, neighbour sampler: {}", e.short());
    println!("  median: 95% block-bootstrap interval {lo:.1}x to {hi:.1}x (blocks of 20 consecutive scans)");
    println!("  samples outside the free space: {outside}");
    assert_eq!(outside, 0);
    assert!(e.median() >= 50.0, "{}", e.short());
    assert!(s.trained.file_bytes <= 20_000_000, "{} bytes", s.trained.file_bytes);
}

#[test]
fn intel_simulated_scans_at_the_same_poses() {
    let (e, outside) = simulated_enrichment(setup());
    println!("Intel scans simulated at the 910 poses, neighbour sampler: {}", e.short());
    assert_eq!(outside, 0);
    assert!(e.served() >= 0.97, "{}", e.short());
}

#[test]
fn intel_query_densities_integrate_to_one() {
    assert_densities_integrate_to_one(setup(), "Intel", &[0, 450, 900]);
}

#[test]
fn intel_article_features_under_the_same_protocol() {
    let (map, cases) = intel();
    let free = free_space_of(&map).unwrap();
    let mut laser = SimpleLaser::new(&map, 60, 81.83);
    laser.sigma = 0.05;
    laser.p_max = 0.03;
    laser.p_short = 0.03;
    let features = Subsampled::new(ArticleFeatures, 60).unwrap();
    let simulate = |x: &_, rng: &mut _| laser.simulate(x, rng);
    let set = synthetic_training_set(&features, &free, simulate, &SyntheticConfig { scans: 300_000, seed: 3 }).unwrap();
    let m = measure(features, &set, &map, Kind::Grid, &cases, 1000, 11);
    let e = &m.enrichment;
    println!("Intel real scans, article features on a grid: {}", e.short());
    assert!(e.mean() >= 20.0, "{}", e.short());
}

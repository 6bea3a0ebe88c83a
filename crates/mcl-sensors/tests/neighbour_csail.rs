//! The nearest-neighbour dual sampler on the 406 real CSAIL scans with corrected poses (`fixtures/logs/csail-406/`,
//! CSAIL map `fixtures/maps/csail.yaml`), trained with its defaults for the log's laser (3 × 10⁵ simulated scans,
//! 60 of the 361 beams, seventeen order-statistic features, boxes of ±0.25 m and ±10° around the 300 nearest
//! training scans), and beside it the article's features on a grid (the sampler of `learned_csail.rs`) under the
//! same protocol: 1000 dual samples per scan, enrichment = fraction within 0.5 m and 30° of the true pose over the
//! same fraction for poses uniform over the free space; "served" = at least one of the 1000 near the truth.
//!
//! Asserted: a median enrichment of at least 100×, at least 70% of the scans at 20× or more, at least 75% served,
//! at least 90% served among the 371 scans whose reference fits the map (`tests/real_csail.rs`); no sample outside
//! the free space; a file of at most 20 MB; the density of real queries integrates to one (quadrature). Printed:
//! those figures, the same on scans simulated at the 406 poses, training time and file size. Run with
//! `--nocapture` to see them; `MCL_HEAVY_TESTS=1` adds two more training seeds.

mod common;
mod neighbour_common;

use common::{Kind, SimpleLaser, csail, fits_map, heavy, measure};
use mcl_sensors::{ArticleFeatures, Subsampled, SyntheticConfig, free_space_of, synthetic_training_set};
use neighbour_common::{
    Prepared, assert_densities_integrate_to_one, block_bootstrap_median, default_config, enrichment, prepare,
    simulated_enrichment, train,
};
use std::sync::OnceLock;

struct Setup {
    prepared: Prepared,
    fits: Vec<bool>,
}

fn setup() -> &'static Setup {
    static SETUP: OnceLock<Setup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let (map, cases) = csail();
        let fits = fits_map(&map, &cases);
        Setup { prepared: prepare("CSAIL", map, cases), fits }
    })
}

#[test]
fn csail_real_scans_meet_the_acceptance_figures() {
    let (s, fits) = (&setup().prepared, &setup().fits);
    assert_eq!(fits.iter().filter(|&&f| f).count(), 371, "scans whose reference fits the map");
    let (e, outside) = enrichment(&s.trained.dual, &s.map, &s.cases, 1000, 11);
    let fitting = e.select(fits);
    let (lo, hi) = block_bootstrap_median(&e.per_scan, 20, 2000, 1);
    println!("CSAIL real scans, neighbour sampler: {}", e.short());
    println!("  median: 95% block-bootstrap interval {lo:.1}x to {hi:.1}x (blocks of 20 consecutive scans)");
    println!("  the 371 fitting scans: {}", fitting.short());
    println!("  samples outside the free space: {outside}");
    assert_eq!(outside, 0);
    assert!(e.median() >= 100.0, "{}", e.short());
    assert!(e.at_least(20.0) >= 0.70, "{}", e.short());
    assert!(e.served() >= 0.75, "{}", e.short());
    assert!(fitting.served() >= 0.90, "{}", fitting.short());
    assert!(s.trained.file_bytes <= 20_000_000, "{} bytes", s.trained.file_bytes);
}

#[test]
fn csail_simulated_scans_at_the_same_poses() {
    let (e, outside) = simulated_enrichment(&setup().prepared);
    println!("CSAIL scans simulated at the 406 poses, neighbour sampler: {}", e.short());
    assert_eq!(outside, 0);
    // What the real scans lose is the mismatch between scan and map: simulated ones are served almost always.
    assert!(e.served() >= 0.97, "{}", e.short());
}

#[test]
fn csail_query_densities_integrate_to_one() {
    assert_densities_integrate_to_one(&setup().prepared, "CSAIL", &[0, 150, 300]);
}

#[test]
fn csail_article_features_under_the_same_protocol() {
    let (map, cases) = csail();
    let fits = fits_map(&map, &cases);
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
    println!("CSAIL real scans, article features on a grid: {}", e.short());
    println!("  the 371 fitting scans: {}", e.select(&fits).short());
    // A floor well below what these features reach on the real scans (33× on average, README).
    assert!(e.mean() >= 20.0, "{}", e.short());
}

#[test]
fn csail_other_training_seeds() {
    if !heavy() {
        return;
    }
    let s = &setup().prepared;
    for seed in [7, 19] {
        let trained = train(&s.map, &default_config(&s.cases, seed));
        let (e, outside) = enrichment(&trained.dual, &s.map, &s.cases, 1000, 11);
        let fitting = e.select(&setup().fits);
        println!("CSAIL real scans, training seed {seed}: {}; fitting: {}", e.short(), fitting.short());
        assert_eq!(outside, 0);
        assert!(e.median() >= 100.0 && e.at_least(20.0) >= 0.70 && e.served() >= 0.75 && fitting.served() >= 0.90);
    }
}

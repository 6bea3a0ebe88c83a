//! The laser beam model: normalisation of the per-beam density, simulation against the density, pose
//! discrimination on simulated office scans, the range-table back-end against on-line casting, parameter
//! validation and robustness to bad readings.

mod range_common;

use mcl_filter::{Poses, SensorModel};
use mcl_geometry::{OccupancyGrid, Pose2, RangeTable, RangeTableConfig};
use mcl_sensors::{
    BeamModel, BeamModelParams, MixtureParams, RangeScan, RaycastBackend, ScanGeometry, SensorParamsError, select_beams,
};
use range_common::*;
use std::sync::Arc;

/// Parameter sets spanning the noise levels of the experiments and a few unusual shapes.
fn parameter_sets() -> Vec<BeamModelParams> {
    vec![
        BeamModelParams::default(),
        BeamModelParams::at_noise_level(0.01),
        BeamModelParams::at_noise_level(0.2),
        BeamModelParams::at_noise_level(0.5),
        BeamModelParams {
            mixture: MixtureParams { lambda_short: 2.0, sigma_hit: 1.5, ..BeamModelParams::default().mixture },
            laser_max_range: 8.0,
            ..Default::default()
        },
        BeamModelParams {
            mixture: MixtureParams {
                z_hit: 0.3,
                z_short: 0.6,
                z_max: 0.05,
                z_rand: 0.05,
                max_range_width: 0.5,
                ..BeamModelParams::default().mixture
            },
            laser_max_range: 5.0,
            ..Default::default()
        },
    ]
}

/// Expected ranges exercising every case: touching a wall, short, typical, near and at the maximum range.
fn expected_ranges(r: f64) -> Vec<f64> {
    vec![0.0, 5e-4, 0.3, 2.5, 0.5 * r, r - 0.05, r]
}

#[test]
fn per_beam_density_integrates_to_one() {
    for params in parameter_sets() {
        let m: MixtureParams = params.mixture;
        let r = params.laser_max_range;
        let mix = m.validate(r).unwrap();
        for g in expected_ranges(r) {
            let f = |z: f64| mix.density(z, g);
            let h = (m.sigma_hit / 40.0).min(m.max_range_width / 40.0).min(0.01);
            let breaks = [g, g.max(1e-3), r - m.max_range_width];
            let total = integrate_piecewise(&f, 0.0, r, &breaks, h);
            assert!((total - 1.0).abs() < 1e-6, "{params:?} g = {g}: ∫ p = {total}");
        }
    }
}

#[test]
fn per_beam_density_integrates_to_one_at_map_poses() {
    // The same check through the model: g from casting in the office at random poses and beam headings.
    let map = office();
    let model = BeamModelParams::default().validate(&map).unwrap();
    let mix = model.mixture();
    let r = model.max_range();
    for (k, pose) in free_poses(&map, 20, 3).iter().enumerate() {
        let g = model.cast(pose.position(), pose.theta + 0.3 * k as f64);
        let f = |z: f64| mix.density(z, g);
        let total = integrate_piecewise(&f, 0.0, r, &[g, r - mix.params().max_range_width], 0.005);
        assert!((total - 1.0).abs() < 1e-6, "pose {pose:?} g = {g}: ∫ p = {total}");
    }
}

/// χ² of `draws` against the mixture at expected range `g`, with bins refined around `g` and the max-range band
/// as one bin (the simulator's max-range reads exactly R; see `mixture`).
fn check_draws(params: &BeamModelParams, g: f64, draws: &[f64]) {
    let m = params.mixture;
    let r = params.laser_max_range;
    let mix = m.validate(r).unwrap();
    let band = r - m.max_range_width;
    let mut edges = edges_around(band, 60, &[g], (m.sigma_hit / 2.0).min(0.25), 4.0 * m.sigma_hit);
    edges.push(r);
    let probs: Vec<f64> = edges
        .windows(2)
        .map(|w| {
            let f = |z: f64| mix.density(z, g);
            integrate_piecewise(&f, w[0], w[1], &[g, g.max(1e-3)], (m.sigma_hit / 40.0).min(0.01))
        })
        .collect();
    let counts = histogram(draws, &edges);
    let (stat, df) = chi_square(&counts, &probs);
    assert!(stat < chi_square_bound(df), "{params:?} g = {g}: χ² = {stat:.1} with {df} degrees of freedom");
}

#[test]
fn mixture_samples_match_the_density() {
    let mut rng = rng(17);
    for params in parameter_sets() {
        let mix = params.mixture.validate(params.laser_max_range).unwrap();
        for g in expected_ranges(params.laser_max_range) {
            let draws: Vec<f64> = (0..20_000).map(|_| mix.sample(g, &mut rng)).collect();
            assert!(draws.iter().all(|z| (0.0..=params.laser_max_range).contains(z)));
            check_draws(&params, g, &draws);
        }
    }
}

#[test]
fn simulated_scans_match_the_density() {
    // Through the model's simulator: one pose, five beams, each beam's draws against its own cast range.
    let map = office();
    let mut rng = rng(5);
    let pose = Pose2::new(3.2, 5.0, 0.4);
    let geometry = ScanGeometry::front_180(5);
    for params in [BeamModelParams::default(), BeamModelParams::at_noise_level(0.2)] {
        let model = params.validate(&map).unwrap();
        let scans: Vec<RangeScan> = (0..8000).map(|_| model.simulate(&pose, &geometry, &mut rng)).collect();
        for i in 0..geometry.n_beams {
            let g = model.cast(pose.position(), pose.theta + geometry.angle(i));
            let draws: Vec<f64> = scans.iter().map(|s| s.ranges[i]).collect();
            check_draws(&params, g, &draws);
        }
    }
}

/// Fraction of (pose, perturbation) pairs where the true pose scores strictly higher, over `n` office poses.
fn discrimination(model: &BeamModel, simulator: &BeamModel, n: usize, seed: u64) -> (f64, usize) {
    let map = office();
    let mut rng = rng(seed);
    let geometry = ScanGeometry::front_180(181);
    let (mut wins, mut total) = (0usize, 0usize);
    for truth in free_poses(&map, n, seed) {
        let scan = simulator.simulate(&truth, &geometry, &mut rng);
        let prepared = model.prepare(&scan);
        let ll_true = model.log_likelihood(&prepared, &truth);
        for p in perturbations(&truth, 0.2, 5f64.to_radians()) {
            total += 1;
            wins += usize::from(ll_true > model.log_likelihood(&prepared, &p));
        }
    }
    (wins as f64 / total as f64, total)
}

#[test]
fn true_pose_scores_higher_than_perturbed_poses() {
    let map = office();
    let n = if heavy() { 2000 } else { 300 };
    // 99% with the defaults and at 5% noise; at 20% noise (z_rand 0.2, z_max 0.1) the rate is 99.1% over 3000
    // pairs and 99.0% over 20 000, so that case only has a floor of 98%.
    for (label, params, floor) in [
        ("defaults (σ 0.2 m)", BeamModelParams::default(), 0.99),
        ("noise 5%", BeamModelParams::at_noise_level(0.05), 0.99),
        ("noise 20%", BeamModelParams::at_noise_level(0.2), 0.98),
    ] {
        let model = params.validate(&map).unwrap();
        let (rate, total) = discrimination(&model, &model, n, 21);
        println!("beam model, {label}: true pose higher in {:.2}% of {total} pairs", 100.0 * rate);
        assert!(rate >= floor, "{label}: {rate}");
    }
}

#[test]
fn subsampling_spreads_beams_over_the_scan() {
    let idx: Vec<usize> = select_beams(361, 60).collect();
    assert_eq!(idx.len(), 60);
    assert_eq!((idx[0], idx[59]), (0, 360));
    assert!(idx.windows(2).all(|w| w[1] > w[0] && (6..=7).contains(&(w[1] - w[0]))), "{idx:?}");
    assert_eq!(select_beams(10, 60).collect::<Vec<_>>(), (0..10).collect::<Vec<_>>());
    assert_eq!(select_beams(181, 1).collect::<Vec<_>>(), vec![90]);
    assert_eq!(select_beams(0, 60).count(), 0);
    // The model uses exactly those beams.
    let model = BeamModelParams::default().validate(&office()).unwrap();
    let scan = RangeScan {
        angle_min: -1.5,
        angle_increment: 0.01,
        max_range: 100.0,
        sensor_in_robot: Pose2::IDENTITY,
        ranges: vec![2.0; 301],
    };
    let prepared = model.prepare(&scan);
    assert_eq!(prepared.len(), 60);
    let expected: Vec<f64> = select_beams(301, 60).map(|i| scan.angle(i)).collect();
    assert!(prepared.headings().iter().zip(&expected).all(|(a, b)| (a - b).abs() < 1e-12));
}

#[test]
fn batch_matches_single_poses_and_online_matches_cast_fan() {
    let map = office();
    let model = BeamModelParams::default().validate(&map).unwrap();
    let mut rng = rng(8);
    let poses = free_poses(&map, 50, 9);
    let scan = model.simulate(&poses[0], &ScanGeometry::front_180(181), &mut rng);
    let prepared = model.prepare(&scan);
    let (x, y, t): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        poses.iter().map(|p| p.x).collect(),
        poses.iter().map(|p| p.y).collect(),
        poses.iter().map(|p| p.theta).collect(),
    );
    let mut out = vec![0.0; poses.len()];
    model.log_likelihoods(&prepared, Poses::new(&x, &y, &t), &mut out);
    for (p, o) in poses.iter().zip(&out) {
        assert_eq!(*o, model.log_likelihood(&prepared, p));
        assert!(o.is_finite());
    }
    // The expected ranges equal BlockMask::cast_fan's for the same beams.
    let fan = mcl_geometry::RayFan::new(prepared.headings());
    let mut fan_out = vec![0.0; fan.len()];
    let mut g = vec![0.0; prepared.len()];
    for p in &poses {
        model.block_mask().cast_fan(p, &fan, model.max_range(), &mut fan_out);
        model.expected_ranges(&prepared, p, &mut g);
        for (a, b) in g.iter().zip(&fan_out) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }
}

#[test]
fn sensor_offset_is_applied() {
    let map = office();
    let model = BeamModelParams::default().validate(&map).unwrap();
    let mut rng = rng(31);
    let offset = Pose2::new(0.3, 0.05, 0.1);
    let geometry = ScanGeometry::front_180(181).with_sensor(offset);
    let mut better = 0;
    let poses = free_poses(&map, 40, 32);
    for truth in &poses {
        let scan = model.simulate(truth, &geometry, &mut rng);
        let with = model.prepare(&scan);
        let without = model.prepare(&RangeScan { sensor_in_robot: Pose2::IDENTITY, ..scan.clone() });
        better += usize::from(model.log_likelihood(&with, truth) > model.log_likelihood(&without, truth));
    }
    assert!(better >= 38, "the scan scored better with its own offset in only {better} of 40 cases");
}

/// The office's lower-left quarter (a few rooms and corridor), small enough for quick range tables.
fn small_map() -> OccupancyGrid {
    crop(&office(), 0, 0, 300, 160)
}

/// The small map's range table, 360 bins up to 100 m, built once for the tests that need it.
fn small_table() -> Arc<RangeTable> {
    static TABLE: std::sync::OnceLock<Arc<RangeTable>> = std::sync::OnceLock::new();
    TABLE
        .get_or_init(|| {
            let cfg = RangeTableConfig { angle_bins: 360, max_range: 100.0, raycast: Default::default() };
            Arc::new(RangeTable::build(&small_map(), &cfg).unwrap())
        })
        .clone()
}

#[test]
fn range_table_agrees_with_online_casting() {
    let map = small_map();
    let bins = 360;
    let online = BeamModelParams::default().validate(&map).unwrap();
    let table_model = BeamModelParams::default().validate_with_table(&map, small_table()).unwrap();
    let table = table_model.range_table().unwrap().clone();
    assert_eq!(table_model.params().backend, RaycastBackend::RangeTable { angle_bins: bins });
    let q = table.quantum();
    let mut rng = rng(41);
    let poses = free_poses(&map, 200, 42);
    let scan = online.simulate(&poses[0], &ScanGeometry::front_180(181), &mut rng);
    let prepared = online.prepare(&scan);
    let mut g_table = vec![0.0; prepared.len()];
    let mut g_online = vec![0.0; prepared.len()];
    let (mut close, mut total) = (0usize, 0usize);
    for p in &poses {
        // At the cell centre and along the bin centres, the table holds the on-line cast, quantised.
        let (ix, iy) = map.geometry().world_to_cell(p.position()).unwrap();
        let c = map.geometry().cell_center(ix, iy);
        table_model.expected_ranges(&prepared, p, &mut g_table);
        for (&h, &gt) in prepared.headings().iter().zip(&g_table) {
            let b = table.bin_of(p.theta + h);
            let exact = online.cast(c, table.bin_center(b));
            assert!((gt - exact).abs() <= q / 2.0 + 1e-12, "table {gt} vs cast {exact} from the cell centre");
        }
        // At the pose itself the two differ by the cell and bin discretisation; most beams agree closely.
        online.expected_ranges(&prepared, p, &mut g_online);
        for (&a, &b) in g_table.iter().zip(&g_online) {
            let tolerance = map.resolution() + b * std::f64::consts::PI / bins as f64 + q;
            close += usize::from((a - b).abs() <= tolerance);
            total += 1;
        }
    }
    let rate = close as f64 / total as f64;
    println!("range table within a cell plus half a bin of the on-line cast for {:.2}% of beams", 100.0 * rate);
    assert!(rate >= 0.9, "{rate}");
}

#[test]
fn range_table_keeps_the_ordering_of_poses() {
    let map = small_map();
    let online = BeamModelParams::default().validate(&map).unwrap();
    let tabled = BeamModelParams::default().validate_with_table(&map, small_table()).unwrap();
    let mut rng = rng(51);
    let geometry = ScanGeometry::front_180(181);
    let (mut wins_online, mut wins_table, mut agree, mut total) = (0, 0, 0, 0);
    for truth in free_poses(&map, 150, 52) {
        let scan = online.simulate(&truth, &geometry, &mut rng);
        let (po, pt) = (online.prepare(&scan), tabled.prepare(&scan));
        let (to, tt) = (online.log_likelihood(&po, &truth), tabled.log_likelihood(&pt, &truth));
        for p in perturbations(&truth, 0.2, 5f64.to_radians()) {
            let wo = to > online.log_likelihood(&po, &p);
            let wt = tt > tabled.log_likelihood(&pt, &p);
            wins_online += usize::from(wo);
            wins_table += usize::from(wt);
            agree += usize::from(wo == wt);
            total += 1;
        }
    }
    let f = |k: usize| 100.0 * k as f64 / total as f64;
    println!(
        "of {total} pairs: true pose higher on line {:.2}%, with the range table {:.2}%, same ordering {:.2}%",
        f(wins_online),
        f(wins_table),
        f(agree)
    );
    // The table's snapping (2.5 cm to the cell centre, up to half a degree to the bin centre) is small against the
    // 0.2 m and 5° perturbations: the orderings agree and the discrimination rate is the same to a point.
    assert!(agree as f64 >= 0.98 * total as f64);
    assert!((wins_table as f64 - wins_online as f64).abs() <= 0.01 * total as f64);
}

/// The compressed table against on-line casting at the poses themselves (it keeps the position, so it is closer
/// than the full table's cell snapping along the beam), the same pose ordering, and its block evaluation against
/// the `f64` reference.
#[test]
fn compressed_table_agrees_with_online_casting_and_keeps_the_ordering_of_poses() {
    let map = small_map();
    let bins = 360;
    let online = BeamModelParams::default().validate(&map).unwrap();
    let params =
        BeamModelParams { backend: RaycastBackend::CompressedTable { angle_bins: bins }, ..Default::default() };
    let compressed = params.validate(&map).unwrap();
    let table = compressed.compressed_table().unwrap().clone();
    assert!(compressed.range_table().is_none());
    let mut rng = rng(43);
    let geometry = ScanGeometry::front_180(181);
    let (mut close, mut beams) = (0usize, 0usize);
    let (mut agree, mut wins_online, mut wins_compressed, mut pairs) = (0, 0, 0, 0);
    for truth in free_poses(&map, 150, 44) {
        let scan = online.simulate(&truth, &geometry, &mut rng);
        let (po, pc) = (online.prepare(&scan), compressed.prepare(&scan));
        let (mut gc, mut go) = (vec![0.0; pc.len()], vec![0.0; po.len()]);
        compressed.expected_ranges(&pc, &truth, &mut gc);
        online.expected_ranges(&po, &truth, &mut go);
        for (&a, &b) in gc.iter().zip(&go) {
            let tolerance = map.resolution() + b * std::f64::consts::PI / bins as f64;
            close += usize::from((a - b).abs() <= tolerance);
            beams += 1;
        }
        let (exact, fast) = (compressed.log_likelihood_exact(&pc, &truth), compressed.log_likelihood(&pc, &truth));
        assert!((exact - fast).abs() <= 1e-4 * exact.abs().max(1.0), "{fast} against the exact {exact}");
        let (to, tc) = (online.log_likelihood(&po, &truth), fast);
        for p in perturbations(&truth, 0.2, 5f64.to_radians()) {
            let wo = to > online.log_likelihood(&po, &p);
            let wc = tc > compressed.log_likelihood(&pc, &p);
            wins_online += usize::from(wo);
            wins_compressed += usize::from(wc);
            agree += usize::from(wo == wc);
            pairs += 1;
        }
    }
    let rate = close as f64 / beams as f64;
    println!(
        "compressed table ({} intervals, {} kB): within a cell plus half a bin of the on-line cast for {:.2}% of \
         beams; of {pairs} pose pairs the true pose higher on line {:.2}%, compressed {:.2}%, same ordering {:.2}%",
        table.n_intervals(),
        table.memory_bytes() / 1000,
        100.0 * rate,
        100.0 * wins_online as f64 / pairs as f64,
        100.0 * wins_compressed as f64 / pairs as f64,
        100.0 * agree as f64 / pairs as f64
    );
    assert!(rate >= 0.9, "{rate}");
    assert!(agree as f64 >= 0.98 * pairs as f64);
    assert!((wins_compressed as f64 - wins_online as f64).abs() <= 0.01 * pairs as f64);
    // A sensor outside the free space sees range 0 everywhere, as with the full table.
    let wall = free_poses(&map, 1, 45)[0];
    let mut inside = wall;
    while map.is_free_at(inside.position()) {
        inside.x += map.resolution();
    }
    let pc = compressed.prepare(&online.simulate(&wall, &geometry, &mut rng));
    let mut g = vec![1.0; pc.len()];
    compressed.expected_ranges(&pc, &inside, &mut g);
    assert!(g.iter().all(|&r| r == 0.0));
    // The sonar refuses the compressed table, naming it.
    let sonar =
        mcl_sensors::SonarParams { backend: RaycastBackend::CompressedTable { angle_bins: 36 }, ..Default::default() };
    let err = sonar.validate(&map).unwrap_err().to_string();
    assert!(err.contains("compressed table"), "{err}");
}

#[test]
fn table_mismatches_are_errors() {
    let map = small_map();
    let other = crop(&office(), 0, 0, 300, 150);
    let table = Arc::new(
        RangeTable::build(&other, &RangeTableConfig { angle_bins: 8, max_range: 100.0, raycast: Default::default() })
            .unwrap(),
    );
    let e = BeamModelParams::default().validate_with_table(&map, table).unwrap_err();
    assert!(matches!(e, SensorParamsError::TableMismatch(_)), "{e}");
    let short = Arc::new(
        RangeTable::build(&map, &RangeTableConfig { angle_bins: 8, max_range: 10.0, raycast: Default::default() })
            .unwrap(),
    );
    let e = BeamModelParams::default().validate_with_table(&map, short).unwrap_err();
    assert!(matches!(e, SensorParamsError::TableMismatch(_)), "{e}");
}

fn field_of(e: SensorParamsError) -> String {
    match e {
        SensorParamsError::OutOfRange { field, .. } | SensorParamsError::ZeroCount { field } => field.to_string(),
        SensorParamsError::WeightsDoNotSumToOne { fields, .. } => fields.to_string(),
        other => format!("{other}"),
    }
}

#[test]
fn invalid_parameters_are_errors_naming_the_field() {
    let map = small_map();
    let d = BeamModelParams::default();
    let check = |p: BeamModelParams, field: &str| {
        let e = p.validate(&map).unwrap_err();
        assert!(e.to_string().contains(field), "{e}");
        assert_eq!(field_of(e), field);
    };
    check(BeamModelParams { mixture: MixtureParams { sigma_hit: 0.0, ..d.mixture }, ..d }, "sigma_hit");
    check(BeamModelParams { mixture: MixtureParams { sigma_hit: -0.1, ..d.mixture }, ..d }, "sigma_hit");
    check(BeamModelParams { mixture: MixtureParams { sigma_hit: f64::NAN, ..d.mixture }, ..d }, "sigma_hit");
    check(
        BeamModelParams { mixture: MixtureParams { z_short: -0.1, z_hit: 0.9, z_rand: 0.15, ..d.mixture }, ..d },
        "z_short",
    );
    check(
        BeamModelParams { mixture: MixtureParams { z_hit: 0.7, ..d.mixture }, ..d },
        "z_hit + z_short + z_max + z_rand",
    );
    check(BeamModelParams { laser_max_range: 0.0, ..d }, "laser_max_range");
    check(BeamModelParams { laser_max_range: -5.0, ..d }, "laser_max_range");
    check(BeamModelParams { mixture: MixtureParams { lambda_short: 0.0, ..d.mixture }, ..d }, "lambda_short");
    check(BeamModelParams { max_beams: 0, ..d }, "max_beams");
    check(BeamModelParams { mixture: MixtureParams { max_range_width: 0.0, ..d.mixture }, ..d }, "max_range_width");
    check(BeamModelParams { backend: RaycastBackend::RangeTable { angle_bins: 0 }, ..d }, "backend.angle_bins");
    check(BeamModelParams::at_noise_level(0.7), "z_hit");
    // Weights within 1e-6 of one are accepted.
    assert!(BeamModelParams { mixture: MixtureParams { z_hit: 0.8 + 5e-7, ..d.mixture }, ..d }.validate(&map).is_ok());
    let walls = mcl_geometry::OccupancyGrid::filled(*map.geometry(), mcl_geometry::Occupancy::Occupied);
    assert_eq!(d.validate(&walls).unwrap_err(), SensorParamsError::NoFreeSpace);
}

#[test]
fn parameters_read_with_nav2_names() {
    let json = r#"{"mixture": {"z_hit": 0.5, "z_short": 0.05, "z_max": 0.05, "z_rand": 0.4, "sigma_hit": 0.15,
                               "lambda_short": 0.2, "max_range_width": 0.1},
                   "laser_max_range": 30.0, "max_beams": 90, "backend": {"range_table": {"angle_bins": 720}}}"#;
    let p: BeamModelParams = serde_json::from_str(json).unwrap();
    assert_eq!((p.mixture.z_hit, p.mixture.sigma_hit, p.max_beams, p.laser_max_range), (0.5, 0.15, 90, 30.0));
    assert_eq!(p.backend, RaycastBackend::RangeTable { angle_bins: 720 });
    assert_eq!(p.mixture.max_range_width, BeamModelParams::default().mixture.max_range_width);
    assert!(serde_json::from_str::<BeamModelParams>(r#"{"z_hitt": 0.5}"#).is_err());
    assert!(serde_json::from_str::<BeamModelParams>(r#"{"mixture": {"z_hitt": 0.5}}"#).is_err());
    let back: BeamModelParams = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
    assert_eq!(back, p);
}

#[test]
fn bad_readings_do_not_panic() {
    let map = small_map();
    let model = BeamModelParams::default().validate(&map).unwrap();
    let table_model = BeamModelParams { backend: RaycastBackend::RangeTable { angle_bins: 36 }, ..Default::default() }
        .validate(&map)
        .unwrap();
    let ranges = vec![f64::NAN, -1.0, f64::INFINITY, 1e300, 0.0, 2.0, f64::NEG_INFINITY, 100.0, 99.999];
    let scan = RangeScan {
        angle_min: -1.0,
        angle_increment: 0.25,
        max_range: 50.0,
        sensor_in_robot: Pose2::IDENTITY,
        ranges: ranges.clone(),
    };
    let poses = [
        Pose2::new(3.0, 3.0, 0.2),
        Pose2::new(-100.0, 3.0, 0.0),
        Pose2::new(f64::NAN, 1.0, 0.0),
        Pose2::new(0.5, 0.5, 1.0),
    ];
    for m in [&model, &table_model] {
        let prepared = m.prepare(&scan);
        // NaN, −1 and −∞ are skipped; +∞, 1e300, 100 (≥ the scan's 50 m) and 99.999 (≥ 50) are max-range.
        assert_eq!(prepared.n_skipped(), 3);
        assert_eq!(prepared.len(), 6);
        assert_eq!(prepared.n_max(), 4);
        for p in &poses {
            // Finite for every pose here, even the NaN one (its sensor casts nothing or sits off the table).
            let ll = m.log_likelihood(&prepared, p);
            assert!(ll.is_finite(), "{p:?}: {ll}");
        }
        // Unusable geometry: no beam, log-likelihood 0.
        for bad in [
            RangeScan { angle_min: f64::NAN, ..scan.clone() },
            RangeScan { sensor_in_robot: Pose2 { x: f64::NAN, y: 0.0, theta: 0.0 }, ..scan.clone() },
            RangeScan { ranges: vec![], ..scan.clone() },
        ] {
            let prepared = m.prepare(&bad);
            assert!(prepared.is_empty());
            assert_eq!(m.log_likelihood(&prepared, &poses[0]), 0.0);
        }
    }
    // A scan whose own max range is NaN falls back to the model's.
    let prepared = model.prepare(&RangeScan { max_range: f64::NAN, ..scan.clone() });
    assert_eq!(prepared.n_max(), 3);
    // The sensor outside the table's free space sees range 0 everywhere, as casting from inside a wall does.
    let prepared = table_model.prepare(&scan);
    let wall = Pose2::new(0.5, 0.5, 1.0);
    assert!(!map.is_free_at(wall.position()));
    let mut g = vec![1.0; prepared.len()];
    table_model.expected_ranges(&prepared, &wall, &mut g);
    assert!(g.iter().all(|&v| v == 0.0));
    let online_prepared = model.prepare(&scan);
    // The table's blocked value is summed in f64, the on-line path in the f32 block evaluator: 1e-6 per beam.
    let diff = (table_model.log_likelihood(&prepared, &wall) - model.log_likelihood(&online_prepared, &wall)).abs();
    assert!(diff < 1e-6 * prepared.len() as f64, "{diff}");
}

#[test]
fn block_evaluation_agrees_with_the_exact_sum() {
    // The hot path (f32 block evaluator, with precomputed per-code factors for the table) against the f64
    // beam-by-beam reference, for both back-ends and parameter sets with small and large noise.
    let map = small_map();
    let poses = free_poses(&map, 30, 61);
    let mut rng = rng(62);
    for params in
        [BeamModelParams::default(), BeamModelParams::at_noise_level(0.01), BeamModelParams::at_noise_level(0.4)]
    {
        for model in [params.validate(&map).unwrap(), params.validate_with_table(&map, small_table()).unwrap()] {
            for p in &poses {
                let scan = model.simulate(p, &ScanGeometry::front_180(181), &mut rng);
                let prepared = model.prepare(&scan);
                for q in perturbations(p, 0.3, 0.2).iter().chain([p]) {
                    let (fast, exact) = (model.log_likelihood(&prepared, q), model.log_likelihood_exact(&prepared, q));
                    // About 1e-6 per beam of max(1, |ln p|).
                    let tolerance = 2e-6 * prepared.len() as f64 * (exact.abs() / prepared.len() as f64).max(1.0);
                    assert!((fast - exact).abs() <= tolerance, "{params:?} {q:?}: {fast} vs {exact}");
                }
            }
        }
    }
}

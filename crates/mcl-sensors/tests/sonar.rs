//! The sonar ring model: per-transducer normalisation and simulation, the cone's expected range, the range-table
//! back-end, pose discrimination, parameter validation and bad readings.

mod range_common;

use mcl_filter::{Poses, SensorModel};
use mcl_geometry::{GridGeometry, Occupancy, OccupancyGrid, Point2, Pose2, RangeTable, RangeTableConfig};
use mcl_sensors::{MixtureParams, RangeScan, RaycastBackend, SensorParamsError, SonarParams};
use range_common::*;
use std::sync::Arc;

fn parameter_sets() -> Vec<SonarParams> {
    vec![
        SonarParams::default(),
        SonarParams::at_noise_level(0.01),
        SonarParams::at_noise_level(0.3),
        SonarParams {
            mixture: MixtureParams { sigma_hit: 0.8, ..SonarParams::default().mixture },
            n_transducers: 24,
            cone_opening_deg: 25.0,
            sonar_max_range: 5.0,
            ..Default::default()
        },
    ]
}

#[test]
fn per_transducer_density_integrates_to_one() {
    let map = office();
    for params in parameter_sets() {
        let model = params.validate(&map).unwrap();
        let mix = model.mixture();
        let r = params.sonar_max_range;
        for (k, pose) in free_poses(&map, 10, 1).iter().enumerate() {
            let g = model.cone_range(pose.position(), pose.theta + k as f64);
            let f = |z: f64| mix.density(z, g);
            let h = (params.mixture.sigma_hit / 40.0).min(0.0025);
            let total = integrate_piecewise(&f, 0.0, r, &[g, g.max(1e-3), r - params.mixture.max_range_width], h);
            assert!((total - 1.0).abs() < 1e-6, "{params:?} g = {g}: ∫ = {total}");
        }
    }
}

#[test]
fn simulated_readings_match_the_density() {
    let map = office();
    let mut rng = rng(2);
    for params in parameter_sets() {
        let model = params.validate(&map).unwrap();
        let mix = model.mixture();
        let r = params.sonar_max_range;
        let pose = Pose2::new(6.5, 5.0, 0.3);
        let n = 6000;
        let scans: Vec<RangeScan> = (0..n).map(|_| model.simulate(&pose, &mut rng)).collect();
        assert!(scans.iter().all(|s| s.len() == params.n_transducers && s.max_range == r));
        // Check a third of the transducers (each its own cone range).
        for i in (0..params.n_transducers).step_by(3) {
            let t = model.transducer_poses(&scans[0])[i];
            let origin = pose.transform_point(t.position());
            let g = model.cone_range(origin, pose.theta + t.theta);
            let band = r - params.mixture.max_range_width;
            let mut edges =
                edges_around(band, 40, &[g], (params.mixture.sigma_hit / 2.0).min(0.2), 4.0 * params.mixture.sigma_hit);
            edges.push(r);
            let probs: Vec<f64> = edges
                .windows(2)
                .map(|w| {
                    let f = |z: f64| mix.density(z, g);
                    integrate_piecewise(&f, w[0], w[1], &[g, g.max(1e-3)], (params.mixture.sigma_hit / 40.0).min(0.005))
                })
                .collect();
            let draws: Vec<f64> = scans.iter().map(|s| s.ranges[i]).collect();
            let (stat, df) = chi_square(&histogram(&draws, &edges), &probs);
            assert!(stat < chi_square_bound(df), "{params:?} transducer {i}: χ² = {stat:.1}, {df} d.o.f.");
        }
    }
}

/// A 10 m × 10 m room at 0.05 m with a square post `[x0, x1] × [y0, y1]` (metres).
fn room_with_post(x0: f64, y0: f64, x1: f64, y1: f64) -> OccupancyGrid {
    let geo = GridGeometry::new(200, 200, 0.05, Pose2::IDENTITY).unwrap();
    let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
    for i in 0..200 {
        g[(i, 0)] = Occupancy::Occupied;
        g[(i, 199)] = Occupancy::Occupied;
        g[(0, i)] = Occupancy::Occupied;
        g[(199, i)] = Occupancy::Occupied;
    }
    let cells = |a: f64, b: f64| (a / 0.05).round() as usize..(b / 0.05).round() as usize;
    for ix in cells(x0, x1) {
        for iy in cells(y0, y1) {
            g[(ix, iy)] = Occupancy::Occupied;
        }
    }
    g
}

#[test]
fn the_cone_sees_off_axis_obstacles() {
    // A 0.2 m post 2 m ahead, 2.1°–7.8° off the axis (inside the 15° cone, hit by its 3.75° ray), shortens the
    // cone's range but not the axis ray's; the same post at 14.7°–19.8° is outside the cone.
    let params = SonarParams { ring_radius: 0.0, ..Default::default() };
    let origin = Point2::new(3.0, 5.025);
    let inside = params.validate(&room_with_post(5.0, 5.1, 5.2, 5.3)).unwrap();
    let axis = inside.cast(origin, 0.0);
    let cone = inside.cone_range(origin, 0.0);
    assert!((axis - (9.95 - 3.0)).abs() < 1e-9, "{axis}");
    assert!((cone - 2.0 / 3.75f64.to_radians().cos()).abs() < 1e-9, "{cone}");
    let outside = params.validate(&room_with_post(5.0, 5.55, 5.2, 5.75)).unwrap();
    assert!((outside.cone_range(origin, 0.0) - axis).abs() < 1e-9);
}

#[test]
fn ring_radius_and_sensor_pose_place_the_transducers() {
    let model = SonarParams { n_transducers: 4, ring_radius: 0.3, ..Default::default() }.validate(&office()).unwrap();
    let scan = RangeScan {
        angle_min: 0.0,
        angle_increment: std::f64::consts::FRAC_PI_2,
        max_range: 8.0,
        sensor_in_robot: Pose2::new(0.1, 0.0, 0.0),
        ranges: vec![1.0; 4],
    };
    let t = model.transducer_poses(&scan);
    let (h, pi) = (std::f64::consts::FRAC_PI_2, std::f64::consts::PI);
    let expect = [(0.4, 0.0, 0.0), (0.1, 0.3, h), (-0.2, 0.0, pi), (0.1, -0.3, -h)];
    for (p, e) in t.iter().zip(expect) {
        assert!((p.x - e.0).abs() < 1e-9 && (p.y - e.1).abs() < 1e-9 && (p.theta - e.2).abs() < 1e-12, "{p:?}");
    }
}

fn small_map() -> OccupancyGrid {
    crop(&office(), 0, 0, 300, 160)
}

#[test]
fn range_table_back_end_agrees_with_online_cones() {
    let map = small_map();
    let cfg = RangeTableConfig { angle_bins: 360, max_range: 8.0, raycast: Default::default() };
    let table = Arc::new(RangeTable::build(&map, &cfg).unwrap());
    let online = SonarParams::default().validate(&map).unwrap();
    let tabled = SonarParams::default().validate_with_table(&map, table.clone()).unwrap();
    assert_eq!(tabled.params().backend, RaycastBackend::RangeTable { angle_bins: 360 });
    let mut rng = rng(3);
    let (mut close, mut total) = (0usize, 0usize);
    let (mut agree, mut pairs, mut wins_online, mut wins_table) = (0usize, 0usize, 0usize, 0usize);
    for truth in clear_poses(&map, 150, 0.6, 4) {
        let scan = online.simulate(&truth, &mut rng);
        for t in online.transducer_poses(&scan) {
            let origin = truth.transform_point(t.position());
            let heading = truth.theta + t.theta;
            let a = online.expected_range(origin, heading);
            let b = tabled.expected_range(origin, heading);
            // The table reads from the cell centre along 17 bins at 1° (±8°), the on-line cone casts 5 rays over ±7.5°
            // from the exact position: they agree within a cell plus the bin spacing's worth of range.
            close += usize::from((a - b).abs() <= map.resolution() + a * 1f64.to_radians() + table.quantum());
            total += 1;
        }
        let (po, pt) = (online.prepare(&scan), tabled.prepare(&scan));
        let (lo, lt) = (online.log_likelihood(&po, &truth), tabled.log_likelihood(&pt, &truth));
        for p in perturbations(&truth, 0.5, 15f64.to_radians()) {
            let wo = lo > online.log_likelihood(&po, &p);
            let wt = lt > tabled.log_likelihood(&pt, &p);
            wins_online += usize::from(wo);
            wins_table += usize::from(wt);
            agree += usize::from(wo == wt);
            pairs += 1;
        }
    }
    let pct = |k: usize, n: usize| 100.0 * k as f64 / n as f64;
    println!(
        "sonar: table cone range close to on-line for {:.1}% of transducers; of {pairs} pairs (0.5 m / 15°) the true \
         pose scores higher on line {:.1}%, with the table {:.1}%, same ordering {:.1}%",
        pct(close, total),
        pct(wins_online, pairs),
        pct(wins_table, pairs),
        pct(agree, pairs)
    );
    assert!(close as f64 >= 0.9 * total as f64);
    assert!(agree as f64 >= 0.9 * pairs as f64);
}

#[test]
fn true_pose_scores_higher_than_perturbed_poses() {
    // Twelve wide, noisy cones tell less than a laser: 0.5 m and 15° perturbations, over poses with room to move.
    let map = office();
    let n = if heavy() { 2000 } else { 300 };
    for (label, params) in [
        ("defaults", SonarParams::default()),
        ("24 transducers", SonarParams { n_transducers: 24, ..Default::default() }),
    ] {
        let model = params.validate(&map).unwrap();
        let mut rng = rng(5);
        let (mut wins, mut total) = (0usize, 0usize);
        for truth in clear_poses(&map, n, 0.6, 6) {
            let scan = model.simulate(&truth, &mut rng);
            let prepared = model.prepare(&scan);
            let ll = model.log_likelihood(&prepared, &truth);
            for p in perturbations(&truth, 0.5, 15f64.to_radians()) {
                wins += usize::from(ll > model.log_likelihood(&prepared, &p));
                total += 1;
            }
        }
        let rate = wins as f64 / total as f64;
        println!("sonar, {label}: true pose higher in {:.2}% of {total} pairs (0.5 m / 15°)", 100.0 * rate);
        assert!(rate >= 0.9, "{label}: {rate}");
    }
}

#[test]
fn batch_matches_single_poses() {
    let map = office();
    let model = SonarParams::default().validate(&map).unwrap();
    let poses = free_poses(&map, 40, 7);
    let scan = model.simulate(&poses[0], &mut rng(8));
    let prepared = model.prepare(&scan);
    assert_eq!(prepared.len(), 12);
    let x: Vec<f64> = poses.iter().map(|p| p.x).collect();
    let y: Vec<f64> = poses.iter().map(|p| p.y).collect();
    let t: Vec<f64> = poses.iter().map(|p| p.theta).collect();
    let mut out = vec![0.0; 40];
    model.log_likelihoods(&prepared, Poses::new(&x, &y, &t), &mut out);
    for (p, o) in poses.iter().zip(&out) {
        assert_eq!(*o, model.log_likelihood(&prepared, p));
        // The on-line hot loop's cones equal `cone_range` for the same transducers.
        let expected: f64 = model
            .transducer_poses(&scan)
            .iter()
            .zip(&scan.ranges)
            .map(|(tp, &z)| {
                let g = model.cone_range(p.transform_point(tp.position()), p.theta + tp.theta);
                model.mixture().log_density(z, g)
            })
            .sum();
        // The block evaluator works in f32: about 1e-6 per transducer.
        assert!((o - expected).abs() < 1e-6 * expected.abs().max(12.0), "{o} vs {expected}");
        assert!((model.log_likelihood_exact(&prepared, p) - expected).abs() < 1e-9 * expected.abs());
    }
}

#[test]
fn invalid_parameters_are_errors_naming_the_field() {
    let map = office();
    let d = SonarParams::default();
    let check = |p: SonarParams, field: &str| {
        let e = p.validate(&map).unwrap_err();
        assert!(e.to_string().contains(field), "{e} should name {field}");
    };
    check(SonarParams { mixture: MixtureParams { sigma_hit: 0.0, ..d.mixture }, ..d }, "sigma_hit");
    check(SonarParams { mixture: MixtureParams { z_max: -0.2, z_hit: 1.0, ..d.mixture }, ..d }, "z_max");
    check(SonarParams { mixture: MixtureParams { z_hit: 0.1, ..d.mixture }, ..d }, "z_hit + z_short + z_max + z_rand");
    check(SonarParams { sonar_max_range: -1.0, ..d }, "sonar_max_range");
    check(SonarParams { n_transducers: 0, ..d }, "n_transducers");
    check(SonarParams { rays_per_cone: 0, ..d }, "rays_per_cone");
    check(SonarParams { cone_opening_deg: 0.0, ..d }, "cone_opening_deg");
    check(SonarParams { cone_opening_deg: 180.0, ..d }, "cone_opening_deg");
    check(SonarParams { ring_radius: -0.1, ..d }, "ring_radius");
    check(SonarParams { backend: RaycastBackend::RangeTable { angle_bins: 0 }, ..d }, "backend.angle_bins");
    let walls = OccupancyGrid::filled(*map.geometry(), Occupancy::Occupied);
    assert_eq!(d.validate(&walls).unwrap_err(), SensorParamsError::NoFreeSpace);
    let p: SonarParams = serde_json::from_str(r#"{"n_transducers": 24, "cone_opening_deg": 20.0}"#).unwrap();
    assert_eq!((p.n_transducers, p.cone_opening_deg, p.mixture.z_max), (24, 20.0, 0.2));
}

#[test]
fn bad_readings_do_not_panic() {
    let map = office();
    let model = SonarParams::default().validate(&map).unwrap();
    let mut scan = model.simulate(&Pose2::new(5.0, 5.0, 0.0), &mut rng(9));
    scan.ranges[0] = f64::NAN;
    scan.ranges[1] = -3.0;
    scan.ranges[2] = f64::INFINITY;
    scan.ranges[3] = 1e12;
    let prepared = model.prepare(&scan);
    assert_eq!((prepared.len(), prepared.n_skipped()), (10, 2));
    for p in [Pose2::new(5.0, 5.0, 0.0), Pose2::new(-100.0, 0.0, 1.0), Pose2::new(f64::NAN, 0.0, 0.0)] {
        assert!(model.log_likelihood(&prepared, &p).is_finite(), "{p:?}");
    }
    let none = model.prepare(&RangeScan { angle_increment: f64::NAN, ..scan.clone() });
    assert_eq!((none.len(), none.n_skipped()), (0, 12));
    let empty = model.prepare(&RangeScan { sensor_in_robot: Pose2 { x: f64::INFINITY, y: 0.0, theta: 0.0 }, ..scan });
    assert!(empty.is_empty());
}

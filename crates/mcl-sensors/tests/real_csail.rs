//! Real data: the 406 scans of the MIT CSAIL log (C. Stachniss, 2005) with their GMapping-corrected poses, against
//! the CSAIL map (fixtures under `fixtures/logs/csail-406` and `fixtures/maps`, see `fixtures/SOURCES.md`).
//!
//! Frames: the corrected poses are in the corrected log's frame L; `fixtures/logs/ALIGNMENT_derived.txt` gives
//! the map's frame as `x_M = map_from_log ⊕ x_L` (φ = −130°, t = (49.8, 43.05)). Scans have 361 beams over 180°
//! (−90° to +90° in 0.5° steps); a reading of 81.91 m is "no return" (the log reader makes it +∞).
//!
//! Where the laser is: the log's `robot_frontlaser_offset` is 0 and its laser and odometry poses coincide, so the
//! scans are taken at the logged pose. [`laser_sits_at_the_corrected_pose`] checks that hypothesis against laser
//! offsets ahead of or behind the pose by the total log-likelihood, and the other tests use offset 0.
//!
//! Where the reference is wrong: the alignment file scores a pose by the fraction of scan end points (ranges below
//! 40 m) within about a pixel of an occupied cell; over the 406 scans it is 0.86 on average, as the file says. For
//! 35 scans it is below one half: scans 156–186 (x ≈ 63–78 m, y ≈ 12–18 m in the map) and scans 42 and 397–399
//! (near (51, 47)), where the corrected trajectory and the map disagree by 0.1–0.4 m and up to about 1° (a local
//! grid search finds the best-scoring pose that far away). No model can prefer such a reference over a 0.3 m shift
//! towards the map's walls, so the discrimination rates are reported for all scans and asserted on the scans whose
//! reference fits the map.

mod range_common;

use mcl_filter::SensorModel;
use mcl_geometry::{OccupancyGrid, Pose2};
use mcl_logs::{CarmenConfig, read_carmen_file, read_join_file, read_map_alignments_file};
use mcl_sensors::{BeamModelParams, EmConfig, LikelihoodFieldParams, MixtureParams, RangeScan, fit_mixture};
use range_common::perturbations;
use std::path::PathBuf;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The maximum range of the CSAIL laser as the log reader sees it (`mcl_logs::DEFAULT_MAX_RANGE`): readings at or
/// above it are "no return".
const MAX_RANGE: f64 = mcl_logs::DEFAULT_MAX_RANGE;

struct Csail {
    map: OccupancyGrid,
    /// Scans and their corrected poses in the map frame.
    scans: Vec<(RangeScan, Pose2)>,
}

fn load() -> Csail {
    let map = mcl_maps::load_ros_map(repo().join("fixtures/maps/csail.yaml")).unwrap().grid;
    let dir = repo().join("fixtures/logs/csail-406");
    let log = read_carmen_file(dir.join("mit-csail-406scans.clf.gz"), &CarmenConfig::default()).unwrap();
    let join = read_join_file(dir.join("mit-csail-406scans-raw-vs-corrected.txt")).unwrap();
    let alignment = read_map_alignments_file(repo().join("fixtures/logs/ALIGNMENT_derived.txt"))
        .unwrap()
        .into_iter()
        .find(|a| a.is_for("csail.pgm"))
        .unwrap();
    let map_from_log = alignment.map_from_log();
    assert!((map_from_log.theta - (-130f64).to_radians()).abs() < 1e-9 && (map_from_log.x - 49.8).abs() < 1e-9);
    let scans: Vec<_> = log.scans().collect();
    assert_eq!((scans.len(), join.rows.len()), (406, 406));
    let scans = scans
        .into_iter()
        .zip(&join.rows)
        .map(|(s, row)| {
            // The fixture holds the joined scans in the join file's order; their timestamps match.
            assert!((s.timestamp - row.timestamp).abs() < 1e-5);
            assert_eq!(s.n_beams(), 361);
            let scan = RangeScan {
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                max_range: s.max_range,
                sensor_in_robot: s.laser_pose_in_robot,
                ranges: s.ranges.clone(),
            };
            (scan, map_from_log.compose(&row.corrected))
        })
        .collect();
    Csail { map, scans }
}

fn beam_params() -> BeamModelParams {
    BeamModelParams { laser_max_range: MAX_RANGE, ..Default::default() }
}

fn field_params() -> LikelihoodFieldParams {
    LikelihoodFieldParams { laser_max_range: MAX_RANGE, ..Default::default() }
}

#[test]
fn laser_sits_at_the_corrected_pose() {
    let data = load();
    let beam = beam_params().validate(&data.map).unwrap();
    let field = field_params().validate(&data.map).unwrap();
    let offsets = [-0.3, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.3];
    let mut totals = Vec::new();
    for &d in &offsets {
        let (mut lb, mut lf) = (0.0, 0.0);
        for (scan, pose) in &data.scans {
            let scan = RangeScan { sensor_in_robot: Pose2::new(d, 0.0, 0.0), ..scan.clone() };
            lb += beam.log_likelihood(&beam.prepare(&scan), pose);
            lf += field.log_likelihood(&field.prepare(&scan), pose);
        }
        println!(
            "laser {d:+.2} m ahead of the corrected pose: total ln p = {lb:.0} (beam), {lf:.0} (likelihood field)"
        );
        totals.push((d, lb, lf));
    }
    let best_beam = totals.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    let best_field = totals.iter().max_by(|a, b| a.2.total_cmp(&b.2)).unwrap().0;
    println!("best offset: {best_beam} m (beam), {best_field} m (likelihood field)");
    assert!(best_beam.abs() <= 0.05 && best_field.abs() <= 0.05, "{best_beam} {best_field}");
}

/// The alignment file's score of a pose: the fraction of end points (ranges below 40 m) within 1.5 pixels of an
/// occupied cell.
fn map_fit(field: &mcl_sensors::LikelihoodField, scan: &RangeScan, pose: &Pose2) -> f64 {
    let (mut hit, mut n) = (0usize, 0usize);
    for (i, &r) in scan.ranges.iter().enumerate() {
        if r < 40.0 {
            let a = pose.theta + scan.angle(i);
            let e = mcl_geometry::Point2::new(pose.x + r * a.cos(), pose.y + r * a.sin());
            n += 1;
            hit += usize::from(field.distances().at_world(e).is_some_and(|&d| f64::from(d) <= 0.075));
        }
    }
    hit as f64 / n.max(1) as f64
}

/// Per scan: whether the corrected pose beats all eight 0.3 m shifts, and how many of the eight it beats.
fn wins(score: impl Fn(&RangeScan, &[Pose2]) -> Vec<f64>, data: &Csail) -> Vec<usize> {
    data.scans
        .iter()
        .map(|(scan, truth)| {
            let mut poses = vec![*truth];
            poses.extend(perturbations(truth, 0.3, 0.0).into_iter().take(8));
            let ll = score(scan, &poses);
            ll[1..].iter().filter(|&&l| ll[0] > l).count()
        })
        .collect()
}

/// (fraction of scans beating all 8 shifts, fraction of single (scan, shift) pairs) over the selected scans.
fn rates(w: &[usize], selected: &[bool]) -> (f64, f64) {
    let n = selected.iter().filter(|&&s| s).count() as f64;
    let all = w.iter().zip(selected).filter(|&(&k, &s)| s && k == 8).count() as f64;
    let pairs = w.iter().zip(selected).filter(|&(_, &s)| s).map(|(&k, _)| k).sum::<usize>() as f64;
    (all / n, pairs / (8.0 * n))
}

#[test]
fn corrected_poses_score_higher_than_shifted_poses() {
    let data = load();
    let field = field_params().validate(&data.map).unwrap();
    let fits: Vec<bool> = data.scans.iter().map(|(s, p)| map_fit(&field, s, p) >= 0.5).collect();
    let n_fit = fits.iter().filter(|&&f| f).count();
    let everything = vec![true; fits.len()];
    // The EM fit of `em_fit_on_the_real_scans` (all 406 scans), rounded.
    let fitted = BeamModelParams {
        mixture: MixtureParams {
            z_hit: 0.834,
            z_short: 0.030,
            z_max: 0.027,
            z_rand: 0.109,
            sigma_hit: 0.134,
            lambda_short: 1e-3,
            ..beam_params().mixture
        },
        ..beam_params()
    };
    let mut results = Vec::new();
    for (label, params) in [("beam model, defaults", beam_params()), ("beam model, EM-fitted", fitted)] {
        let beam = params.validate(&data.map).unwrap();
        let w = wins(
            |scan, poses| {
                let p = beam.prepare(scan);
                poses.iter().map(|x| beam.log_likelihood(&p, x)).collect()
            },
            &data,
        );
        results.push((label, w));
    }
    let w = wins(
        |scan, poses| {
            let p = field.prepare(scan);
            poses.iter().map(|x| field.log_likelihood(&p, x)).collect()
        },
        &data,
    );
    results.push(("likelihood field, defaults", w));
    println!("CSAIL, 60 beams, 0.3 m shifts in 8 directions; {n_fit} of 406 scans have a reference that fits the map");
    for (label, w) in &results {
        let (all_scans, all_pairs) = rates(w, &everything);
        let (fit_scans, fit_pairs) = rates(w, &fits);
        println!(
            "  {label}: corrected pose higher than all 8 shifts in {:.1}% of all scans, {:.1}% of fitting scans; \
             higher than single shifts in {:.2}% / {:.2}% of pairs",
            100.0 * all_scans,
            100.0 * fit_scans,
            100.0 * all_pairs,
            100.0 * fit_pairs
        );
    }
    // Asserted on the scans whose reference fits the map: the likelihood field beats every shift in 95% of them;
    // the beam model, rougher in the pose, beats single shifts in 95% of the pairs.
    let (field_scans, _) = rates(&results[2].1, &fits);
    assert!(field_scans >= 0.95, "likelihood field: {field_scans}");
    for (label, w) in &results[..2] {
        let (_, pairs) = rates(w, &fits);
        assert!(pairs >= 0.95, "{label}: {pairs}");
    }
}

#[test]
fn em_fit_on_the_real_scans() {
    let data = load();
    let params = BeamModelParams { max_beams: 361, ..beam_params() };
    let model = params.validate(&data.map).unwrap();
    let field = field_params().validate(&data.map).unwrap();
    let start = MixtureParams {
        z_hit: 0.25,
        z_short: 0.25,
        z_max: 0.25,
        z_rand: 0.25,
        sigma_hit: 0.5,
        lambda_short: 0.2,
        ..params.mixture
    };
    for (label, only_fitting) in [("all 406 scans", false), ("the scans whose reference fits the map", true)] {
        let mut samples = Vec::new();
        for (scan, pose) in &data.scans {
            if !only_fitting || map_fit(&field, scan, pose) >= 0.5 {
                model.beam_samples(scan, pose, &mut samples);
            }
        }
        let fit = fit_mixture(&samples, &start, params.laser_max_range, &EmConfig::default()).unwrap();
        let p = fit.params;
        println!(
            "EM on {} CSAIL beams of {label} ({} iterations, converged {}): z_hit {:.4}, z_short {:.4}, z_max {:.4}, \
             z_rand {:.4}, sigma_hit {:.4} m, lambda_short {:.2e} /m; mean ln p per beam {:.4} (start {:.4})",
            samples.len(),
            fit.iterations,
            fit.converged,
            p.z_hit,
            p.z_short,
            p.z_max,
            p.z_rand,
            p.sigma_hit,
            p.lambda_short,
            fit.log_likelihood.last().unwrap(),
            fit.log_likelihood[0]
        );
        assert!(fit.converged);
        assert!(fit.log_likelihood.windows(2).all(|w| w[1] >= w[0] - 1e-12));
        // The fitted model is a valid model, and it explains the real readings better than the defaults.
        let fitted = BeamModelParams { mixture: p, ..params }.validate(&data.map).unwrap();
        let default_ll: f64 = samples.iter().map(|s| model.mixture().log_density(s.z, s.g)).sum();
        let fitted_ll: f64 = samples.iter().map(|s| fitted.mixture().log_density(s.z, s.g)).sum();
        println!("  total ln p of these beams: defaults {default_ll:.0}, fitted {fitted_ll:.0}");
        assert!(fitted_ll > default_ll);
    }
}
